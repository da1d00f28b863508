"""``goag benchmark``: success rate, seconds per grasp and diversity, laid out as the paper's Table II.

For every gripper × object × variant the planner produces ``grasps`` grasps (timed: generation only,
the physics test excluded, as the paper's "Efficiency" metric), then every grasp goes through the
MuJoCo physics test (:mod:`goag.eval.sim`) under each protocol of ``--protocol`` (default ``goag-mj-v1``,
joints held at the planned Q*, and ``goag-mj-close``, the hand closing on the object): the grasps are
planned once and the same grasps are tested under every protocol. Reported per protocol and variant:

- success rate, **strict** (a grasp whose initial hand–object penetration exceeds the protocol's
  ``strict_penetration`` fails; the headline figure, see DESIGN.md "Physics success test") and plain,
  per gripper (pooled over its objects) and their mean over the grippers;
- seconds per grasp per gripper: planning wall time of all its objects / grasps planned (after one
  untimed warm-up call per gripper; building an object's distance field is part of the time);
- diversity T (m), R (rad), Q (rad) (:func:`goag.eval.metrics.diversity`) over the grasps that pass the
  strict test, computed per object (poses of different objects are in different frames) and
  averaged over objects, then over grippers.

Variants (:data:`VARIANTS`): ``goag`` (the method), ``no-fc`` (the paper's "w/o FC" ablation) and
``random`` (ĉ replaced by random values near the object, the rest of the pipeline unchanged, so the
learned contact prior's value is measured, not assumed). Every variant of a gripper plans from the
same palm poses (same seeds), so their rates are paired comparisons: when ``goag`` and ``random``
both ran, each protocol's report adds, per gripper, the grasps (paired by object and index) that
only one of them held strictly and the exact McNemar p-value (:func:`goag.eval.metrics.mcnemar_exact`).

Outputs in ``--out``: ``grasps.csv`` (one row per protocol × grasp), ``objects.csv`` (one row per
protocol × gripper × variant × object), ``results.json`` (schema ``goag-benchmark/2``: one block per
protocol with its constants, rates, timings, diversity and paired comparison; command, git revision
and hardware once), ``results.md`` (one results section per protocol, then the paper's numbers as a
separate reference block), ``success.png`` (bar chart, one panel per protocol) and
``grasps/<gripper>/<variant>/<object>.npz`` (the planned grasps, the same for every protocol,
:meth:`goag.plan.grasps.Grasps.save`). Our numbers come from another simulator than the paper's
(MuJoCo, not Isaac Gym): every report names the protocol and its constants.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
import torch
import tyro
from tqdm.auto import tqdm

from ..errors import GoagError
from ..hand.gripper import GRIPPERS_ROOT, available_grippers
from ..models.checkpoint import default_weights
from ..plan.grasps import Grasps
from ..plan.objects import SUPPORTED_EXTENSIONS, GraspObject, load_object
from ..plan.planner import GraspPlanner, PlannerConfig, planner_changes
from .datasets import DatasetObject, find_objects, resolve_set_list
from .metrics import Diversity, diversity, mcnemar_exact
from .sim import (
    GOAG_MJ_CLOSE,
    GOAG_MJ_V1,
    PROTOCOLS,
    PhysicsProtocol,
    PhysicsResult,
    hand_spec,
    object_spec,
    simulate_many,
)
from .sim.mjcf import HandSpec, ObjectSpec
from .sim.protocol import AXIS_DIRECTIONS, DIRECTION_LABELS

__all__ = [
    "PAPER_REFERENCE",
    "PROTOCOLS",
    "VARIANTS",
    "BenchmarkCommand",
    "BenchmarkResults",
    "CellResult",
    "GraspRecord",
    "GripperSummary",
    "PairedComparison",
    "format_object_table",
    "format_paired_table",
    "format_table_ii",
    "resolve_objects",
    "run_benchmark",
    "run_benchmark_command",
    "wilson_interval",
    "write_reports",
]

REPO_ROOT = GRIPPERS_ROOT.parent
DEFAULT_OBJECTS = REPO_ROOT / "objects" / "demo.txt"

VariantName = Literal["goag", "no-fc", "random"]


class Variant(NamedTuple):
    label: str
    """Row label in the tables."""
    description: str
    overrides: dict[str, Any]
    """:class:`~goag.plan.planner.PlannerConfig` fields changed from the base planner's config."""


VARIANTS: dict[str, Variant] = {
    "goag": Variant("GOAG", "the full pipeline (force-closure check with resampling)", {}),
    "no-fc": Variant("GOAG w/o FC", "the paper's ablation: no force-closure check", {"force_closure": False}),
    "random": Variant(
        "random contacts",
        "baseline: ĉ replaced by random values near the object, force closure and optimiser unchanged",
        {"contact_source": "random"},
    ),
}
"""The planner variants a benchmark can compare."""


class PaperRow(NamedTuple):
    method: str
    success: dict[str, float]
    """Gripper → success rate [%]."""
    average: float
    seconds_per_grasp: dict[str, float | None]
    """Gripper → s/grasp (None: "> 1800")."""
    diversity: tuple[float, float, float]
    """T (m), R (rad), Q (rad)."""


PAPER_REFERENCE: tuple[PaperRow, ...] = (
    PaperRow(
        "GOAG",
        {"barrett": 87.40, "allegro": 93.20, "shadow": 77.90},
        86.93,
        {"barrett": 0.18, "allegro": 0.19, "shadow": 0.20},
        (0.0479, 1.401, 0.3170),
    ),
    PaperRow(
        "GOAG w/o FC",
        {"barrett": 86.30, "allegro": 91.20, "shadow": 74.70},
        84.07,
        {"barrett": 0.09, "allegro": 0.13, "shadow": 0.15},
        (0.0480, 1.396, 0.3162),
    ),
    PaperRow(
        "DRO-Grasp",
        {"barrett": 78.30, "allegro": 75.80, "shadow": 63.30},
        72.47,
        {"barrett": 0.88, "allegro": 0.42, "shadow": 1.72},
        (0.0546, 1.515, 0.2892),
    ),
    PaperRow(
        "GenDexGrasp",
        {"barrett": 70.26, "allegro": 71.48, "shadow": 71.15},
        70.96,
        {"barrett": 9.78, "allegro": 16.45, "shadow": 14.65},
        (0.0519, 1.416, 0.2567),
    ),
)
"""The paper's Table II (Isaac Gym, MultiDex test set, GPU timings): a reference, never our results."""

PAPER_GRIPPERS = ("barrett", "allegro", "shadow")


