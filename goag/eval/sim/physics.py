"""The physics success test of one grasp in MuJoCo (protocols ``goag-mj-v1``, ``goag-mj-close``,
``goag-mj-real``, ``goag-mj-close-type``, ``goag-mj-real-type``).

:class:`GraspSimulator` compiles the scene once per (gripper, object, protocol) and then runs
any number of grasps on it: per grasp only the palm's mocap pose, the joint state and the servo
targets change, so the result of a grasp never depends on the grasps run before it.
:func:`simulate_grasp` is the one-call form, with a small cache of compiled simulators.

A simulator error inside one grasp (a MuJoCo ``FatalError`` such as ``makeFrameError: xaxis of
contact frame undefined``, a non-finite state, or one of MuJoCo's warnings that make the rest of the
run meaningless, :data:`ERROR_WARNINGS`) ends that grasp's run: its result fails and names the
error in :attr:`PhysicsResult.error`; the next grasp starts from a fresh state.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import trimesh

from ...hand.mujoco_hand import PALM_PREFIX, GripperLike, HandSpec, _as_numpy, _quat_wxyz, hand_spec
from .controller import closing_signs
from .decomposition import mesh_hash
from .mjcf import OBJECT_BODY, OBJECT_JOINT, ObjectSpec, build_mjcf, compile_mjcf, object_spec
from .protocol import GOAG_MJ_V1, PhysicsProtocol

_REST_LEVER = 0.01
"""Lever arm [m] that turns the at-rest speed limit into one for rotations (see
``PhysicsProtocol.quiescent_speed``)."""

ERROR_WARNINGS: dict[mujoco.mjtWarning, str] = {
    mujoco.mjtWarning.mjWARN_BADQACC: "bad acceleration (the solver diverged)",
    mujoco.mjtWarning.mjWARN_BADQPOS: "bad position (NaN or huge)",
    mujoco.mjtWarning.mjWARN_BADQVEL: "bad velocity (NaN or huge)",
    mujoco.mjtWarning.mjWARN_BADCTRL: "bad control (NaN or huge)",
    mujoco.mjtWarning.mjWARN_CNSTRFULL: "constraint memory full (contacts were dropped)",
    mujoco.mjtWarning.mjWARN_CONTACTFULL: "contact buffer full (contacts were dropped)",
}
"""MuJoCo warnings after which a grasp's run is an error, not a verdict."""


class SimulationError(RuntimeError):
    """A simulator error inside one grasp's run (caught by :meth:`GraspSimulator.simulate`)."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The simulated scene sampled every ``protocol.check_interval`` (50 Hz under ``goag-mj-v1``),
    from the start (t = 0, before the first step) to where the run stopped: enough to replay it.

    The world frame is the object frame at t = 0 (the palm stays welded at the grasp pose)."""

    time: np.ndarray
    """(T,) simulated time of each sample [s]."""
    object_position: np.ndarray
    """(T, 3) position of the object's mesh frame in the world [m]."""
    object_wxyz: np.ndarray
    """(T, 4) orientation of the object's mesh frame in the world (quaternion w, x, y, z)."""
    joint_names: tuple[str, ...]
    """The simulated hand joints (movable, unlocked; coupled followers included)."""
    joint_values: np.ndarray
    """(T, J) value of each simulated joint [rad or m], in ``joint_names`` order."""
    phase: np.ndarray
    """(T,) int: -1 while the grasp settles (or closes), k while the k-th force direction of the
    protocol pushes."""
    displacement: np.ndarray
    """(T,) distance of the object's centre of mass from its planned position while settling,
    from its settled position during the pushes (what the success test thresholds) [m]."""


