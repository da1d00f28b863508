"""``goag benchmark``: success rate, seconds per grasp and diversity, laid out as the paper's Table II.

For every gripper × object × variant the planner produces ``grasps`` grasps (timed: generation only,
the physics test excluded, as the paper's "Efficiency" metric), then every grasp goes through the
MuJoCo physics test (:mod:`goag.eval.sim`) under each protocol of ``--protocol`` (default ``goag-mj-v1``,
joints held at the planned Q*; ``goag-mj-close``, the hand closing on the object as DRO-Grasp's
controller does; ``goag-mj-real``, the same closing at friction 0.6 with a 15° rotation limit): the
grasps are planned once and the same grasps are tested under every protocol. Reported per protocol
and variant:

- success rate, **strict** (a grasp whose initial hand–object penetration exceeds the protocol's
  ``strict_penetration`` fails; the headline figure, see goag/eval/sim/protocol.py) and plain,
  per gripper (pooled over its objects) and their mean over the grippers;
- seconds per grasp per gripper: planning wall time of all its objects / grasps planned (after one
  untimed warm-up call per gripper; building an object's distance field is part of the time);
- diversity T (m), R (rad), Q (rad) (:func:`goag.eval.metrics.diversity`) over the grasps that pass the
  strict test, computed per object (poses of different objects are in different frames) and
  averaged over objects, then over grippers;
- simulator errors: grasps whose simulation ended in a MuJoCo error (:attr:`PhysicsResult.error`),
  counted as failures and counted apart (``grasps.csv`` column ``error``).

Variants (:data:`VARIANTS`): ``goag`` (the method), ``no-fc`` (the paper's "w/o FC" ablation) and
one per other registered contact source (:mod:`goag.plan.contact_sources`), such as ``random`` (ĉ
replaced by random values near the object, the rest of the pipeline unchanged, so the learned
contact prior's value is measured, not assumed). Every variant of a gripper plans from the
same palm poses (same seeds), so their rates are paired comparisons: when ``goag`` and ``random``
both ran, each protocol's report adds, per gripper, the grasps (paired by object and index) that
only one of them held strictly and the exact McNemar p-value (:func:`goag.eval.metrics.mcnemar_exact`).

Grasp types (``--grasp-types c1 f34``, or ``all``; issue 30): each object is planned once per type
and variant (same seed, so GOAG and the random baseline, which then draws only where the type's
links reach, pair grasp by grasp within a type), every closing protocol asked for also runs as its
per-type closing (``goag-mj-close-type``: only the type's fingers close, beside the whole-hand wrap),
and each planned grasp is scored against its type (:mod:`goag.eval.conformity`: the Tversky index
of the links it touches, whether it conforms, the type it reached). The reports add, per gripper and
type, each variant's strict success under each protocol with the paired McNemar p, the share of the
strict successes that conform and the distribution of the reached types; the Table II rows then pool
every type's grasps. Without ``--grasp-types`` none of this runs and the reports are as before.

Outputs in ``--out`` (written by :mod:`goag.eval.reports`): ``grasps.csv`` (one row per protocol × grasp), ``objects.csv`` (one row per
protocol × gripper × variant × object), ``results.json`` (schema ``goag-benchmark/2``: one block per
protocol with its constants, rates, timings, diversity and paired comparison; command, git revision
and hardware once), ``results.md`` (one results section per protocol, then the paper's numbers as a
separate reference block), ``success.png`` (bar chart, one panel per protocol) and
``grasps/<gripper>/<variant>/<object>.npz`` (the planned grasps, the same for every protocol,
:meth:`goag.plan.grasps.Grasps.save`; ``<variant>/<type>/<object>.npz`` with grasp types). Our
numbers come from another simulator than the paper's (MuJoCo, not Isaac Gym): every report names
the protocol and its constants.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, NamedTuple

import numpy as np
import torch
import tyro
from tqdm.auto import tqdm

from ..errors import GoagError
from ..hand.gripper import available_grippers
from ..hand.mujoco_hand import HandSpec
from ..hand.taxonomy import Taxonomy
from ..models.checkpoint import WEIGHTS_DIR, check_weights, default_weights
from ..paths import OBJECTS_ROOT
from ..plan.grasps import Grasps
from ..plan.objects import DEMO_OBJECTS, SUPPORTED_EXTENSIONS, GraspObject, load_object
from ..plan.planner import GraspPlanner, PlannerConfig, PreparedObject
from ..plan.ranking import SELF_PENETRATION_LIMIT
from ..settings import carry_changes, changed_settings, format_changes
from .conformity import Conformity, ConformitySettings, grasp_conformity
from .datasets import DatasetObject, find_objects, resolve_set_list
from .environment import hardware
from .metrics import Diversity, diversity
from .reports import (
    format_object_table,
    format_paired_table,
    format_reached_table,
    format_table_ii,
    format_type_table,
    json_safe,
    write_reports,
)
from .results import VARIANTS, BenchmarkResults, CellResult, GraspRecord
from .sim import (
    GOAG_MJ_CLOSE,
    GOAG_MJ_REAL,
    GOAG_MJ_V1,
    PROTOCOLS,
    PhysicsProtocol,
    PhysicsResult,
    hand_spec,
    object_spec,
    simulate_many,
)
from .sim.mjcf import ObjectSpec

__all__ = [
    "PROTOCOLS",
    "BenchmarkCommand",
    "resolve_objects",
    "run_benchmark",
    "run_benchmark_command",
]

USER_PATH_BASE = OBJECTS_ROOT.parent
"""Relative object paths that do not exist as given are looked up from here (a checkout's root by
default, so ``objects/multidex_test.txt`` works from any folder)."""


@dataclass(frozen=True)
class BenchmarkCommand:
    """Plan grasps of an object set with each gripper and variant, test them in physics, and report
    success rate (strict and plain), seconds per grasp and diversity as the paper's Table II."""

    grippers: tuple[str, ...] = ("allegro", "barrett", "shadow")
    """Registered grippers; those without trained weights are skipped with a message."""
    objects: Path = DEMO_OBJECTS
    """A folder of meshes (YCB or ContactDB layout, see goag/eval/datasets.py), a set list (paths, or
    ``<dataset>/<name>`` lines such as ``objects/multidex_test.txt``), or one mesh file."""
    grasps: int = 100
    """Grasps planned per gripper × object × variant."""
    seed: int = 0
    """Seed of the palm poses and latent samples (the same for every variant)."""
    variants: tuple[str, ...] = tuple(VARIANTS)
    """Planner variants (names in goag.eval.results.VARIANTS): ``goag``, ``no-fc`` (the paper's
    "w/o FC") and one per other contact source, such as ``random`` (random-contact baseline)."""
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
        GOAG_MJ_REAL.name,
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
    grasp_types: tuple[str, ...] = ()
    """Grasp types to plan (``c1 f34``; ``all``: every type of each gripper's planner,
    `GraspPlanner.grasp_types`). Each object is planned once per type and variant, with the same
    seed, so that the variants pair grasp by grasp within a type; the closing protocols also run as
    their per-type closings (``goag-mj-close-type``), and the reports add the type conformity of the
    planned grasps and a per-type table. Empty (the default): the mixture of all types, as before."""
    conformity: ConformitySettings = field(default_factory=ConformitySettings)
    """How the links a typed grasp touches are scored against its type (goag/eval/conformity.py)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings of every variant, each a flag (``--planner.optimizer.penetration-margin
    0.001``, ``planner.closing:none``); the fields changed from the defaults are changed on each
    gripper's planner, and recorded in the reports."""
    device: str = "auto"
    """Planner device: ``cpu``, ``cuda`` or ``auto``."""
    threads: int | None = None
    """Torch CPU threads for planning (default: torch's choice); recorded with the hardware."""
    progress: bool = True
    """Show progress bars."""