@dataclass(frozen=True)
class BenchmarkCommand:
    """Plan grasps of an object set with each gripper and variant, test them in physics, and report
    success rate (strict and plain), seconds per grasp and diversity as the paper's Table II."""

    grippers: tuple[str, ...] = ("allegro", "barrett", "shadow")
    """Registered grippers; those without trained weights are skipped with a message."""
    objects: Path = DEFAULT_OBJECTS
    """A folder of meshes (YCB or ContactDB layout, see goag/eval/datasets.py), a set list (paths, or
    ``<dataset>/<name>`` lines such as ``objects/multidex_test.txt``), or one mesh file."""
    grasps: int = 100
    """Grasps planned per gripper × object × variant."""
    seed: int = 0
    """Seed of the palm poses and latent samples (the same for every variant)."""
    variants: tuple[VariantName, ...] = ("goag", "no-fc", "random")
    """Planner variants: ``goag``, ``no-fc`` (the paper's "w/o FC") and ``random`` (random-contact baseline)."""
    batch_size: int | None = 10
    """Grasps per planner call (the paper: 100 grasps in batches of 10); None plans all at once."""
    workers: int | None = None
    """Physics processes (default: the usable CPU cores)."""
    ray_address: str | None = None
    """Run the physics test as Ray tasks on this cluster (``auto``, ``ray://host:10001``)."""
    out: Path = Path("runs/benchmark")
    """Output folder (CSV, JSON, Markdown, PNG, planned grasps)."""
    protocols: Annotated[tuple[str, ...], tyro.conf.arg(name="protocol")] = (
        GOAG_MJ_V1.name,
        GOAG_MJ_CLOSE.name,
    )
    """Physics protocols (names in goag.eval.benchmark.PROTOCOLS): the grasps are planned once and the
    same grasps are tested under each; every report has one block per protocol."""
    ycb_root: Path | None = None
    """YCB folder for ``ycb/<name>`` set-list entries."""
    contactdb_root: Path | None = None
    """ContactDB/MultiDex folder for ``contactdb/<name>`` set-list entries."""
    dataset_root: Path | None = None
    """A folder holding one sub-folder per dataset (``contactdb/``, ``ycb/``; e.g. GenDexGrasp's
    ``data/object``); ``--ycb-root`` and ``--contactdb-root`` take precedence."""
    only: tuple[str, ...] = ()
    """Benchmark only the objects with these names."""
    max_objects: int | None = None
    """Benchmark only the first N objects of the set (quick runs)."""
    scale: float | None = None
    """Uniform scale applied to every object file (0.001 for files in millimetres)."""
    planner: tuple[str, ...] = ()
    """Planner settings changed for every variant, as ``field=value`` of ``PlannerConfig`` or
    ``optimizer.field=value`` of its ``OptimizeConfig`` (values as Python literals, e.g.
    ``optimizer.penetration_margin=0.001 optimizer.penetration_points='collision'``); recorded in
    the reports."""
    device: str = "auto"
    """Planner device: ``cpu``, ``cuda`` or ``auto``."""
    threads: int | None = None
    """Torch CPU threads for planning (default: torch's choice); recorded with the hardware."""
    progress: bool = True
    """Show progress bars."""


@dataclass(frozen=True)
class GraspRecord:
    """One planned grasp and its physics verdict under one protocol."""

    protocol: str
    """Name of the physics protocol that gave the verdict."""
    gripper: str
    variant: str
    object: str
    source: str
    index: int
    success: bool
    strict_success: bool
    initial_penetration: float
    """[m], from the physics test at t = 0."""
    max_displacement: float
    """[m] over the force phases (a lower bound after an early stop)."""
    settle_displacement: float
    """[m]."""
    displacement: tuple[float, ...]
    """[m] per force direction (NaN after an early stop)."""
    stable: bool
    sim_contacts: int
    force_closure: bool
    force_closure_tries: int
    planner_penetration: float
    """Deepest hand point inside the object after the optimisation (planner's SDF) [m]."""
    contact_distance: float
    """Mean contact-to-link distance after the optimisation [m]."""
    energy_total: float
    sim_wall_s: float


@dataclass(frozen=True)
class CellResult:
    """One protocol × gripper × variant × object."""

    protocol: str
    gripper: str
    variant: str
    object: str
    source: str
    num_grasps: int
    plan_wall_s: float
    """Wall time of planning all its grasps [s] (physics excluded; the same for every protocol)."""
    success_rate: float
    strict_success_rate: float
    diversity: Diversity
    """Over the strict successes (NaN with fewer than two)."""
    diversity_plain: Diversity
    """Over the plain successes."""
    mean_initial_penetration: float
    """[m]."""
    force_closure_rate: float
    """Share of grasps whose accepted contacts passed force closure (NaN when not checked)."""

    @property
    def seconds_per_grasp(self) -> float:
        return self.plan_wall_s / self.num_grasps if self.num_grasps else math.nan


@dataclass(frozen=True)
class GripperSummary:
    """One variant on one gripper under one protocol, over all its objects."""

    success_rate: float
    strict_success_rate: float
    seconds_per_grasp: float
    num_grasps: int
    num_objects: int
    diversity: Diversity
    """Mean over objects of the per-object diversity of the strict successes."""
    diversity_plain: Diversity


class PairedComparison(NamedTuple):
    """Two variants of one gripper under one protocol, grasp by grasp (paired by object and index:
    every variant plans grasp i of an object from the same palm pose and seeds)."""

    num_pairs: int
    strict_success_rate_a: float
    strict_success_rate_b: float
    only_a: int
    """Pairs whose grasp succeeded strictly with variant a and not with b."""
    only_b: int
    """Pairs whose grasp succeeded strictly with variant b and not with a."""
    p_value: float
    """Exact two-sided McNemar test of ``only_a`` against ``only_b``."""


PAIRED_VARIANTS = ("goag", "random")
"""The paired comparison every report carries when both variants ran: the method against the
random-contact baseline."""