@dataclass(frozen=True)
class PhysicsResult:
    """Outcome of one grasp under a :class:`~goag.eval.sim.protocol.PhysicsProtocol`.

    Displacements are distances of the object's centre of mass from its settled position [m];
    rotations are angles of its rotation away from the settled orientation [rad]; both are the
    maxima over each force direction's phase (cumulative: the directions are not reset). When the
    run stopped early at a failure, later directions hold NaN.
    """

    success: bool
    """The displacement stayed ≤ ``max_displacement`` (and the rotation ≤ ``max_rotation``) during
    every force phase, and the simulator raised no error."""
    strict_success: bool
    """``success`` and an initial penetration ≤ ``strict_penetration``."""
    displacement: tuple[float, ...]
    """Maximum displacement during each force direction, in ``protocol.directions`` order [m]."""
    rotation: tuple[float, ...]
    """Maximum rotation during each force direction [rad]."""
    max_displacement: float
    """Largest displacement sampled over the force phases [m] (a lower bound after an early stop)."""
    max_rotation: float
    """Largest rotation from the settled orientation sampled over the force phases [rad] (a lower
    bound after an early stop), under every protocol."""
    settle_displacement: float
    """How far the centre of mass moved while settling, from the planned pose [m]."""
    settle_rotation: float
    """How far the object turned while settling, from the planned pose [rad]."""
    initial_penetration: float
    """Deepest hand–object penetration of the planned grasp (hand at Q*, before a closing
    controller opens it), ≥ 0: MuJoCo's most negative contact distance against the object's convex
    parts [m]."""
    contacts: int
    """Hand–object contacts after settling."""
    stable: bool
    """False when the run ended in a simulator error (``error``); such a grasp fails."""
    wall_time: float
    """Wall-clock time of the simulation [s]."""
    simulated_time: float
    """Simulated time actually run [s]: 8 s for the full ``goag-mj-v1`` schedule, less after an
    early stop or the at-rest shortcut."""
    protocol: str
    """Name of the protocol the grasp was tested under."""
    error: str | None = None
    """The simulator error that ended the run (``"FatalError: ..."``, ``"diverged at t = ...: ..."``),
    None when it ran to its verdict. A grasp with an error fails."""
    initial_self_penetration: float = math.nan
    """Deepest penetration between two links of the hand at the planned grasp (hand at Q*), ≥ 0:
    MuJoCo's most negative hand–hand contact distance on the hand's collision geometry, over the
    link pairs the simulator lets collide [m] (crossed fingers); NaN when not measured."""
    trajectory: Trajectory | None = field(default=None, compare=False, repr=False)
    """The run, sampled for a replay (``simulate(..., record=True)``; None otherwise)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain types (lists, floats, bools) for JSON reports (the trajectory left out)."""
        out = asdict(replace(self, trajectory=None))
        out.pop("trajectory")
        out["displacement"] = list(self.displacement)
        out["rotation"] = list(self.rotation)
        return out


def _quat_angle(q0: np.ndarray, q1: np.ndarray) -> float:
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q0, q1)))))


def _as_pose(T: Any) -> np.ndarray:
    T = _as_numpy(T)
    if T.shape != (4, 4):
        raise ValueError(f"T_object_palm must have shape (4, 4), got {T.shape}")
    if not np.isfinite(T).all():
        raise ValueError("T_object_palm contains NaN or inf")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise ValueError("T_object_palm's rotation is not a proper rotation matrix")
    return T


