"""Gripper + object → MJCF, built from the gripper's own URDF geometry.

Two picklable descriptions sit between the inputs and the XML, so that worker processes can
rebuild a scene without the gripper object (torch, pytorch-kinematics):

- :class:`~goag.hand.mujoco_hand.HandSpec` (:func:`~goag.hand.mujoco_hand.hand_spec`, in
  `goag.hand.mujoco_hand`, since the planner checks crossed fingers on the same geometry): the
  kinematic tree re-rooted at the palm link, its collision geometry and excluded link pairs.
- :class:`ObjectSpec` (:func:`object_spec`): the object's convex parts, mass and inertia.

:func:`build_mjcf` writes the scene: the palm is a mocap body (welded to the world, its pose set
per grasp), each independent joint has a position servo, each follower an equality constraint
``q_follower = offset + multiplier · q_leader``, and the object is a free body.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from ...hand.mujoco_hand import (
    COMPILER_XML,
    PALM_PREFIX,
    HandSpec,
    JointSpec,
    _fmt,
    excluded_pairs_xml,
    hand_body_xml,
)
from .decomposition import ConvexDecomposition, convex_decomposition
from .protocol import GOAG_MJ_V1, PhysicsProtocol

OBJECT_BODY = "object"
"""Name of the object's free body in the generated MJCF."""
OBJECT_JOINT = "object_free"
"""Name of the object's free joint."""


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """An object as MuJoCo needs it: convex parts (mesh frame), mass [kg], centre of mass (3,)
    [m] and inertia (3, 3) about it [kg·m²], from ``density`` × the mesh volume."""

    decomposition: ConvexDecomposition
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    volume: float


def object_spec(
    mesh: trimesh.Trimesh,
    protocol: PhysicsProtocol = GOAG_MJ_V1,
    *,
    decomposition: ConvexDecomposition | None = None,
    cache_dir: Path | str | None = None,
) -> ObjectSpec:
    """The object's collision parts (CoACD, cached) and its mass properties at ``protocol.density``.

    Mass properties come from the mesh itself when watertight, else from its convex hull.
    """
    if decomposition is None:
        decomposition = convex_decomposition(
            mesh,
            threshold=protocol.coacd_threshold,
            max_parts=protocol.coacd_max_parts,
            timeout=protocol.coacd_timeout,
            cache_dir=cache_dir,
        )
    solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
    props = trimesh.triangles.mass_properties(solid.triangles, density=protocol.density)
    volume = float(props["volume"])
    if not volume > 1e-12:
        raise ValueError(f"object mesh has no volume ({volume} m³); is it in metres and closed?")
    return ObjectSpec(
        decomposition,
        float(props["mass"]),
        np.asarray(props["center_mass"], dtype=np.float64),
        np.asarray(props["inertia"], dtype=np.float64),
        volume,
    )


def _hand_xml(
    spec: HandSpec, protocol: PhysicsProtocol
) -> tuple[list[str], str, list[str], list[str], list[str]]:
    """Assets, the palm body tree, actuators, equalities and excludes of the hand."""

    def joint_attributes(j: JointSpec) -> str:
        damping = protocol.damping_prismatic if j.kind == "slide" else protocol.damping_revolute
        return f'damping="{damping:.10g}" armature="{protocol.armature:.10g}"'

    assets, palm = hand_body_xml(spec, joint_attributes, 'class="hand"')
    actuators, equalities = [], []
    for j in spec.joints.values():
        if j.leader is None:
            kp = protocol.kp_prismatic if j.kind == "slide" else protocol.kp_revolute
            ctrl = (
                f'ctrllimited="true" ctrlrange="{_fmt(j.limits)}"'
                if j.limits is not None
                else 'ctrllimited="false"'
            )
            actuators.append(
                f'<position name="{PALM_PREFIX}{j.name}" joint="{PALM_PREFIX}{j.name}" kp="{kp:.10g}" {ctrl}/>'
            )
        else:
            equalities.append(
                f'<joint joint1="{PALM_PREFIX}{j.name}" joint2="{PALM_PREFIX}{j.leader}" '
                f'polycoef="{j.offset:.10g} {j.multiplier:.10g} 0 0 0" solref="{_fmt(protocol.equality_solref)}"/>'
            )
    return assets, palm, actuators, equalities, excluded_pairs_xml(spec)


def _header(protocol: PhysicsProtocol, model_name: str) -> str:
    p = protocol
    multiccd = "enable" if p.multiccd else "disable"
    # Hand geoms collide with the object (contype/conaffinity 1 by default); without self-collision
    # two hand geoms share no bit: (2 & 1) | (2 & 1) = 0.
    self_filter = "" if p.hand_self_collision else ' contype="2" conaffinity="1"'
    return f"""<mujoco model="{model_name}">
  {COMPILER_XML}
  <option timestep="{p.timestep:.10g}" gravity="{_fmt(p.gravity)}" integrator="{p.integrator}" solver="{p.solver}"
          iterations="{p.iterations}" ls_iterations="{p.ls_iterations}" tolerance="{p.tolerance:.10g}"
          cone="{p.cone}" impratio="{p.impratio:.10g}">
    <flag multiccd="{multiccd}"/>
  </option>
  <default>
    <geom condim="{p.condim}" friction="{p.friction:.10g} {p.torsional_friction:.10g} 0.0001"
          solref="{_fmt(p.contact_solref)}" solimp="{_fmt(p.contact_solimp)}" margin="{p.margin:.10g}"/>
    <default class="hand"><geom density="{p.link_density:.10g}"{self_filter}/></default>
  </default>"""


def build_mjcf(hand: HandSpec, obj: ObjectSpec | None, protocol: PhysicsProtocol = GOAG_MJ_V1) -> str:
    """MJCF of the hand (palm as mocap body) and, when given, the free object; returns the XML.

    Names: hand bodies, joints and actuators are ``hand/<URDF name>``; the object body is
    :data:`OBJECT_BODY` with free joint :data:`OBJECT_JOINT`; its geoms ``object/<k>``.
    """
    assets, palm, actuators, equalities, excludes = _hand_xml(hand, protocol)
    object_body: list[str] = []
    if obj is not None:
        inertia = obj.inertia
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        object_body.append(f'    <body name="{OBJECT_BODY}">')
        object_body.append(f'      <freejoint name="{OBJECT_JOINT}"/>')
        object_body.append(
            f'      <inertial pos="{_fmt(obj.com)}" mass="{obj.mass:.10g}" fullinertia="{_fmt(full)}"/>'
        )
        for k, (vertices, _faces) in enumerate(obj.decomposition.parts):
            assets.append(f'<mesh name="object/mesh{k}" vertex="{_fmt(vertices)}"/>')
            object_body.append(f'      <geom name="object/{k}" type="mesh" mesh="object/mesh{k}"/>')
        object_body.append("    </body>")
    parts = [
        _header(protocol, f"{hand.name}-grasp"),
        "  <asset>",
        *("    " + a for a in assets),
        "  </asset>",
        "  <worldbody>",
        palm,
        *object_body,
        "  </worldbody>",
    ]
    for tag, items in (("actuator", actuators), ("equality", equalities), ("contact", excludes)):
        if items:
            parts += [f"  <{tag}>", *("    " + i for i in items), f"  </{tag}>"]
    parts.append("</mujoco>")
    return "\n".join(parts)


def compile_mjcf(xml: str) -> mujoco.MjModel:
    """Compile an MJCF string, turning MuJoCo's errors into ValueError with the reason."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise ValueError(f"MuJoCo could not compile the generated MJCF: {exc}") from exc