@dataclass
class BenchmarkResults:
    """Everything a benchmark measured, with what it needs to be reported: the same planned grasps
    under one or more physics protocols (``cells`` and ``records`` name theirs)."""

    grippers: list[str]
    """Grippers benchmarked (in command order)."""
    variants: list[str]
    protocols: list[PhysicsProtocol]
    """Physics protocols the grasps were tested under (in command order)."""
    cells: list[CellResult]
    records: list[GraspRecord] = field(default_factory=list)
    objects: list[DatasetObject] = field(default_factory=list)
    """Objects benchmarked (loaded successfully)."""
    skipped_grippers: dict[str, str] = field(default_factory=dict)
    """Gripper → why it was skipped."""
    failed_objects: dict[str, str] = field(default_factory=dict)
    """Object (name or path) → why it could not be loaded or prepared."""
    hardware: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    wall_s: float = math.nan

    def protocol(self, name: str) -> PhysicsProtocol:
        """The protocol of this name."""
        for p in self.protocols:
            if p.name == name:
                return p
        raise KeyError(f"no protocol {name!r} in these results; they have {[p.name for p in self.protocols]}")

    def summary(self, protocol: str, variant: str, gripper: str) -> GripperSummary:
        """Pooled over the gripper's objects: rates weighted by grasps, s/grasp = time / grasps."""
        cells = [
            c for c in self.cells if c.protocol == protocol and c.variant == variant and c.gripper == gripper
        ]
        n = sum(c.num_grasps for c in cells)
        if n == 0:
            nan = Diversity(math.nan, math.nan, math.nan)
            return GripperSummary(math.nan, math.nan, math.nan, 0, len(cells), nan, nan)
        return GripperSummary(
            success_rate=sum(c.success_rate * c.num_grasps for c in cells) / n,
            strict_success_rate=sum(c.strict_success_rate * c.num_grasps for c in cells) / n,
            seconds_per_grasp=sum(c.plan_wall_s for c in cells) / n,
            num_grasps=n,
            num_objects=len(cells),
            diversity=_mean_diversity([c.diversity for c in cells]),
            diversity_plain=_mean_diversity([c.diversity_plain for c in cells]),
        )

    def overall(self, protocol: str, variant: str) -> dict[str, Any]:
        """Means over the grippers (the paper's "Avg."), and diversity averaged over grippers."""
        s = [self.summary(protocol, variant, g) for g in self.grippers]
        return {
            "success_rate": _nanmean([x.success_rate for x in s]),
            "strict_success_rate": _nanmean([x.strict_success_rate for x in s]),
            "num_grasps": sum(x.num_grasps for x in s),
            "diversity": _mean_diversity([x.diversity for x in s]),
            "diversity_plain": _mean_diversity([x.diversity_plain for x in s]),
        }

    def paired(self, protocol: str, gripper: str, a: str, b: str) -> PairedComparison | None:
        """Variant ``a`` against ``b`` on the gripper's grasps under ``protocol``, paired by
        (object, index); None unless both variants ran."""
        if a not in self.variants or b not in self.variants:
            return None
        outcome: dict[str, dict[tuple[str, int], bool]] = {a: {}, b: {}}
        for r in self.records:
            if r.protocol == protocol and r.gripper == gripper and r.variant in outcome:
                outcome[r.variant][(r.object, r.index)] = r.strict_success
        keys = sorted(outcome[a].keys() & outcome[b].keys())
        sa = [outcome[a][k] for k in keys]
        sb = [outcome[b][k] for k in keys]
        only_a = sum(x and not y for x, y in zip(sa, sb, strict=True))
        only_b = sum(y and not x for x, y in zip(sa, sb, strict=True))
        n = len(keys)
        return PairedComparison(
            num_pairs=n,
            strict_success_rate_a=sum(sa) / n if n else math.nan,
            strict_success_rate_b=sum(sb) / n if n else math.nan,
            only_a=only_a,
            only_b=only_b,
            p_value=mcnemar_exact(only_a, only_b),
        )


PlannerFactory = Callable[[str], GraspPlanner]
"""Gripper name → its base planner (variants change its config); raise GoagError to skip it."""


