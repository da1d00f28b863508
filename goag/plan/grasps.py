"""The result of planning: grasps with everything that produced them, saved without pickles.

A grasp is a palm pose ``T_object_palm`` (4, 4) plus joint values; :class:`Grasps` holds a batch of
them with their contacts, link labels, force-closure flags, energies and per-stage timings. Saved as
an NPZ of arrays plus a JSON file of metadata (schema ``goag-grasps/1``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..files import atomic_write, write_npz

SCHEMA = "goag-grasps/1"
_ARRAYS = (
    "T_object_palm",
    "q",
    "contacts",
    "contact_valid",
    "contact_links",
    "force_closure",
    "force_closure_tries",
    "max_penetration",
    "contact_distance",
)


@dataclass
class Grasps:
    """B grasps of one object by one gripper."""

    gripper: str
    object_name: str
    joint_names: list[str]
    """D optimised joints, the columns of ``q``."""
    link_names: list[str]
    """Link labels index this list."""
    T_object_palm: np.ndarray
    """(B, 4, 4) palm poses in the object frame [m]."""
    q: np.ndarray
    """(B, D) joint values [rad or m]."""
    contacts: np.ndarray
    """(B, K, 3) predicted contact points (selected basis points), palm frame [m]."""
    contact_valid: np.ndarray
    """(B, K) bool; padding slots are False."""
    contact_links: np.ndarray
    """(B, K) link label of each contact."""
    force_closure: np.ndarray
    """(B,) bool: the accepted contacts passed the force-closure check."""
    force_closure_checked: bool
    """False when planning skipped the check (then ``force_closure`` is all False)."""
    force_closure_tries: np.ndarray
    """(B,) latent samples tried per grasp."""
    energies: dict[str, np.ndarray]
    """Final energy terms per grasp: total, dist, pen, spen, joints."""
    max_penetration: np.ndarray
    """(B,) deepest penetration of the planned grasp [m], both ways: a hand point into the object
    or an object point into a link's convex hull (`goag.plan.closing.link_distances`)."""
    contact_distance: np.ndarray
    """(B,) mean distance from each contact to its assigned link [m]."""
    timings: dict[str, float] = field(default_factory=dict)
    """Wall time per stage [s]: ``prepare_object`` (the object's hull, field and surface tree, built
    once per object and then reused, 0 when they were), ``poses``, ``encode``,
    ``contacts_and_force_closure``, ``optimize``, ``closing``, ``ranking`` (with
    ``PlannerConfig.candidates`` > 1) and ``total`` (all of them)."""
    grasp_type: str | None = None
    """The grasp type they were planned for (`GraspPlanner.plan`); None: the mixture of all types."""

    def __len__(self) -> int:
        return len(self.q)

    def take(self, index: np.ndarray) -> Grasps:
        """The grasps at ``index`` (an integer array into the batch), in that order."""
        index = np.asarray(index)
        if index.ndim != 1 or not np.issubdtype(index.dtype, np.integer):
            raise ValueError(f"Grasps.take: expected a 1-D integer index, got {index.dtype} {index.shape}")
        arrays = {name: getattr(self, name)[index] for name in _ARRAYS}
        return replace(self, **arrays, energies={k: v[index] for k, v in self.energies.items()})

    def joint_values(self, i: int) -> dict[str, float]:
        """Joint values of grasp ``i`` by joint name."""
        return {n: float(v) for n, v in zip(self.joint_names, self.q[i], strict=True)}

    def summary(self) -> str:
        n = len(self)
        fc = (
            f"{int(self.force_closure.sum())}/{n} passed force closure"
            if self.force_closure_checked
            else "no FC"
        )
        t = self.timings.get("total", float("nan"))
        once = self.timings.get("prepare_object", 0.0)
        prepared = f" after {once:.2f} s preparing the object, once per object" if once >= 0.01 else ""
        return (
            f"{n} {self.grasp_type + ' ' if self.grasp_type else ''}grasps of {self.object_name} by {self.gripper}: {fc}; median penetration "
            f"{1000 * float(np.median(self.max_penetration)):.1f} mm, median contact distance "
            f"{1000 * float(np.nanmedian(self.contact_distance)):.1f} mm; {t:.2f} s "
            f"({(t - once) / max(n, 1):.4f} s/grasp{prepared})"
        )

    def save(self, path: Path | str) -> None:
        """Write ``<path>.npz`` (arrays) and ``<path>.json`` (metadata), each atomically."""
        path = Path(path).with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        arrays.update({f"energy_{k}": np.asarray(v) for k, v in self.energies.items()})
        meta = {
            "schema": SCHEMA,
            "gripper": self.gripper,
            "object": self.object_name,
            "num_grasps": len(self),
            "joint_names": self.joint_names,
            "link_names": self.link_names,
            "force_closure_checked": self.force_closure_checked,
            "grasp_type": self.grasp_type,
            "energy_terms": list(self.energies),
            "timings_s": self.timings,
            "frames": "T_object_palm maps palm-frame points to the object frame; contacts are in the palm frame",
            "units": "m, rad",
        }
        atomic_write(path, lambda f: write_npz(f, arrays))
        atomic_write(path.with_suffix(".json"), lambda f: f.write(json.dumps(meta, indent=2)), binary=False)

    @classmethod
    def load(cls, path: Path | str) -> Grasps:
        """Read grasps written by :meth:`save` (checks the schema)."""
        path = Path(path).with_suffix(".npz")
        meta = json.loads(path.with_suffix(".json").read_text())
        if meta.get("schema") != SCHEMA:
            raise ValueError(f"{path}: schema {meta.get('schema')!r}, expected {SCHEMA!r}")
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in _ARRAYS}
            energies = {k: data[f"energy_{k}"] for k in meta["energy_terms"]}
        return cls(
            gripper=meta["gripper"],
            object_name=meta["object"],
            joint_names=meta["joint_names"],
            link_names=meta["link_names"],
            force_closure_checked=meta["force_closure_checked"],
            energies=energies,
            timings=meta["timings_s"],
            grasp_type=meta.get("grasp_type"),
            **arrays,
        )
