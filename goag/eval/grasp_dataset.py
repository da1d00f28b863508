"""``goag dataset``: a validated grasp dataset of one hand on an object set.

Each object is planned and tested under the protocols asked for, in chunks of grasps (one chunk is
one task for a worker). A worker loads the planner once and keeps the object it last prepared, so
consecutive chunks of an object pay for its distance field and convex decomposition once. The
writer in the calling process collects the chunks of an object and writes its folder once all of
them are in::

    <out>/dataset.json                 what the dataset is made of (gripper, grasps, protocols, seed)
    <out>/<object>/grasps.npz, .json   the grasps (:meth:`goag.plan.grasps.Grasps.save`)
    <out>/<object>/physics.csv         one row per grasp and protocol: the verdict and its measures
    <out>/<object>/object.json         the object's source, counts and success per protocol
    <out>/<object>/timings.json        planning and physics seconds (the one file that varies)
    <out>/summary.json, summary.md     every object's counts and success, the objects that failed

Every file but ``timings.json`` is the same byte for byte whenever the same settings make it. An
object's folder is written under a temporary name and renamed into place, so a folder that
exists is complete: a run that is interrupted leaves whole objects and nothing half-written, and
the next run with the same settings skips the objects already there. Grasp i of an object comes
from a seed made of the dataset's seed, the object's label and i's chunk, so the same settings
give the same grasps whatever the number of workers and whatever was made before.

Objects that cannot be read or planned (a broken file, an empty mesh, a mesh the planner cannot
hold) are listed in the summary with the reason, and the run goes on.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, NamedTuple

import numpy as np
import torch
import tyro
from tqdm.auto import tqdm

from ..errors import GoagError
from ..files import atomic_write
from ..plan.grasps import Grasps
from ..plan.objects import DEMO_OBJECTS, load_object
from ..plan.planner import PlannerConfig
from ..settings import carry_changes, changed_settings, format_changes
from .benchmark import (
    PlannerFactory,
    closing_rows,
    concatenate_grasps,
    file_name,
    named_protocols,
    object_labels,
    object_specs,
    plan_object,
    pretrained_factory,
    resolve_objects,
    with_type_closings,
)
from .reports import json_safe
from .sim import GOAG_MJ_CLOSE, PhysicsProtocol, PhysicsResult, hand_spec, simulate_many
from .workers import default_workers, run_tasks

__all__ = ["DatasetCommand", "DatasetSummary", "make_dataset"]

FORMAT = "goag-dataset/1"
"""``dataset.json``'s format; a folder of another format is refused, not overwritten."""

_TEMPORARY = ".partial-"
"""Prefix of an object's folder while it is written (removed at the start of the next run)."""

_PHYSICS_COLUMNS = (
    "grasp",
    "protocol",
    "success",
    "strict_success",
    "max_displacement_m",
    "max_rotation_rad",
    "settle_displacement_m",
    "initial_penetration_m",
    "initial_self_penetration_m",
    "sim_contacts",
    "error",
)


@dataclass(frozen=True)
class DatasetCommand:
    """Plan ``grasps`` grasps of every object with one hand, test each in physics, and write them with
    their verdicts, object by object, resumable."""

    gripper: str = "allegro"
    """Registered gripper name (``grippers/<name>/``, trained weights needed)."""
    objects: Path = DEMO_OBJECTS
    """A folder of meshes, a set list or one mesh file (as ``goag benchmark --objects``)."""
    grasps: int = 100
    """Grasps per object."""
    out: Path = Path("runs/dataset")
    """Output folder; a second run with the same settings adds only the objects not yet written."""
    protocols: Annotated[tuple[str, ...], tyro.conf.arg(name="protocol")] = (GOAG_MJ_CLOSE.name,)
    """Physics protocols each grasp is tested under (names in goag.eval.benchmark.PROTOCOLS)."""
    grasp_type: str | None = None
    """Plan grasps of this type (``planner.grasp_types``; the closing protocols then also run as their
    per-type closings); None: the mixture of all types."""
    seed: int = 0
    """Seed of the palm poses and latent samples."""
    chunk: int | None = None
    """Grasps per task (of one object); None: one task per object. Chunks of one object may go to
    different workers, which then each prepare it (its distance field and decomposition)."""
    batch_size: int | None = 10
    """Grasps per planner call within a chunk; None plans the chunk at once."""
    workers: int | None = None
    """Worker processes (or Ray actors), each with its own planner and one torch thread (default:
    the usable CPU cores; on Ray, the cluster's CPUs); 1 without ``--ray-address`` runs everything
    in this process."""
    ray_address: str | None = None
    """Run the workers as actors on this Ray cluster (``auto``, ``ray://host:10001``; ``local``
    starts one here); needs ``pip install goag[ray]``. A lost worker costs only its chunks, which
    run again on a new one."""
    scale: float | None = None
    """Uniform scale applied to every object file (0.001 for files in millimetres)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings (``--planner.optimizer.iterations 300``); changes from the defaults are
    recorded in ``dataset.json``."""
    device: str = "auto"
    """Planner device: ``cpu``, ``cuda`` or ``auto``."""
    progress: bool = True
    """Show a progress bar (grasps, objects, ETA)."""