def _nanmean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def wilson_interval(rate: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate measured on ``n`` grasps (95 % for z = 1.96)."""
    if n == 0 or not math.isfinite(rate):
        return (math.nan, math.nan)
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def _mean_diversity(items: Sequence[Diversity]) -> Diversity:
    return Diversity(*(_nanmean([d[i] for d in items]) for i in range(3)))


# Objects ------------------------------------------------------------------------------------------


def _user_path(path: Path) -> Path:
    """The path as given, or relative to the repository root when it does not exist as given."""
    path = Path(path).expanduser()
    if not path.exists() and not path.is_absolute() and (REPO_ROOT / path).exists():
        return REPO_ROOT / path
    return path


def resolve_objects(
    objects: Path,
    ycb_root: Path | None = None,
    contactdb_root: Path | None = None,
    dataset_root: Path | None = None,
) -> list[DatasetObject]:
    """The objects ``--objects`` names: a folder, a set list (plain or dataset entries) or one file."""
    path = _user_path(objects)
    if path.is_dir():
        found = find_objects(path)
        if not found:
            raise GoagError(f"{path}: no mesh files found (extensions {' '.join(SUPPORTED_EXTENSIONS)})")
        return found
    if not path.is_file():
        raise GoagError(f"--objects {objects}: no such folder or file")
    if path.suffix.lower() in SUPPORTED_EXTENSIONS:
        return [DatasetObject(path.stem, path, "file")]
    base = _user_path(dataset_root) if dataset_root is not None else None
    roots = {
        "ycb": ycb_root if ycb_root is not None else (base / "ycb" if base else None),
        "contactdb": contactdb_root if contactdb_root is not None else (base / "contactdb" if base else None),
    }
    return resolve_set_list(path, roots)


def _labels(objects: Sequence[DatasetObject]) -> list[str]:
    """Unique object labels: the name, or ``<source>/<name>`` where names collide."""
    counts: dict[str, int] = {}
    for o in objects:
        counts[o.name] = counts.get(o.name, 0) + 1
    labels = [o.name if counts[o.name] == 1 else f"{o.source}/{o.name}" for o in objects]
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    return out


class _Prepared(NamedTuple):
    label: str
    entry: DatasetObject
    obj: GraspObject
    specs: dict[str, ObjectSpec]
    """Protocol name → the object as that protocol simulates it."""


def _coacd_settings(protocol: PhysicsProtocol) -> tuple[float, int, float]:
    return (protocol.coacd_threshold, protocol.coacd_max_parts, protocol.coacd_timeout)


def _object_specs(mesh: Any, protocols: Sequence[PhysicsProtocol]) -> dict[str, ObjectSpec]:
    """The object's spec under each protocol; protocols with the same CoACD settings share one
    convex decomposition (only the mass properties, from each protocol's density, are redone)."""
    specs: dict[str, ObjectSpec] = {}
    for protocol in protocols:
        same = next(
            (
                specs[q.name]
                for q in protocols
                if q.name in specs and _coacd_settings(q) == _coacd_settings(protocol)
            ),
            None,
        )
        decomposition = same.decomposition if same is not None else None
        specs[protocol.name] = object_spec(mesh, protocol, decomposition=decomposition)
    return specs


def _prepare_objects(
    entries: Sequence[DatasetObject],
    protocols: Sequence[PhysicsProtocol],
    scale: float | None,
    progress: bool,
) -> tuple[list[_Prepared], dict[str, str]]:
    prepared, failed = [], {}
    for label, entry in tqdm(
        list(zip(_labels(entries), entries, strict=True)),
        desc="load objects",
        unit="obj",
        disable=not progress,
    ):
        try:
            obj = load_object(entry.path, scale=scale, name=label)
            if obj.mesh is None:
                raise GoagError("a point cloud has no mesh for the physics test")
            specs = _object_specs(obj.mesh, protocols)
        except Exception as error:  # a bad file must not end the run: report it and go on
            failed[label] = f"{entry.path}: {type(error).__name__}: {error}"
            tqdm.write(f"skipping object {label}: {failed[label]}")
            continue
        prepared.append(_Prepared(label, entry, obj, specs))
    return prepared, failed


# Planning -----------------------------------------------------------------------------------------


def _pretrained_factory(device: str) -> PlannerFactory:
    def load(name: str) -> GraspPlanner:
        # Checked before from_pretrained, which builds (or reads) the workspace first: a gripper
        # without weights is skipped at once.
        stems = default_weights(name)
        missing = [k for k, stem in stems.items() if not stem.with_suffix(".safetensors").is_file()]
        if missing:
            folder = next(iter(stems.values())).parent
            raise GoagError(
                f"no trained {' and '.join(missing)} weights for gripper '{name}' in {folder}: "
                f"run `goag train --gripper {name}`"
            )
        return GraspPlanner.from_pretrained(name, device=device)

    return load


def _with_config(base: GraspPlanner, overrides: dict[str, Any]) -> GraspPlanner:
    # with_config keeps the factory's planner as it is (a subclass and its state included).
    return base.with_config(replace(base.cfg, **overrides))


def _batch_seed(seed: int, batch: int) -> int:
    return int(np.random.SeedSequence([seed, batch]).generate_state(1)[0])


def _concatenate(parts: Sequence[Grasps]) -> Grasps:
    """One :class:`Grasps` from several batches (contact slots padded to the widest batch)."""
    if len(parts) == 1:
        return parts[0]
    width = max(p.contacts.shape[1] for p in parts)

    def pad(a: np.ndarray, value: Any) -> np.ndarray:
        widths = [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2)
        return np.pad(a, widths, constant_values=value)

    first = parts[0]
    timings: dict[str, float] = {}
    for p in parts:
        for k, v in p.timings.items():
            timings[k] = timings.get(k, 0.0) + v
    return Grasps(
        gripper=first.gripper,
        object_name=first.object_name,
        joint_names=first.joint_names,
        link_names=first.link_names,
        T_object_palm=np.concatenate([p.T_object_palm for p in parts]),
        q=np.concatenate([p.q for p in parts]),
        contacts=np.concatenate([pad(p.contacts, 0.0) for p in parts]),
        contact_valid=np.concatenate([pad(p.contact_valid, False) for p in parts]),
        contact_links=np.concatenate([pad(p.contact_links, -1) for p in parts]),
        force_closure=np.concatenate([p.force_closure for p in parts]),
        force_closure_checked=first.force_closure_checked,
        force_closure_tries=np.concatenate([p.force_closure_tries for p in parts]),
        energies={k: np.concatenate([p.energies[k] for p in parts]) for k in first.energies},
        max_penetration=np.concatenate([p.max_penetration for p in parts]),
        contact_distance=np.concatenate([p.contact_distance for p in parts]),
        timings=timings,
    )


def _plan(
    planner: GraspPlanner, obj: GraspObject, n: int, seed: int, batch_size: int | None
) -> tuple[Grasps, float]:
    """``n`` grasps and the wall time [s] it took, the object's preparation included (the returned
    arrays are on the CPU, so any asynchronous device work is included)."""
    size = n if batch_size is None else max(1, batch_size)
    parts = []
    start = time.perf_counter()
    prepared = planner.prepare(obj)  # once for all batches
    once = time.perf_counter() - start
    for b, first in enumerate(range(0, n, size)):
        parts.append(planner.plan(prepared, min(size, n - first), seed=_batch_seed(seed, b)))
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    grasps = _concatenate(parts)
    grasps.timings["prepare_object"] = once
    grasps.timings["total"] = grasps.timings.get("total", 0.0) + once
    return grasps, time.perf_counter() - start


def _record(
    protocol: str,
    gripper: str,
    variant: str,
    label: str,
    source: str,
    grasps: Grasps,
    i: int,
    r: PhysicsResult,
) -> GraspRecord:
    return GraspRecord(
        protocol=protocol,
        gripper=gripper,
        variant=variant,
        object=label,
        source=source,
        index=i,
        success=bool(r.success),
        strict_success=bool(r.strict_success),
        initial_penetration=float(r.initial_penetration),
        max_displacement=float(r.max_displacement),
        settle_displacement=float(r.settle_displacement),
        displacement=tuple(float(d) for d in r.displacement),
        stable=bool(r.stable),
        sim_contacts=int(r.contacts),
        force_closure=bool(grasps.force_closure[i]),
        force_closure_tries=int(grasps.force_closure_tries[i]),
        planner_penetration=float(grasps.max_penetration[i]),
        contact_distance=float(grasps.contact_distance[i]),
        energy_total=float(grasps.energies["total"][i]) if "total" in grasps.energies else math.nan,
        sim_wall_s=float(r.wall_time),
    )


def _cell(
    protocol: str,
    gripper: str,
    variant: str,
    label: str,
    source: str,
    grasps: Grasps,
    plan_s: float,
    results: list[PhysicsResult],
) -> CellResult:
    ok = np.array([r.success for r in results], dtype=bool)
    strict = np.array([r.strict_success for r in results], dtype=bool)
    n = len(results)
    nan = Diversity(math.nan, math.nan, math.nan)

    def div(mask: np.ndarray) -> Diversity:
        return diversity(grasps.T_object_palm[mask], grasps.q[mask]) if mask.sum() >= 2 else nan

    return CellResult(
        protocol=protocol,
        gripper=gripper,
        variant=variant,
        object=label,
        source=source,
        num_grasps=n,
        plan_wall_s=plan_s,
        success_rate=float(ok.mean()) if n else math.nan,
        strict_success_rate=float(strict.mean()) if n else math.nan,
        diversity=div(strict),
        diversity_plain=div(ok),
        mean_initial_penetration=float(np.mean([r.initial_penetration for r in results])) if n else math.nan,
        force_closure_rate=float(grasps.force_closure.mean())
        if grasps.force_closure_checked and n
        else math.nan,
    )


def run_benchmark(
    cmd: BenchmarkCommand,
    planner_factory: PlannerFactory | None = None,
    grasps_dir: Path | None = None,
) -> BenchmarkResults:
    """Measure everything :class:`BenchmarkCommand` asks for (no report written): every gripper ×
    object × variant is planned once, and the same grasps are simulated under each protocol.

    Args:
        cmd: the benchmark settings.
        planner_factory: gripper name → base planner (default: the shipped trained weights,
            :meth:`GraspPlanner.from_pretrained`); a :class:`GoagError` skips that gripper.
        grasps_dir: where to save the planned grasps (``<gripper>/<variant>/<object>.npz``); None
            saves nothing.
    """
    started = time.perf_counter()
    protocols = _protocols(cmd.protocols)
    unknown_variants = [v for v in cmd.variants if v not in VARIANTS]
    if unknown_variants or not cmd.variants:
        raise GoagError(
            f"variants {list(unknown_variants)} unknown or none given; available: {', '.join(VARIANTS)}"
        )
    if cmd.grasps < 1:
        raise GoagError(f"--grasps must be >= 1, got {cmd.grasps}")
    registered = available_grippers()
    unknown = [g for g in cmd.grippers if g not in registered]
    if unknown:
        raise GoagError(f"unknown gripper(s) {', '.join(unknown)}; registered: {', '.join(registered)}")
    if cmd.threads is not None:
        torch.set_num_threads(cmd.threads)

    entries = resolve_objects(cmd.objects, cmd.ycb_root, cmd.contactdb_root, cmd.dataset_root)
    if cmd.only:
        missing = sorted(set(cmd.only) - {e.name for e in entries})
        if missing:
            raise GoagError(
                f"--only names objects not in {cmd.objects}: {', '.join(missing)}; "
                f"available: {', '.join(e.name for e in entries)}"
            )
        entries = [e for e in entries if e.name in cmd.only]
    if cmd.max_objects is not None:
        entries = entries[: cmd.max_objects]
    planner_changes(cmd.planner, PlannerConfig())  # a bad --planner fails here, before any loading
    factory = planner_factory or _pretrained_factory(cmd.device)
    planners: dict[str, GraspPlanner] = {}
    hands: dict[str, HandSpec] = {}
    skipped: dict[str, str] = {}
    for gripper_name in cmd.grippers:
        try:
            planner = factory(gripper_name)
            if cmd.planner:
                planner.cfg = planner_changes(cmd.planner, planner.cfg)
            planners[gripper_name] = planner
        except GoagError as error:
            skipped[gripper_name] = str(error)
            tqdm.write(f"skipping gripper {gripper_name}: {error}")
            continue
        hands[gripper_name] = hand_spec(planner.gripper)
        closing = [p.name for p in protocols if p.closes]
        if closing and not hands[gripper_name].closing:
            # Checked before any planning: the simulator would refuse only after it.
            raise GoagError(
                f"gripper '{gripper_name}' has no closing directions, which protocol(s) "
                f"{', '.join(closing)} need (gripper.toml [closing], see Gripper.closing_directions); "
                f"choose other protocols with --protocol, e.g. --protocol {GOAG_MJ_V1.name}"
            )
    if not planners:
        raise GoagError(
            "no gripper could be benchmarked: " + "; ".join(f"{g}: {w}" for g, w in skipped.items())
        )

    prepared, failed = _prepare_objects(entries, protocols, cmd.scale, cmd.progress)
    if not prepared:
        raise GoagError(f"none of the {len(entries)} objects could be loaded: " + "; ".join(failed.values()))

    results = BenchmarkResults(
        grippers=list(planners),
        variants=list(cmd.variants),
        protocols=protocols,
        cells=[],
        objects=[p.entry for p in prepared],
        skipped_grippers=skipped,
        failed_objects=failed,
        config=_config_dict(cmd),
    )
    devices: dict[str, str] = {}
    for gripper_name, base in planners.items():
        devices[gripper_name] = str(base.device)
        # One untimed call first: lazy initialisation (kernels, caches) must not count against the
        # first variant timed.
        _with_config(base, {}).plan(prepared[0].obj, 1, seed=cmd.seed)
        planned: list[tuple[str, _Prepared, Grasps, float]] = []
        bar = tqdm(
            total=len(prepared) * len(cmd.variants),
            desc=f"plan {gripper_name}",
            unit="set",
            disable=not cmd.progress,
        )
        for p in prepared:
            for v in cmd.variants:
                bar.set_postfix_str(f"{p.label} / {v}")
                grasps, seconds = _plan(
                    _with_config(base, VARIANTS[v].overrides), p.obj, cmd.grasps, cmd.seed, cmd.batch_size
                )
                if grasps_dir is not None:
                    grasps.save(grasps_dir / gripper_name / v / f"{_file_name(p.label)}.npz")
                planned.append((v, p, grasps, seconds))
                bar.update(1)
        bar.close()
        poses = np.concatenate([g.T_object_palm for _, _, g, _ in planned])
        qs = np.concatenate([g.q for _, _, g, _ in planned])
        for protocol in protocols:
            sims = simulate_many(
                hands[gripper_name],
                [p.specs[protocol.name] for _, p, g, _ in planned for _ in range(len(g))],
                (poses, qs),
                protocol,
                workers=cmd.workers,
                ray_address=cmd.ray_address,
                progress=cmd.progress,
            )
            offset = 0
            for v, p, grasps, seconds in planned:
                part = sims[offset : offset + len(grasps)]
                offset += len(grasps)
                results.records.extend(
                    _record(protocol.name, gripper_name, v, p.label, p.entry.source, grasps, i, r)
                    for i, r in enumerate(part)
                )
                results.cells.append(
                    _cell(protocol.name, gripper_name, v, p.label, p.entry.source, grasps, seconds, part)
                )
    results.hardware = _hardware(devices)
    results.wall_s = time.perf_counter() - started
    return results


def _protocols(names: Sequence[str]) -> list[PhysicsProtocol]:
    """The named protocols of :data:`PROTOCOLS`, in the order given."""
    if not names:
        raise GoagError(f"--protocol needs at least one name; available: {', '.join(PROTOCOLS)}")
    unknown = [n for n in names if n not in PROTOCOLS]
    if unknown:
        raise GoagError(f"unknown protocol(s) {', '.join(unknown)}; available: {', '.join(PROTOCOLS)}")
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise GoagError(f"--protocol names {', '.join(twice)} more than once")
    return [PROTOCOLS[n] for n in names]


def _file_name(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


# Reports ------------------------------------------------------------------------------------------


def _pct(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{100 * x:.1f}"


def _num(x: float, digits: int) -> str:
    return "—" if not math.isfinite(x) else f"{x:.{digits}f}"


def _rate(strict: float, plain: float) -> str:
    return f"{_pct(strict)} ({_pct(plain)})"


def _title(name: str) -> str:
    return name[:1].upper() + name[1:]


def _render(header: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = [
            "| " + " | ".join(header) + " |",
            "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|",
        ]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(r: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


def format_table_ii(results: BenchmarkResults, protocol: str, markdown: bool = False) -> str:
    """Our results under ``protocol`` in the layout of the paper's Table II: one row per variant;
    success % per gripper and their average as ``strict (plain)``, s/grasp per gripper, diversity
    over the strict successes. Preceded (text) or followed (Markdown) by a line naming the protocol."""
    g = results.grippers
    header = (
        ["method"]
        + [f"{_title(x)} %" for x in g]
        + ["Avg. %"]
        + [f"{_title(x)} s/grasp" for x in g]
        + ["T (m)", "R (rad)", "Q (rad)"]
    )
    rows = []
    for v in results.variants:
        s = [results.summary(protocol, v, x) for x in g]
        o = results.overall(protocol, v)
        d = o["diversity"]
        rows.append(
            [VARIANTS[v].label]
            + [_rate(x.strict_success_rate, x.success_rate) for x in s]
            + [_rate(o["strict_success_rate"], o["success_rate"])]
            + [_num(x.seconds_per_grasp, 3) for x in s]
            + [_num(d.T_m, 4), _num(d.R_rad, 3), _num(d.Q_rad, 4)]
        )
    note = (
        f"ours, MuJoCo protocol {protocol}; success % = strict (plain), strict: initial "
        f"penetration ≤ {results.protocol(protocol).strict_penetration * 1000:g} mm; s/grasp: generation only, "
        "physics excluded; diversity over strict successes, per object then averaged"
        + (
            f"; planner changes: {' '.join(results.config['planner'])}"
            if results.config.get("planner")
            else ""
        )
    )
    return (
        ("" if markdown else note + "\n")
        + _render(header, rows, markdown)
        + ("\n\n" + note if markdown else "")
    )


def format_object_table(results: BenchmarkResults, protocol: str, markdown: bool = False) -> str:
    """One row per gripper × object under ``protocol``; per variant ``strict (plain)`` success %,
    s/grasp and the mean initial penetration of its grasps."""
    header = (
        ["gripper", "object"] + [f"{VARIANTS[v].label} %" for v in results.variants] + ["s/grasp", "pen0 mm"]
    )
    by_key = {(c.gripper, c.variant, c.object): c for c in results.cells if c.protocol == protocol}
    rows = []
    for gripper in results.grippers:
        objects = list(dict.fromkeys(o for g, _, o in by_key if g == gripper))
        for obj in objects:
            cells = [by_key.get((gripper, v, obj)) for v in results.variants]
            rows.append(
                [gripper, obj]
                + [_rate(c.strict_success_rate, c.success_rate) if c else "—" for c in cells]
                + [
                    "/".join(_num(c.seconds_per_grasp, 3) for c in cells if c),
                    "/".join(_num(1000 * c.mean_initial_penetration, 1) for c in cells if c),
                ]
            )
    text = _render(header, rows, markdown)
    note = (
        f"protocol {protocol}; s/grasp and pen0 (mean initial penetration) per variant, in the column "
        "order above"
    )
    return text + ("\n\n" if markdown else "\n") + note


def format_paired_table(results: BenchmarkResults, protocol: str, markdown: bool = False) -> str:
    """GOAG against random contacts under ``protocol``, grasp by grasp: per gripper the paired
    grasps, both strict success rates, the grasps only one of them held strictly and the exact
    McNemar p-value; empty when the two variants did not both run."""
    a, b = PAIRED_VARIANTS
    pairs = {g: results.paired(protocol, g, a, b) for g in results.grippers}
    if any(x is None for x in pairs.values()):
        return ""
    la, lb = VARIANTS[a].label, VARIANTS[b].label
    header = ["gripper", "pairs", f"{la} %", f"{lb} %", f"only {la}", f"only {lb}", "McNemar p"]
    rows = [
        [g, str(x.num_pairs), _pct(x.strict_success_rate_a), _pct(x.strict_success_rate_b)]
        + [str(x.only_a), str(x.only_b), f"{x.p_value:.3f}" if x.p_value >= 0.001 else f"{x.p_value:.1e}"]
        for g, x in pairs.items()
        if x is not None
    ]
    note = (
        f"{la} against {lb}, protocol {protocol}: strict success of the same grasps (paired by object "
        "and index: same palm poses and seeds); only X = grasps only X held; exact two-sided McNemar test"
    )
    return (
        ("" if markdown else note + "\n")
        + _render(header, rows, markdown)
        + ("\n\n" + note if markdown else "")
    )


def format_paper_reference(markdown: bool = True) -> str:
    """The paper's Table II as a reference block (Isaac Gym, MultiDex test set, GPU timings)."""
    header = (
        ["method"]
        + [f"{_title(g)} %" for g in PAPER_GRIPPERS]
        + ["Avg. %", "s/grasp (B/A/S)", "T (m)", "R (rad)", "Q (rad)"]
    )
    rows = [
        [r.method]
        + [f"{r.success[g]:.2f}" for g in PAPER_GRIPPERS]
        + [f"{r.average:.2f}", " / ".join(f"{r.seconds_per_grasp[g]:.2f}" for g in PAPER_GRIPPERS)]
        + [f"{r.diversity[0]:.4f}", f"{r.diversity[1]:.3f}", f"{r.diversity[2]:.4f}"]
        for r in PAPER_REFERENCE
    ]
    return _render(header, rows, markdown)


def _json_safe(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Diversity):
        return {k: _json_safe(v) for k, v in x._asdict().items()}
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def _config_dict(cmd: BenchmarkCommand) -> dict[str, Any]:
    return _json_safe(dataclasses.asdict(cmd))


def _git() -> dict[str, Any]:
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {"revision": git("rev-parse", "HEAD"), "dirty": None if status is None else bool(status)}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _hardware(devices: dict[str, str]) -> dict[str, Any]:
    import mujoco

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": _cpu_name(),
        "cpu_count": os.cpu_count(),
        "usable_cores": cores,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        "mujoco": mujoco.__version__,
        "planner_devices": devices,
    }


def _protocol_json(results: BenchmarkResults, protocol: PhysicsProtocol) -> dict[str, Any]:
    """One protocol's block of the JSON report."""
    name = protocol.name
    variants = {}
    for v in results.variants:
        per = {}
        for g in results.grippers:
            s = results.summary(name, v, g)
            per[g] = {
                "success_rate": s.success_rate,
                "strict_success_rate": s.strict_success_rate,
                "strict_success_ci95": wilson_interval(s.strict_success_rate, s.num_grasps),
                "success_ci95": wilson_interval(s.success_rate, s.num_grasps),
                "seconds_per_grasp": s.seconds_per_grasp,
                "num_grasps": s.num_grasps,
                "num_objects": s.num_objects,
                "diversity": s.diversity,
                "diversity_plain": s.diversity_plain,
            }
        variants[v] = {
            "label": VARIANTS[v].label,
            "description": VARIANTS[v].description,
            "grippers": per,
            "overall": results.overall(name, v),
        }
    a, b = PAIRED_VARIANTS
    paired = {}
    for g in results.grippers:
        x = results.paired(name, g, a, b)
        if x is not None:
            paired[g] = {
                "pairs": x.num_pairs,
                f"{a}_strict_success_rate": x.strict_success_rate_a,
                f"{b}_strict_success_rate": x.strict_success_rate_b,
                f"only_{a}": x.only_a,
                f"only_{b}": x.only_b,
                "mcnemar_p": x.p_value,
            }
    return {
        "name": name,
        "description": protocol.describe(),
        "constants": dataclasses.asdict(protocol),
        "variants": variants,
        f"paired_{a}_vs_{b}": paired or None,
    }


def results_json(results: BenchmarkResults, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """The JSON report (schema ``goag-benchmark/2``): one block per protocol under ``protocols``
    (by name, in command order), the run's shared fields once; non-finite numbers become null."""
    a, b = PAIRED_VARIANTS
    return _json_safe(
        {
            "schema": "goag-benchmark/2",
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "protocols": {p.name: _protocol_json(results, p) for p in results.protocols},
            "metrics": {
                "success_rate": "share of grasps passing the physics test, pooled over the gripper's objects",
                "strict_success_rate": "the same, a grasp with initial penetration above strict_penetration fails (headline)",
                "overall": "mean over the benchmarked grippers (the paper's Avg.)",
                "ci95": "Wilson score interval of the rate over the gripper's grasps (grasps treated as independent)",
                "seconds_per_grasp": "planning wall time / grasps, physics excluded",
                "diversity": "std of T [m], R (rotation vector) [rad], Q [rad] over strict successes, per object, averaged",
                f"paired_{a}_vs_{b}": f"per gripper, {a} against {b} on the same grasps (paired by object and index): strict successes only one of them had, exact two-sided McNemar p; null unless both ran",
            },
            "variants": results.variants,
            "grippers": results.grippers,
            "skipped_grippers": results.skipped_grippers,
            "objects": [{"name": o.name, "path": str(o.path), "source": o.source} for o in results.objects],
            "failed_objects": results.failed_objects,
            "config": results.config,
            "command": list(argv) if argv is not None else sys.argv,
            "git": _git(),
            "hardware": results.hardware,
            "wall_s": results.wall_s,
            "paper_reference_isaac_gym_multidex": {
                r.method: {
                    "success_percent": r.success,
                    "average_percent": r.average,
                    "seconds_per_grasp_gpu": r.seconds_per_grasp,
                    "diversity": dict(zip(("T_m", "R_rad", "Q_rad"), r.diversity, strict=True)),
                }
                for r in PAPER_REFERENCE
            },
        }
    )


GRASP_COLUMNS = (
    "protocol",
    "gripper",
    "variant",
    "object",
    "source",
    "grasp",
    "success",
    "strict_success",
    "initial_penetration_m",
    "max_displacement_m",
    "settle_displacement_m",
    "stable",
    "sim_contacts",
    "force_closure",
    "force_closure_tries",
    "planner_penetration_m",
    "contact_distance_m",
    "energy_total",
    "sim_wall_s",
)
"""Columns of ``grasps.csv`` (then one ``displacement_<dir>_m`` column per force direction)."""

OBJECT_COLUMNS = (
    "protocol",
    "gripper",
    "variant",
    "object",
    "source",
    "grasps",
    "success_rate",
    "strict_success_rate",
    "seconds_per_grasp",
    "plan_wall_s",
    "diversity_T_m",
    "diversity_R_rad",
    "diversity_Q_rad",
    "diversity_plain_T_m",
    "diversity_plain_R_rad",
    "diversity_plain_Q_rad",
    "mean_initial_penetration_m",
    "force_closure_rate",
)
"""Columns of ``objects.csv``."""


def _direction_labels(protocol: PhysicsProtocol) -> list[str]:
    return [
        DIRECTION_LABELS[AXIS_DIRECTIONS.index(d)] if d in AXIS_DIRECTIONS else f"d{i}"
        for i, d in enumerate(protocol.directions)
    ]


def _write_csvs(results: BenchmarkResults, out: Path) -> None:
    # One displacement column per direction of any protocol (all named ones share the six axes); a
    # row leaves the columns of directions its protocol does not push along empty.
    labels = {p.name: _direction_labels(p) for p in results.protocols}
    dirs = list(dict.fromkeys(d for p in results.protocols for d in labels[p.name]))
    with open(out / "grasps.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*GRASP_COLUMNS, *(f"displacement_{d}_m" for d in dirs)])
        for r in results.records:
            by_label = dict(zip(labels[r.protocol], r.displacement, strict=True))
            w.writerow(
                [
                    r.protocol,
                    r.gripper,
                    r.variant,
                    r.object,
                    r.source,
                    r.index,
                    int(r.success),
                    int(r.strict_success),
                    r.initial_penetration,
                    r.max_displacement,
                    r.settle_displacement,
                    int(r.stable),
                    r.sim_contacts,
                    int(r.force_closure),
                    r.force_closure_tries,
                    r.planner_penetration,
                    r.contact_distance,
                    r.energy_total,
                    r.sim_wall_s,
                    *(by_label.get(d, "") for d in dirs),
                ]
            )
    with open(out / "objects.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(OBJECT_COLUMNS)
        for c in results.cells:
            w.writerow(
                [
                    c.protocol,
                    c.gripper,
                    c.variant,
                    c.object,
                    c.source,
                    c.num_grasps,
                    c.success_rate,
                    c.strict_success_rate,
                    c.seconds_per_grasp,
                    c.plan_wall_s,
                    *c.diversity,
                    *c.diversity_plain,
                    c.mean_initial_penetration,
                    c.force_closure_rate,
                ]
            )


def _plot(results: BenchmarkResults, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    groups = [_title(g) for g in results.grippers] + ["Avg."]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    width = 0.8 / max(len(results.variants), 1)
    panels = len(results.protocols)
    fig, axes = plt.subplots(
        1, panels, figsize=((1.6 + 1.4 * len(groups)) * panels, 4.2), dpi=120, sharey=True, squeeze=False
    )
    x = np.arange(len(groups))
    handles = [
        Patch(color=colors[k % len(colors)], label=f"{VARIANTS[v].label} (strict)")
        for k, v in enumerate(results.variants)
    ]
    handles.append(Patch(fill=False, edgecolor="grey", linestyle="--", label="plain rate (outline)"))
    for ax, protocol in zip(axes[0], results.protocols, strict=True):
        for k, v in enumerate(results.variants):
            summaries = [results.summary(protocol.name, v, g) for g in results.grippers]
            o = results.overall(protocol.name, v)
            strict = [100 * s.strict_success_rate for s in summaries] + [100 * o["strict_success_rate"]]
            plain = [100 * s.success_rate for s in summaries] + [100 * o["success_rate"]]
            pos = x - 0.4 + width * (k + 0.5)
            color = colors[k % len(colors)]
            ax.bar(pos, plain, width, fill=False, edgecolor=color, linestyle="--", linewidth=1.0)
            ax.bar(pos, strict, width, color=color)
            for px, value in zip(pos, strict, strict=True):
                if math.isfinite(value):
                    ax.text(px, value + 1, f"{value:.0f}", ha="center", va="bottom", fontsize=6)
        ax.set_xticks(x, groups)
        ax.set_ylim(0, 105)
        ax.set_title(f"MuJoCo {protocol.name}", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("success rate [%]")
    fig.suptitle("goag benchmark, ours", fontsize=10)
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=len(handles), frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def _markdown(results: BenchmarkResults, report: dict[str, Any]) -> str:
    hw = report["hardware"]
    git = report["git"]
    objects = ", ".join(o.name for o in results.objects)
    cfg = results.config
    names = ", ".join(f"`{p.name}`" for p in results.protocols)
    lines = [
        f"# goag benchmark — ours (MuJoCo, protocol{'s' if len(results.protocols) > 1 else ''} {names})",
        "",
        f"- command: `{' '.join(report['command'])}`",
        f"- git revision: `{git['revision']}`{' (uncommitted changes)' if git['dirty'] else ''}",
        f"- hardware: {hw.get('cpu')}, {hw.get('usable_cores')} usable cores, torch {hw.get('torch')} "
        f"({hw.get('torch_threads')} threads), CUDA: {hw.get('cuda') or 'none'}, planner devices "
        f"{hw.get('planner_devices')}, MuJoCo {hw.get('mujoco')}",
        f"- objects ({len(results.objects)}, from `{cfg.get('objects')}`): {objects}",
        f"- {cfg.get('grasps')} grasps per gripper × object × variant, batches of {cfg.get('batch_size') or 'all'}, "
        f"seed {cfg.get('seed')}; planned once, the same grasps simulated under each protocol; total "
        f"wall time {results.wall_s:.0f} s",
        "- variants: "
        + "; ".join(f"**{VARIANTS[v].label}**: {VARIANTS[v].description}" for v in results.variants),
        "",
    ]
    for protocol in results.protocols:
        name = protocol.name
        lines += [
            f"## Results: `{name}` (layout of the paper's Table II)",
            "",
            protocol.describe(),
            "",
            format_table_ii(results, name, markdown=True),
            "",
        ]
        paired = format_paired_table(results, name, markdown=True)
        if paired:
            lines += [
                f"### {VARIANTS[PAIRED_VARIANTS[0]].label} against {VARIANTS[PAIRED_VARIANTS[1]].label}, paired: `{name}`",
                "",
                paired,
                "",
            ]
        lines += [f"### Per object: `{name}`", "", format_object_table(results, name, markdown=True), ""]
    if results.skipped_grippers or results.failed_objects:
        lines += ["## Skipped", ""]
        lines += [f"- gripper {g}: {why}" for g, why in results.skipped_grippers.items()]
        lines += [f"- object {o}: {why}" for o, why in results.failed_objects.items()]
        lines += [""]
    lines += [
        "## Paper (Isaac Gym, MultiDex) — reference only, not measured here",
        "",
        "> The paper's Table II: Isaac Gym (not MuJoCo), the 10 MultiDex test objects, GPU timings "
        "(RTX 4090 / A100). Not comparable number for number with the rows above: other simulator, "
        "other protocol details, and other objects unless `--objects objects/multidex_test.txt`.",
        "",
        format_paper_reference(markdown=True),
        "",
    ]
    return "\n".join(lines)


def write_reports(results: BenchmarkResults, out: Path, argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Write ``grasps.csv``, ``objects.csv``, ``results.json``, ``results.md`` and ``success.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = results_json(results, argv)
    _write_csvs(results, out)
    (out / "results.json").write_text(json.dumps(report, indent=2, ensure_ascii=False) + "\n")
    (out / "results.md").write_text(_markdown(results, report), encoding="utf-8")
    _plot(results, out / "success.png")
    return {
        k: out / f
        for k, f in [
            ("grasps_csv", "grasps.csv"),
            ("objects_csv", "objects.csv"),
            ("json", "results.json"),
            ("markdown", "results.md"),
            ("png", "success.png"),
        ]
    }


def run_benchmark_command(
    cmd: BenchmarkCommand, planner_factory: PlannerFactory | None = None, argv: Sequence[str] | None = None
) -> BenchmarkResults:
    """``goag benchmark``: measure, print the tables, write every report into ``cmd.out``."""
    results = run_benchmark(cmd, planner_factory, grasps_dir=Path(cmd.out) / "grasps")
    paths = write_reports(results, cmd.out, argv)
    for protocol in results.protocols:
        print()
        print(f"== {protocol.name} ==")
        print(protocol.describe())
        print()
        print(format_table_ii(results, protocol.name))
        paired = format_paired_table(results, protocol.name)
        if paired:
            print()
            print(paired)
        print()
        print(format_object_table(results, protocol.name))
    for g, why in results.skipped_grippers.items():
        print(f"skipped gripper {g}: {why}")
    for o, why in results.failed_objects.items():
        print(f"skipped object {o}: {why}")
    print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    return results