class GraspSimulator:
    """A compiled MuJoCo scene of one gripper and one object, reused for many grasps.

    Args:
        hand: a gripper (``goag.Gripper`` or any :class:`~goag.hand.mujoco_hand.GripperLike`) or its
            :class:`~goag.hand.mujoco_hand.HandSpec`.
        obj: the object mesh [m] (decomposed with CoACD, cached) or its
            :class:`~goag.eval.sim.mjcf.ObjectSpec`; None simulates the hand alone.
        protocol: the test's constants.
        cache_dir: decomposition cache folder (default ``objects/cache/``).
    """

    def __init__(
        self,
        hand: HandSpec | GripperLike,
        obj: ObjectSpec | trimesh.Trimesh | None,
        protocol: PhysicsProtocol = GOAG_MJ_V1,
        *,
        cache_dir: Path | str | None = None,
    ):
        self.protocol = protocol
        self.hand = hand if isinstance(hand, HandSpec) else hand_spec(hand)
        if isinstance(obj, trimesh.Trimesh):
            obj = object_spec(obj, protocol, cache_dir=cache_dir)
        self.object = obj
        self.xml = build_mjcf(self.hand, obj, protocol)
        self.model = compile_mjcf(self.xml)
        # A diverged step must stay visible: MuJoCo would otherwise reset the state silently.
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.data = mujoco.MjData(self.model)
        m = self.model

        def ident(kind: mujoco.mjtObj, name: str) -> int:
            return mujoco.mj_name2id(m, kind, name)

        self._qadr: dict[str, int] = {}
        for name in self.hand.joints:
            self._qadr[name] = int(m.jnt_qposadr[ident(mujoco.mjtObj.mjOBJ_JOINT, PALM_PREFIX + name)])
        self._actuators: list[tuple[int, str, tuple[float, float] | None]] = []
        for a in range(m.nu):
            joint = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)[len(PALM_PREFIX) :]
            lim = tuple(m.actuator_ctrlrange[a]) if m.actuator_ctrllimited[a] else None
            self._actuators.append((a, joint, lim))  # type: ignore[arg-type]
        palm_body = ident(mujoco.mjtObj.mjOBJ_BODY, PALM_PREFIX + self.hand.palm_link)
        self._mocap = int(m.body_mocapid[palm_body])
        self._hand_bodies = {
            b
            for b in range(m.nbody)
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "").startswith(PALM_PREFIX)
        }
        if obj is not None:
            self._obj_body = ident(mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
            self._obj_qadr = int(m.jnt_qposadr[ident(mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)])
            self._obj_geoms = np.flatnonzero(m.geom_bodyid == self._obj_body)
            self.object_mass = float(m.body_mass[self._obj_body])
            self._com_local = np.asarray(obj.com, dtype=np.float64)
        self._is_obj_geom = np.zeros(m.ngeom, dtype=bool)
        if obj is not None:
            self._is_obj_geom[self._obj_geoms] = True
        # Speed limits of the at-rest shortcut (protocol.quiescent_speed), one per degree of freedom.
        slide = np.zeros(m.nv, dtype=bool)
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                slide[m.jnt_dofadr[j]] = True
        self._rest_speed = np.where(slide, 1.0, 1.0 / _REST_LEVER) * protocol.quiescent_speed
        if obj is not None:
            dof = int(m.jnt_dofadr[ident(mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)])
            self._rest_speed[dof : dof + 3] = protocol.quiescent_speed
        self._steps = 0
        self._frames: list[tuple[float, np.ndarray, np.ndarray, int, float]] | None = None
        self._frame_phase, self._frame_ref = -1, np.zeros(3)
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state = np.zeros(mujoco.mj_stateSize(m, self._state_spec))

    # State --------------------------------------------------------------------------------

    def reset(self, T_object_palm: Any, q: np.ndarray | Sequence[float] | Mapping[str, float]) -> None:
        """Put the scene at a grasp: palm at ``T_object_palm`` (4, 4), joints and servo targets
        at ``q`` (see :meth:`HandSpec.full_values`), object at the origin of its mesh frame."""
        m, d = self.model, self.data
        T = _as_pose(T_object_palm)
        values = self.hand.full_values(q)
        if not all(math.isfinite(v) for v in values.values()):
            raise ValueError(f"joint values contain NaN or inf: {values}")
        mujoco.mj_resetData(m, d)
        d.mocap_pos[self._mocap] = T[:3, 3]
        d.mocap_quat[self._mocap] = _quat_wxyz(T[:3, :3])
        for name, adr in self._qadr.items():
            d.qpos[adr] = values[name]
        for a, joint, lim in self._actuators:
            target = values[joint]
            d.ctrl[a] = target if lim is None else min(max(target, lim[0]), lim[1])
        if self.object is not None:
            d.qpos[self._obj_qadr : self._obj_qadr + 7] = (0, 0, 0, 1, 0, 0, 0)
        mujoco.mj_forward(m, d)

    def close_start(
        self,
        T_object_palm: Any,
        q: np.ndarray | Sequence[float] | Mapping[str, float],
        closing_joints: np.ndarray | Sequence[bool] | None = None,
    ) -> dict[str, tuple[float, float]]:
        """Start and servo target of each closing joint of the grasp under the protocol's closing
        controller: joint → (outer, inner) (see ``PhysicsProtocol.close_outer``); the signs are
        :func:`~goag.eval.sim.controller.closing_signs` towards the object's centre of mass. Joints
        without limits or that the rule holds are left out (they stay at Q*), and so, under a
        protocol with ``close_type_only``, are the joints outside ``closing_joints`` (see
        :meth:`simulate`)."""
        if self.object is None:
            raise ValueError("this simulator holds no object")
        return self._close_targets(
            _as_pose(T_object_palm), self.hand.full_values(q), self._type_joints(closing_joints)
        )

    def _type_joints(self, closing_joints: np.ndarray | Sequence[bool] | None) -> frozenset[str] | None:
        """The joints a grasp's type closes, by name, from its (D,) mask over ``hand.joint_names``."""
        if closing_joints is None:
            return None
        mask = np.asarray(closing_joints)
        if mask.dtype != np.bool_ or mask.shape != (len(self.hand.joint_names),):
            raise ValueError(
                f"closing_joints must be ({len(self.hand.joint_names)},) bool over {self.hand.joint_names}, "
                f"got {mask.dtype} {mask.shape}"
            )
        return frozenset(n for n, on in zip(self.hand.joint_names, mask.tolist(), strict=True) if on)

    def _close_targets(
        self, T: np.ndarray, values: Mapping[str, float], type_joints: frozenset[str] | None
    ) -> dict[str, tuple[float, float]]:
        p = self.protocol
        assert self.object is not None
        T_palm_object = np.linalg.inv(T)
        centre = T_palm_object[:3, :3] @ self._com_local + T_palm_object[:3, 3]
        out: dict[str, tuple[float, float]] = {}
        for name, sign in closing_signs(self.hand, values, centre).items():
            limits = self.hand.joints[name].limits
            if sign == 0 or limits is None:
                continue
            if p.close_type_only and type_joints is not None and name not in type_joints:
                continue
            lo, hi = limits
            v = min(max(values[name], lo), hi)
            closed, opened = (hi, lo) if sign > 0 else (lo, hi)
            out[name] = (v + p.close_outer * (opened - v), v + p.close_inner * (closed - v))
        return out

    def _start_closing(
        self,
        T: np.ndarray,
        q: np.ndarray | Sequence[float] | Mapping[str, float],
        type_joints: frozenset[str] | None,
    ) -> None:
        """Open the closing joints to their outer values and aim their servos at the inner ones."""
        m, d = self.model, self.data
        values = self.hand.full_values(q)
        targets = self._close_targets(T, values, type_joints)
        start = {n: values[n] for n in self.hand.joint_names}
        start.update({n: outer for n, (outer, _) in targets.items() if n in start})
        opened = self.hand.full_values(start)
        for name, adr in self._qadr.items():
            d.qpos[adr] = opened[name]
        for a, joint, lim in self._actuators:
            target = targets[joint][1] if joint in targets else values[joint]
            d.ctrl[a] = target if lim is None else min(max(target, lim[0]), lim[1])
        mujoco.mj_forward(m, d)

    def joint_values(self) -> dict[str, float]:
        """Current value of every simulated hand joint [rad or m]."""
        return {name: float(self.data.qpos[adr]) for name, adr in self._qadr.items()}

    def _object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Object centre of mass (3,) in the world and orientation quaternion (wxyz)."""
        qpos = self.data.qpos[self._obj_qadr : self._obj_qadr + 7]
        quat = np.array(qpos[3:7])
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        return qpos[:3] + R.reshape(3, 3) @ self._com_local, quat

    def hand_object_contacts(self) -> np.ndarray:
        """Signed distances [m] of the current hand–object contacts (negative: penetration)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return np.zeros(0)
        geom = d.contact.geom[:n]
        obj = self._is_obj_geom[geom]
        mask = obj[:, 0] ^ obj[:, 1]
        return np.array(d.contact.dist[:n][mask])

    def hand_self_contacts(self) -> np.ndarray:
        """Signed distances [m] of the current contacts between two hand links (negative:
        penetration), over the pairs the model lets collide."""
        d = self.data
        n = d.ncon
        if n == 0:
            return np.zeros(0)
        obj = self._is_obj_geom[d.contact.geom[:n]]
        return np.array(d.contact.dist[:n][~obj[:, 0] & ~obj[:, 1]])

    def _at_rest(self) -> bool:
        """Every degree of freedom slower than its at-rest limit (see ``quiescent_speed``)."""
        return bool((np.abs(self.data.qvel) < self._rest_speed).all())

    def _run_phase(self, steps: int, min_steps: int, on_sample: Callable[[], bool] | None) -> None:
        """Step up to ``steps``, sampling every ``check_steps``; ``on_sample`` returns True to stop.
        With the at-rest shortcut the phase also ends once the scene has rested for
        ``quiescent_checks`` samples after ``min_steps``. Raises :class:`SimulationError` when the
        state turns non-finite or MuJoCo raises one of :data:`ERROR_WARNINGS`."""
        m, d, p = self.model, self.data, self.protocol
        check, rest_needed = p.check_steps, p.quiescent_checks
        if on_sample is None and not rest_needed and self._frames is None:
            check = max(steps, 1)  # nothing to look at between steps: one call
        done = rested = 0
        while done < steps:
            n = min(check, steps - done)
            mujoco.mj_step(m, d, n)
            done += n
            self._steps += n
            self._check_state()
            self._record()
            if on_sample is not None and on_sample():
                return
            if rest_needed:
                rested = rested + 1 if self._at_rest() else 0
                if rested >= rest_needed and done >= min_steps:
                    return

    def _record(self) -> None:
        """Keep a sample of the scene for the trajectory, when recording."""
        if self._frames is None:
            return
        com, _ = self._object_pose()
        qpos = self.data.qpos
        self._frames.append(
            (
                self._steps * self.protocol.timestep,
                np.array(qpos[self._obj_qadr : self._obj_qadr + 7]),
                np.array([qpos[adr] for adr in self._qadr.values()]),
                self._frame_phase,
                float(np.linalg.norm(com - self._frame_ref)),
            )
        )

    def _trajectory(self) -> Trajectory | None:
        frames, self._frames = self._frames, None
        if frames is None:
            return None
        pose = np.stack([f[1] for f in frames])
        return Trajectory(
            time=np.array([f[0] for f in frames]),
            object_position=pose[:, :3],
            object_wxyz=pose[:, 3:],
            joint_names=tuple(self._qadr),
            joint_values=np.stack([f[2] for f in frames]),
            phase=np.array([f[3] for f in frames], dtype=np.int64),
            displacement=np.array([f[4] for f in frames]),
        )

    def _check_state(self) -> None:
        d = self.data
        problems = [why for w, why in ERROR_WARNINGS.items() if d.warning[int(w)].number > 0]
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            problems.append("non-finite state")
        if problems:
            raise SimulationError(f"diverged at t = {d.time:.3f} s: {'; '.join(problems)}")

    # The test -----------------------------------------------------------------------------

    def simulate(
        self,
        T_object_palm: Any,
        q: np.ndarray | Sequence[float] | Mapping[str, float],
        *,
        early_stop: bool = True,
        record: bool = False,
        closing_joints: np.ndarray | Sequence[bool] | None = None,
    ) -> PhysicsResult:
        """Run the protocol on one grasp.

        Args:
            T_object_palm: palm pose in the object (= world) frame, (4, 4) [m].
            q: joint values, (D,) in ``joint_names`` order, (F,) in ``movable_joint_names``
                order, or name → value.
            early_stop: stop at the first sample above the threshold (success is unchanged;
                later directions report NaN).
            record: keep the run as a :class:`Trajectory` (``result.trajectory``), sampled every
                ``protocol.check_interval``; the verdict is the same either way.
            closing_joints: (D,) bool over ``hand.joint_names``, the joints the grasp's type closes
                (`goag.hand.taxonomy.Taxonomy.closing_joints`); read only by a protocol with
                ``close_type_only``, which holds the others at Q*. None: every joint may close.

        A simulator error during the run (module docstring) is not raised: the result fails,
        ``stable`` is False and ``error`` names it. Bad inputs (a pose that is not a rotation,
        NaN joint values) raise ValueError.
        """
        if self.object is None:
            raise ValueError("this simulator holds no object")
        T = _as_pose(T_object_palm)
        type_joints = self._type_joints(closing_joints)
        start = time.perf_counter()
        self._steps = 0
        run = _Run()
        try:
            return self._simulate(T, q, type_joints, early_stop, record, start, run)
        except (mujoco.FatalError, SimulationError) as exc:
            kind = "" if isinstance(exc, SimulationError) else f"{type(exc).__name__}: "
            return self._failed(run, f"{kind}{exc}", start)

    def _simulate(
        self,
        T: np.ndarray,
        q: np.ndarray | Sequence[float] | Mapping[str, float],
        type_joints: frozenset[str] | None,
        early_stop: bool,
        record: bool,
        start: float,
        run: _Run,
    ) -> PhysicsResult:
        p = self.protocol
        m, d = self.model, self.data
        self.reset(T, q)
        self._check_state()
        dist = self.hand_object_contacts()
        run.penetration = float(max(0.0, -dist.min())) if len(dist) else 0.0
        own = self.hand_self_contacts()
        run.self_penetration = float(max(0.0, -own.min())) if len(own) else 0.0
        if p.closes:
            self._start_closing(T, q, type_joints)
        com0, quat0 = self._object_pose()
        self._frames = [] if record else None
        self._frame_phase, self._frame_ref = -1, com0
        self._record()

        self._run_phase(p.settle_steps, 0, None)
        ref_com, ref_quat = self._object_pose()
        self._frame_ref = ref_com
        settle_disp = float(np.linalg.norm(ref_com - com0))
        settle_rot = _quat_angle(quat0, ref_quat)
        contacts = int((self.hand_object_contacts() < 0).sum())
        if p.reset_between_directions:
            mujoco.mj_getState(m, d, self._state, self._state_spec)

        n_dir = len(p.directions)
        disp = [math.nan] * n_dir
        rot = [math.nan] * n_dir
        force = p.force_per_mass * self.object_mass
        min_force_steps = round(p.quiescent_time / p.timestep)
        failed = False
        try:
            for k, direction in enumerate(p.directions):
                if failed and early_stop:
                    break
                if p.reset_between_directions:
                    mujoco.mj_setState(m, d, self._state, self._state_spec)
                d.xfrc_applied[self._obj_body, :3] = force * np.asarray(direction, dtype=np.float64)
                self._frame_phase = k
                phase = _ForcePhase(self, ref_com, ref_quat, stop_on_failure=early_stop)
                self._run_phase(p.force_steps, min_force_steps, phase.sample)
                failed = failed or phase.failed
                disp[k], rot[k] = phase.displacement, phase.rotation
        finally:
            d.xfrc_applied[self._obj_body, :3] = 0.0
        success = not failed
        return PhysicsResult(
            success=success,
            strict_success=success and run.penetration <= p.strict_penetration,
            displacement=tuple(disp),
            rotation=tuple(rot),
            max_displacement=max((x for x in disp if not math.isnan(x)), default=0.0),
            max_rotation=max((x for x in rot if not math.isnan(x)), default=0.0),
            settle_displacement=settle_disp,
            settle_rotation=settle_rot,
            initial_penetration=run.penetration,
            initial_self_penetration=run.self_penetration,
            contacts=contacts,
            stable=True,
            wall_time=time.perf_counter() - start,
            simulated_time=self._steps * p.timestep,
            protocol=p.name,
            trajectory=self._trajectory(),
        )

    def _failed(self, run: _Run, error: str, start: float) -> PhysicsResult:
        """The result of a run that ended in a simulator error: a failure that names it."""
        p = self.protocol
        self.data.xfrc_applied[:] = 0.0
        nan = (math.nan,) * len(p.directions)
        return PhysicsResult(
            success=False,
            strict_success=False,
            displacement=nan,
            rotation=nan,
            max_displacement=math.inf,
            max_rotation=math.inf,
            settle_displacement=math.inf,
            settle_rotation=math.inf,
            initial_penetration=run.penetration,
            initial_self_penetration=run.self_penetration,
            contacts=0,
            stable=False,
            wall_time=time.perf_counter() - start,
            simulated_time=self._steps * p.timestep,
            protocol=p.name,
            error=error,
            trajectory=self._trajectory(),
        )

    def simulate_batch(
        self, T_object_palm: Any, q: Any, *, early_stop: bool = True, closing_joints: Any = None
    ) -> list[PhysicsResult]:
        """:meth:`simulate` over B grasps: poses (B, 4, 4), joint values (B, D) or (B, F), and the
        joints each grasp's type closes (B, D) bool or None."""
        T = _as_numpy(T_object_palm)
        Q = _as_numpy(q)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or Q.ndim != 2 or len(Q) != len(T):
            raise ValueError(f"expected poses (B, 4, 4) and joint values (B, D); got {T.shape} and {Q.shape}")
        masks = [None] * len(T) if closing_joints is None else list(np.asarray(closing_joints))
        if len(masks) != len(T):
            raise ValueError(f"{len(masks)} closing_joints rows for {len(T)} grasps")
        return [
            self.simulate(T[i], Q[i], early_stop=early_stop, closing_joints=masks[i]) for i in range(len(T))
        ]


@dataclass
class _Run:
    """What a run has measured so far, kept for the result of a run that ends in an error."""

    penetration: float = math.nan
    self_penetration: float = math.nan


class _ForcePhase:
    """Largest displacement and rotation of the object during one force direction."""

    def __init__(self, sim: GraspSimulator, ref_com: np.ndarray, ref_quat: np.ndarray, stop_on_failure: bool):
        self.sim, self.ref_com, self.ref_quat, self.stop = sim, ref_com, ref_quat, stop_on_failure
        self.displacement = self.rotation = 0.0
        self.failed = False

    def sample(self) -> bool:
        """Record the current pose; True when the run should stop (failed, with early stop)."""
        com, quat = self.sim._object_pose()
        self.displacement = max(self.displacement, float(np.linalg.norm(com - self.ref_com)))
        self.rotation = max(self.rotation, _quat_angle(self.ref_quat, quat))
        p = self.sim.protocol
        self.failed = self.failed or self.displacement > p.max_displacement or self.rotation > p.max_rotation
        return self.failed and self.stop


_SIMULATORS: OrderedDict[tuple[int, str, PhysicsProtocol], tuple[Any, GraspSimulator]] = OrderedDict()
_SIMULATOR_CACHE_SIZE = 4


def simulate_grasp(
    gripper: HandSpec | GripperLike,
    obj_mesh: trimesh.Trimesh,
    T_object_palm: Any,
    q: np.ndarray | Sequence[float] | Mapping[str, float],
    protocol: PhysicsProtocol = GOAG_MJ_V1,
    *,
    early_stop: bool = True,
    record: bool = False,
    cache_dir: Path | str | None = None,
    closing_joints: np.ndarray | Sequence[bool] | None = None,
) -> PhysicsResult:
    """Test one grasp: palm pose ``T_object_palm`` (4, 4) in the object frame, joint values ``q``,
    the joints its type closes ``closing_joints`` (see :meth:`GraspSimulator.simulate`).

    The compiled scene is kept for the last few (gripper, object, protocol) triples, so calling
    this in a loop over one object's grasps compiles once. For many grasps prefer
    :class:`GraspSimulator` or :func:`goag.eval.sim.parallel.simulate_many`.
    """
    key = (id(gripper), mesh_hash(obj_mesh), protocol)
    entry = _SIMULATORS.get(key)
    if entry is None or entry[0] is not gripper:
        sim = GraspSimulator(gripper, obj_mesh, protocol, cache_dir=cache_dir)
        _SIMULATORS[key] = (gripper, sim)
        while len(_SIMULATORS) > _SIMULATOR_CACHE_SIZE:
            _SIMULATORS.popitem(last=False)
    else:
        sim = entry[1]
        _SIMULATORS.move_to_end(key)
    return sim.simulate(T_object_palm, q, early_stop=early_stop, record=record, closing_joints=closing_joints)