PlannerFactory = Callable[[str], GraspPlanner]
"""Gripper name → its base planner (variants change its config); raise GoagError to skip it."""


# Objects ------------------------------------------------------------------------------------------


def _user_path(path: Path) -> Path:
    """The path as given, or relative to :data:`USER_PATH_BASE` when it does not exist as given."""
    path = Path(path).expanduser()
    if not path.exists() and not path.is_absolute() and (USER_PATH_BASE / path).exists():
        return USER_PATH_BASE / path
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


def object_labels(objects: Sequence[DatasetObject]) -> list[str]:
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


def object_specs(mesh: Any, protocols: Sequence[PhysicsProtocol]) -> dict[str, ObjectSpec]:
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
        list(zip(object_labels(entries), entries, strict=True)),
        desc="load objects",
        unit="obj",
        disable=not progress,
    ):
        try:
            obj = load_object(entry.path, scale=scale, name=label)
            if obj.mesh is None:
                raise GoagError("a point cloud has no mesh for the physics test")
            specs = object_specs(obj.mesh, protocols)
        except Exception as error:  # a bad file must not end the run: report it and go on
            failed[label] = f"{entry.path}: {type(error).__name__}: {error}"
            tqdm.write(f"skipping object {label}: {failed[label]}")
            continue
        prepared.append(_Prepared(label, entry, obj, specs))
    return prepared, failed