class DatasetSummary(NamedTuple):
    """What a run left in the folder: every written object's counts, and the objects that failed."""

    objects: dict[str, dict[str, Any]]
    """Label → the object's ``object.json``."""
    failed: dict[str, str]
    """Label → why it could not be made (this run)."""
    written: list[str]
    """The objects this run wrote (the others were there already)."""


@dataclass(frozen=True)
class _Chunk:
    label: str
    path: str
    first: int
    count: int
    seed: int


class _ChunkResult(NamedTuple):
    label: str
    first: int
    grasps: Grasps | None
    physics: dict[str, list[PhysicsResult]]
    plan_s: float
    physics_s: float
    error: str | None

    @property
    def grasps_planned(self) -> int:
        return 0 if self.grasps is None else len(self.grasps)


def chunk_seed(seed: int, label: str, first: int) -> int:
    """The seed of the chunk of ``label`` starting at grasp ``first``: independent of which worker
    plans it and of the objects before it."""
    return int(np.random.SeedSequence([seed, zlib.crc32(label.encode()), first]).generate_state(1)[0])


def _protocols(cmd: DatasetCommand) -> list[PhysicsProtocol]:
    """The protocols each grasp is tested under: those asked for, and for a grasp type also the
    per-type closings of the closing ones (as ``goag benchmark --grasp-types``)."""
    protocols = named_protocols(cmd.protocols)
    return with_type_closings(protocols) if cmd.grasp_type is not None else protocols


# Workers ------------------------------------------------------------------------------------------


class _Worker:
    """Plans and tests chunks with one planner, keeping the object it prepared last."""

    def __init__(self, factory: PlannerFactory, cmd: DatasetCommand):
        self.cmd = cmd
        self.planner = factory(cmd.gripper)
        self.planner.cfg = carry_changes(cmd.planner, PlannerConfig(), self.planner.cfg)
        if cmd.grasp_type is not None and cmd.grasp_type not in self.planner.grasp_types:
            raise GoagError(
                f"--grasp-type {cmd.grasp_type}: not a type of {cmd.gripper}'s planner "
                f"(its types: {', '.join(self.planner.grasp_types) or 'none'})"
            )
        self.protocols = _protocols(cmd)
        self.hand = hand_spec(self.planner.gripper)
        self._object: tuple[str, Any, Any, dict[str, Any]] | None = None

    def _prepared(self, chunk: _Chunk) -> tuple[Any, dict[str, Any]]:
        if self._object is None or self._object[0] != chunk.label:
            obj = load_object(Path(chunk.path), scale=self.cmd.scale, name=chunk.label)
            if obj.mesh is None:
                raise GoagError("a point cloud has no mesh for the physics test")
            specs = object_specs(obj.mesh, self.protocols)
            self._object = (chunk.label, obj, self.planner.prepare(obj), specs)
        return self._object[2], self._object[3]

    def run(self, chunk: _Chunk) -> _ChunkResult:
        try:
            start = time.perf_counter()
            prepared, specs = self._prepared(chunk)
            grasps, _ = plan_object(
                self.planner, prepared, chunk.count, chunk.seed, self.cmd.batch_size, self.cmd.grasp_type
            )
            planned = time.perf_counter()
            masks = None
            if self.cmd.grasp_type is not None and self.planner.taxonomy is not None:
                masks = closing_rows(self.planner.taxonomy, grasps)
            physics = {
                p.name: simulate_many(
                    self.hand,
                    specs[p.name],
                    (grasps.T_object_palm, grasps.q),
                    p,
                    workers=1,
                    progress=False,
                    closing_joints=masks,
                )
                for p in self.protocols
            }
            return _ChunkResult(
                chunk.label,
                chunk.first,
                grasps,
                physics,
                planned - start,
                time.perf_counter() - planned,
                None,
            )
        except Exception as error:  # a bad object must not end the run: report it and go on
            return _ChunkResult(
                chunk.label, chunk.first, None, {}, 0.0, 0.0, f"{type(error).__name__}: {error}"
            )