def _hull_objects(prepared: Sequence[_Prepared]) -> dict[str, str]:
    """Object → why it is simulated as its convex hull, for the objects CoACD did not split."""
    out: dict[str, str] = {}
    for p in prepared:
        for spec in p.specs.values():
            if spec.decomposition.method == "convex_hull":
                out[p.label] = spec.decomposition.note
    return out


# Planning -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Pretrained:
    """Gripper name → its planner with the shipped weights; a class, not a closure, so that it
    pickles into worker processes (``goag dataset``)."""

    device: str

    def __call__(self, name: str) -> GraspPlanner:
        # Checked before from_pretrained, which builds (or reads) the workspace first: a gripper
        # without weights is skipped at once.
        check_weights(name, default_weights(name))
        return GraspPlanner.from_pretrained(name, device=self.device)


def pretrained_factory(device: str) -> PlannerFactory:
    """The planners of the shipped weights on ``device`` (picklable)."""
    return _Pretrained(device)


def _with_config(base: GraspPlanner, overrides: dict[str, Any]) -> GraspPlanner:
    # with_config keeps the factory's planner as it is (a subclass and its state included).
    return base.with_config(replace(base.cfg, **overrides))


def _batch_seed(seed: int, batch: int) -> int:
    return int(np.random.SeedSequence([seed, batch]).generate_state(1)[0])


def concatenate_grasps(parts: Sequence[Grasps]) -> Grasps:
    """One :class:`Grasps` from several batches (contact slots padded to the widest batch); its
    grasp type is theirs when they share one, else None."""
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
        grasp_type=first.grasp_type if all(p.grasp_type == first.grasp_type for p in parts) else None,
    )


def plan_object(
    planner: GraspPlanner,
    obj: GraspObject | PreparedObject,
    n: int,
    seed: int,
    batch_size: int | None,
    grasp_type: str | None = None,
) -> tuple[Grasps, float]:
    """``n`` grasps of ``grasp_type`` (None: the mixture) in batches seeded from ``seed``, and the
    wall time [s] it took, the object's preparation included unless ``obj`` comes prepared (the
    returned arrays are on the CPU, so any asynchronous device work is included)."""
    size = n if batch_size is None else max(1, batch_size)
    parts = []
    start = time.perf_counter()
    prepared = obj if isinstance(obj, PreparedObject) else planner.prepare(obj)  # once for all batches
    once = time.perf_counter() - start
    for b, first in enumerate(range(0, n, size)):
        batch = min(size, n - first)
        parts.append(planner.plan(prepared, batch, seed=_batch_seed(seed, b), grasp_type=grasp_type))
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    grasps = concatenate_grasps(parts)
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
    conformity: Conformity | None,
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
        initial_self_penetration=float(r.initial_self_penetration),
        max_displacement=float(r.max_displacement),
        max_rotation=float(r.max_rotation),
        settle_displacement=float(r.settle_displacement),
        settle_rotation=float(r.settle_rotation),
        displacement=tuple(float(d) for d in r.displacement),
        stable=bool(r.stable),
        sim_contacts=int(r.contacts),
        force_closure=bool(grasps.force_closure[i]),
        force_closure_tries=int(grasps.force_closure_tries[i]),
        planner_penetration=float(grasps.max_penetration[i]),
        contact_distance=float(grasps.contact_distance[i]),
        energy_total=float(grasps.energies["total"][i]) if "total" in grasps.energies else math.nan,
        sim_wall_s=float(r.wall_time),
        error=r.error or "",
        grasp_type=grasps.grasp_type,
        tversky=math.nan if conformity is None else float(conformity.tversky[i]),
        conforms=conformity is not None and bool(conformity.conforms[i]),
        reached_type=None if conformity is None else conformity.reached_type[i],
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
        num_errors=sum(r.error is not None for r in results),
        num_crossed=sum(r.initial_self_penetration > SELF_PENETRATION_LIMIT for r in results),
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
        grasps_dir: where to save the planned grasps (``<gripper>/<variant>/<object>.npz``, with
            grasp types ``<gripper>/<variant>/<type>/<object>.npz``); None saves nothing.
    """
    started = time.perf_counter()
    protocols = named_protocols(cmd.protocols)
    if cmd.grasp_types:
        protocols = with_type_closings(protocols)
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
    factory = planner_factory or pretrained_factory(cmd.device)
    planners: dict[str, GraspPlanner] = {}
    hands: dict[str, HandSpec] = {}
    skipped: dict[str, str] = {}
    for gripper_name in cmd.grippers:
        try:
            planner = factory(gripper_name)
            planner.cfg = carry_changes(cmd.planner, PlannerConfig(), planner.cfg)
            planners[gripper_name] = planner
        except GoagError as error:
            skipped[gripper_name] = str(error)
            tqdm.write(f"skipping gripper {gripper_name}: {error}")
            continue
        hands[gripper_name] = hand_spec(planner.gripper)
    if not planners:
        raise GoagError(
            "no gripper could be benchmarked: " + "; ".join(f"{g}: {w}" for g, w in skipped.items())
        )
    grasp_types = (
        {name: _grasp_types(name, planner, cmd.grasp_types) for name, planner in planners.items()}
        if cmd.grasp_types
        else {}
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
        hull_objects=_hull_objects(prepared),
        config={
            **command_config(cmd),
            "weights": {name: _weights_used(planner) for name, planner in planners.items()},
        },
        grasp_types=grasp_types,
        conformity=cmd.conformity if grasp_types else None,
    )
    devices: dict[str, str] = {}
    for gripper_name, base in planners.items():
        devices[gripper_name] = str(base.device)
        # One untimed call first: lazy initialisation (kernels, caches) must not count against the
        # first variant timed.
        _with_config(base, {}).plan(prepared[0].obj, 1, seed=cmd.seed)
        taxonomy = base.taxonomy if grasp_types else None  # set for typed runs (_grasp_types)
        types: list[str | None] = list(grasp_types.get(gripper_name, [])) or [None]
        planned: list[_Planned] = []
        bar = tqdm(
            total=len(prepared) * len(cmd.variants) * len(types),
            desc=f"plan {gripper_name}",
            unit="set",
            disable=not cmd.progress,
        )
        for p in prepared:
            for v in cmd.variants:
                for t in types:
                    bar.set_postfix_str(" / ".join(x for x in (p.label, v, t) if x))
                    grasps, seconds = plan_object(
                        _with_config(base, VARIANTS[v].overrides),
                        p.obj,
                        cmd.grasps,
                        cmd.seed,
                        cmd.batch_size,
                        t,
                    )
                    if grasps_dir is not None:
                        folder = grasps_dir / gripper_name / v / (t or "")
                        grasps.save(folder / f"{file_name(p.label)}.npz")
                    conformity = None
                    if taxonomy is not None:
                        conformity = grasp_conformity(base.gripper, p.obj, grasps, taxonomy, cmd.conformity)
                    planned.append(_Planned(v, p, grasps, seconds, conformity))
                    bar.update(1)
        bar.close()
        poses = np.concatenate([x.grasps.T_object_palm for x in planned])
        qs = np.concatenate([x.grasps.q for x in planned])
        masks = None
        if taxonomy is not None:
            masks = np.concatenate([closing_rows(taxonomy, x.grasps) for x in planned])
        for protocol in protocols:
            sims = simulate_many(
                hands[gripper_name],
                [x.prepared.specs[protocol.name] for x in planned for _ in range(len(x.grasps))],
                (poses, qs),
                protocol,
                workers=cmd.workers,
                ray_address=cmd.ray_address,
                progress=cmd.progress,
                closing_joints=masks,
            )
            # One cell per variant and object, over all its grasp types.
            cells: dict[tuple[str, str, str], list[tuple[_Planned, list[PhysicsResult]]]] = {}
            offset = 0
            for x in planned:
                part = sims[offset : offset + len(x.grasps)]
                offset += len(x.grasps)
                label, source = x.prepared.label, x.prepared.entry.source
                results.records.extend(
                    _record(
                        protocol.name, gripper_name, x.variant, label, source, x.grasps, i, r, x.conformity
                    )
                    for i, r in enumerate(part)
                )
                cells.setdefault((x.variant, label, source), []).append((x, part))
            for (v, label, source), group in cells.items():
                results.cells.append(
                    _cell(
                        protocol.name,
                        gripper_name,
                        v,
                        label,
                        source,
                        concatenate_grasps([x.grasps for x, _ in group]),
                        sum(x.seconds for x, _ in group),
                        [r for _, part in group for r in part],
                    )
                )
    results.hardware = hardware(devices)
    results.wall_s = time.perf_counter() - started
    return results


class _Planned(NamedTuple):
    """One planning of a gripper: a variant's grasps of one object (and type)."""

    variant: str
    prepared: _Prepared
    grasps: Grasps
    seconds: float
    """Planning wall time [s]."""
    conformity: Conformity | None
    """The grasps scored against their type (None: planned without one)."""