@dataclass(frozen=True)
class _MakeWorker:
    """Makes a dataset worker (picklable). In a worker process it takes one torch thread, since
    the workers, not torch's threads, share the machine."""

    factory: PlannerFactory
    cmd: DatasetCommand
    made: _Worker | None = None
    """The worker already made in this process, for a run in this process."""

    def __call__(self) -> _Worker:
        if self.made is not None:
            return self.made
        torch.set_num_threads(1)
        return _Worker(self.factory, self.cmd)


def _run_chunk(worker: _Worker, chunk: _Chunk) -> _ChunkResult:
    return worker.run(chunk)


# Writing ------------------------------------------------------------------------------------------


def _physics_csv(physics: dict[str, list[PhysicsResult]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(_PHYSICS_COLUMNS)
    for name, results in physics.items():
        for i, r in enumerate(results):
            writer.writerow(
                [
                    i,
                    name,
                    int(r.success),
                    int(r.strict_success),
                    f"{r.max_displacement:.6g}",
                    f"{r.max_rotation:.6g}",
                    f"{r.settle_displacement:.6g}",
                    f"{r.initial_penetration:.6g}",
                    f"{r.initial_self_penetration:.6g}",
                    r.contacts,
                    r.error or "",
                ]
            )
    return buffer.getvalue()


def _write_object(out: Path, label: str, source: str, parts: list[_ChunkResult]) -> dict[str, Any]:
    """Write one object's folder under a temporary name, then rename it into place."""
    parts = sorted(parts, key=lambda p: p.first)
    grasps = concatenate_grasps([p.grasps for p in parts if p.grasps is not None])
    physics = {name: [r for p in parts for r in p.physics[name]] for name in parts[0].physics}
    record = {
        "object": label,
        "source": source,
        "num_grasps": len(grasps),
        "grasp_type": grasps.grasp_type,
        "success": {name: int(sum(r.success for r in rs)) for name, rs in physics.items()},
        "strict_success": {name: int(sum(r.strict_success for r in rs)) for name, rs in physics.items()},
        "sim_errors": {name: int(sum(r.error is not None for r in rs)) for name, rs in physics.items()},
    }
    # Times vary from run to run: they get their own file, so that every other file of the
    # dataset is the same byte for byte whenever the same settings make it.
    timings = {
        "plan_s": round(sum(p.plan_s for p in parts), 3),
        "physics_s": round(sum(p.physics_s for p in parts), 3),
        "planner_s": grasps.timings,
    }
    final = out / file_name(label)
    partial = out / f"{_TEMPORARY}{file_name(label)}"
    shutil.rmtree(partial, ignore_errors=True)
    replace(grasps, timings={}).save(partial / "grasps.npz")
    atomic_write(partial / "timings.json", lambda f: f.write(json.dumps(timings, indent=2)), binary=False)
    atomic_write(partial / "physics.csv", lambda f: f.write(_physics_csv(physics)), binary=False)
    atomic_write(partial / "object.json", lambda f: f.write(json.dumps(record, indent=2)), binary=False)
    os.replace(partial, final)  # the folder appears whole or not at all
    return record


def _manifest(cmd: DatasetCommand, gripper_protocols: list[str]) -> dict[str, Any]:
    """What makes the dataset: a later run into the same folder must ask for the same."""
    return json_safe(
        {
            "format": FORMAT,
            "gripper": cmd.gripper,
            "grasps_per_object": cmd.grasps,
            "protocols": gripper_protocols,
            "grasp_type": cmd.grasp_type,
            "seed": cmd.seed,
            "chunk": cmd.chunk,
            "batch_size": cmd.batch_size,
            "scale": cmd.scale,
            "planner": format_changes(changed_settings(cmd.planner, PlannerConfig())),
        }
    )


def _check_folder(out: Path, manifest: dict[str, Any]) -> None:
    path = out / "dataset.json"
    if path.is_file():
        try:
            there = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise GoagError(
                f"{path}: not readable JSON ({error}); move the folder away or pick another --out"
            ) from None
        differs = sorted(k for k in manifest.keys() | there.keys() if manifest.get(k) != there.get(k))
        if differs:
            raise GoagError(
                f"{out} holds a dataset made with other settings ({', '.join(differs)}: "
                + "; ".join(f"{k} there {there.get(k)!r}, asked {manifest.get(k)!r}" for k in differs)
                + "); pick another --out or ask for the same"
            )
        return
    if out.is_dir() and any(p.name != "dataset.json" for p in out.iterdir()):
        raise GoagError(f"{out} is not empty and holds no goag dataset (no dataset.json); pick another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(json.dumps(manifest, indent=2)), binary=False)


def _summary_md(summary: dict[str, Any]) -> str:
    protocols = summary["protocols"]
    lines = [
        f"# goag dataset: {summary['gripper']}",
        "",
        f"{summary['num_objects']} objects, {summary['num_grasps']} grasps"
        + (f", grasp type {summary['grasp_type']}" if summary["grasp_type"] else "")
        + " (each object's planning and physics seconds: its timings.json)",
        "",
        "| object | grasps | " + " | ".join(f"{p} strict %" for p in protocols) + " |",
        "|---|---:|" + "---:|" * len(protocols),
    ]
    for label, o in summary["objects"].items():
        rates = [f"{100 * o['strict_success'][p] / max(1, o['num_grasps']):.1f}" for p in protocols]
        lines.append(f"| {label} | {o['num_grasps']} | " + " | ".join(rates) + " |")
    total = [f"{100 * summary['strict_success'][p] / max(1, summary['num_grasps']):.1f}" for p in protocols]
    lines.append(f"| all | {summary['num_grasps']} | " + " | ".join(total) + " |")
    if summary["failed"]:
        lines += ["", "Objects that could not be made (retried by the next run):", ""]
        lines += [f"- {label}: {why}" for label, why in summary["failed"].items()]
    return "\n".join(lines) + "\n"


def _write_summary(
    out: Path, manifest: dict[str, Any], objects: dict[str, dict[str, Any]], failed: dict[str, str]
) -> None:
    """``summary.json`` and ``summary.md`` from the objects' records, written only when they change
    (a run that adds nothing leaves the folder as it was)."""
    protocols = manifest["protocols"]
    summary = {
        "format": FORMAT,
        "gripper": manifest["gripper"],
        "grasp_type": manifest["grasp_type"],
        "protocols": protocols,
        "num_objects": len(objects),
        "num_grasps": sum(o["num_grasps"] for o in objects.values()),
        "success": {p: sum(o["success"][p] for o in objects.values()) for p in protocols},
        "strict_success": {p: sum(o["strict_success"][p] for o in objects.values()) for p in protocols},
        "objects": dict(sorted(objects.items())),
        "failed": dict(sorted(failed.items())),
    }
    for name, text in (
        ("summary.json", json.dumps(summary, indent=2) + "\n"),
        ("summary.md", _summary_md(summary)),
    ):
        path = out / name
        if not path.is_file() or path.read_text() != text:
            atomic_write(path, lambda f, text=text: f.write(text), binary=False)


# The run ------------------------------------------------------------------------------------------


def make_dataset(
    cmd: DatasetCommand,
    planner_factory: PlannerFactory | None = None,
    on_written: Callable[[str], None] | None = None,
) -> DatasetSummary:
    """Make (or complete) the dataset ``cmd`` asks for in ``cmd.out``.

    Args:
        cmd: the settings.
        planner_factory: gripper name → planner (default: the shipped trained weights); with
            ``workers`` > 1 it is sent to each worker process, so it must be picklable (a
            module-level function).
        on_written: called with each object's label once its folder is in place.
    """
    if cmd.grasps < 1:
        raise GoagError(f"--grasps must be >= 1, got {cmd.grasps}")
    if cmd.chunk is not None and cmd.chunk < 1:
        raise GoagError(f"--chunk must be >= 1, got {cmd.chunk}")
    protocols = _protocols(cmd)
    factory = planner_factory or pretrained_factory(cmd.device)
    entries = resolve_objects(cmd.objects)
    # One worker made here first: a bad gripper, weights or grasp type is one clear error now,
    # not a worker process that fails to start.
    checked: _Worker | None = _Worker(factory, cmd)
    labels = object_labels(entries)
    out = Path(cmd.out)
    manifest = _manifest(cmd, [p.name for p in protocols])
    _check_folder(out, manifest)
    for stale in out.glob(f"{_TEMPORARY}*"):  # an object a previous run was writing when it stopped
        shutil.rmtree(stale, ignore_errors=True)

    objects: dict[str, dict[str, Any]] = {}
    todo: list[tuple[str, str]] = []
    for label, entry in zip(labels, entries, strict=True):
        record = out / file_name(label) / "object.json"
        if record.is_file():
            objects[label] = json.loads(record.read_text())
        else:
            todo.append((label, str(entry.path)))
    size = cmd.grasps if cmd.chunk is None else cmd.chunk
    chunks = [
        _Chunk(label, path, first, min(size, cmd.grasps - first), chunk_seed(cmd.seed, label, first))
        for label, path in todo
        for first in range(0, cmd.grasps, size)
    ]
    per_object = -(-cmd.grasps // size)
    workers = cmd.workers or (0 if cmd.ray_address is not None else default_workers())
    if objects:
        tqdm.write(f"{out}: {len(objects)} of {len(labels)} objects there already, {len(todo)} to make")

    failed: dict[str, str] = {}
    written: list[str] = []
    pending: dict[str, list[_ChunkResult]] = {}
    sources = dict(todo)
    bar = tqdm(
        total=len(todo) * cmd.grasps, unit="grasp", desc=f"dataset {cmd.gripper}", disable=not cmd.progress
    )
    bar.set_postfix_str(f"objects {len(objects)}/{len(labels)}")
    try:
        if workers > 1 or cmd.ray_address is not None:
            checked = None  # each worker loads its own planner; this one is not kept
        make = _MakeWorker(factory, cmd, checked)
        done = run_tasks(make, _run_chunk, chunks, workers=workers, ray_address=cmd.ray_address)
        for _, result in done:
            parts = pending.setdefault(result.label, [])
            parts.append(result)
            bar.update(result.grasps_planned)
            if len(parts) < per_object:
                continue
            del pending[result.label]
            errors = [p.error for p in parts if p.error is not None]
            if errors:
                failed[result.label] = f"{sources[result.label]}: {errors[0]}"
                tqdm.write(f"skipping object {result.label}: {failed[result.label]}")
                bar.update(cmd.grasps - sum(p.grasps_planned for p in parts))
            else:
                objects[result.label] = _write_object(out, result.label, sources[result.label], parts)
                written.append(result.label)
                if on_written is not None:
                    on_written(result.label)
            bar.set_postfix_str(f"objects {len(objects)}/{len(labels)}")
            _write_summary(out, manifest, objects, failed)
    finally:
        bar.close()
    _write_summary(out, manifest, objects, failed)
    return DatasetSummary(objects=objects, failed=failed, written=written)


def run_dataset_command(cmd: DatasetCommand, planner_factory: PlannerFactory | None = None) -> DatasetSummary:
    """``goag dataset``: make the dataset and print where it is and what it holds."""
    start = time.perf_counter()
    try:
        summary = make_dataset(cmd, planner_factory)
    except KeyboardInterrupt:
        done = len(list(Path(cmd.out).glob("*/object.json")))
        print(
            f"\ninterrupted: {cmd.out} holds {done} whole objects and no partial one; "
            "run the same command again to make the rest",
            file=sys.stderr,
        )
        raise SystemExit(130) from None
    grasps = sum(o["num_grasps"] for o in summary.objects.values())
    print(
        f"{cmd.out}: {len(summary.objects)} objects, {grasps} grasps "
        f"({len(summary.written)} objects written by this run in {time.perf_counter() - start:.0f} s)"
    )
    for name in (p.name for p in _protocols(cmd)) if summary.objects else ():
        held = sum(o["strict_success"][name] for o in summary.objects.values())
        print(f"  {name}: {held} of {grasps} hold strictly ({100 * held / max(1, grasps):.1f} %)")
    for label, why in summary.failed.items():
        print(f"skipped object {label}: {why}")
    print(f"summary: {Path(cmd.out) / 'summary.md'}")
    return summary