def _grasp_types(gripper: str, planner: GraspPlanner, asked: Sequence[str]) -> list[str]:
    """The types ``--grasp-types`` asks of a gripper (``all``: every type of its planner), each
    once; an unknown one raises, naming the gripper's types."""
    known = planner.grasp_types
    if not known or planner.taxonomy is None:
        raise GoagError(f"--grasp-types: {gripper}'s planner has no grasp types (it has no taxonomy)")
    if "all" in asked:
        return list(known)
    unknown = [t for t in asked if t not in known]
    if unknown:
        raise GoagError(
            f"--grasp-types: unknown grasp type(s) {', '.join(unknown)} for {gripper}; its types are "
            f"{', '.join(known)} (or all)"
        )
    return list(dict.fromkeys(asked))


def with_type_closings(protocols: Sequence[PhysicsProtocol]) -> list[PhysicsProtocol]:
    """The protocols asked for, each closing one followed by its per-type closing
    (:meth:`PhysicsProtocol.type_closing`), each once."""
    out: list[PhysicsProtocol] = []
    for p in protocols:
        for q in (p, p.type_closing()) if p.closes else (p,):
            if q not in out:
                out.append(q)
    return out


def closing_rows(taxonomy: Taxonomy, grasps: Grasps) -> np.ndarray:
    """(B, D) bool: the joints the grasps' type closes, for the per-type closings."""
    assert grasps.grasp_type is not None, "planned without a type"
    return np.tile(taxonomy.closing_joints(grasps.grasp_type).cpu().numpy(), (len(grasps), 1))


def named_protocols(names: Sequence[str]) -> list[PhysicsProtocol]:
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


def file_name(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


def _weights_used(planner: GraspPlanner) -> dict[str, Any]:
    """Where a planner's checkpoints came from (its gripper's weights folder, from which
    `pretrained_factory` loads them, and each card's creation time and revision), so that a
    report names the weights its numbers belong to."""
    return {
        "folder": str(planner.gripper.folder / WEIGHTS_DIR),
        **{
            kind: {key: card.get(key) for key in ("created", "git_revision")}
            for kind, card in planner.cards.items()
        },
    }


def command_config(cmd: BenchmarkCommand) -> dict[str, Any]:
    """The command as JSON, its planner settings as the changes from the defaults (``path=value``)."""
    changes = format_changes(changed_settings(cmd.planner, PlannerConfig()))
    return json_safe({**dataclasses.asdict(cmd), "planner": changes})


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
        by_type = format_type_table(results, protocol.name)
        if by_type:
            print()
            print(by_type)
        print()
        print(format_object_table(results, protocol.name))
    reached = format_reached_table(results)
    if reached:
        print()
        print(reached)
    for g, why in results.skipped_grippers.items():
        print(f"skipped gripper {g}: {why}")
    for o, why in results.failed_objects.items():
        print(f"skipped object {o}: {why}")
    for o, why in results.hull_objects.items():
        print(f"object {o} simulated as its convex hull: {why}")
    print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    return results
