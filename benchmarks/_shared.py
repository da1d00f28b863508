"""Helpers shared by the benchmark scripts (run as ``python benchmarks/<script>.py``)."""

from __future__ import annotations

import csv
import json
import shlex
from dataclasses import replace
from pathlib import Path

from goag.eval.benchmark import PROTOCOLS
from goag.eval.sim import GOAG_MJ_V1, PhysicsProtocol
from goag.plan.contact_sources import CONTACT_SOURCES
from goag.plan.planner import GraspPlanner
from goag.settings import settings_from_args


def benchmark_output(out: Path, inside: str) -> Path:
    """``out/inside`` of a `goag benchmark` run; exits with a message when it is missing."""
    path = out / inside
    if not path.exists():
        raise SystemExit(f"error: {path} not found; pass the --out folder of a `goag benchmark` run")
    return path


def _single_protocol(out: Path) -> str:
    """The protocol of a run written before grasps.csv had a protocol column: the one its
    results.json (schema goag-benchmark/1) names, else goag-mj-v1 (then the only default)."""
    try:
        return str(json.loads((out / "results.json").read_text())["protocol"]["name"])
    except (OSError, ValueError, KeyError, TypeError):
        return GOAG_MJ_V1.name


def grasp_rows(out: Path) -> list[dict[str, str]]:
    """The rows of a run's ``grasps.csv``, each with its ``protocol`` (also in tables written before
    that column existed, see :func:`_single_protocol`)."""
    path = benchmark_output(out, "grasps.csv")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if rows and "protocol" not in rows[0]:
        name = _single_protocol(out)
        for row in rows:
            row["protocol"] = name
    return rows


def protocols_in(rows: list[dict[str, str]]) -> list[str]:
    """The protocols of these grasp rows, in the order they first appear."""
    return list(dict.fromkeys(r["protocol"] for r in rows))


def rows_of_protocol(rows: list[dict[str, str]], protocol: str, out: Path) -> list[dict[str, str]]:
    """The grasp rows simulated under ``protocol``; exits naming the run's protocols when it has none."""
    if protocol not in protocols_in(rows):
        raise SystemExit(
            f"error: {out / 'grasps.csv'} has no grasps under protocol {protocol!r}; it has "
            f"{', '.join(protocols_in(rows)) or 'none'}"
        )
    return [r for r in rows if r["protocol"] == protocol]


def named_protocols(names: list[str]) -> list[PhysicsProtocol]:
    """The protocols of ``goag.eval.benchmark.PROTOCOLS`` with these names; exits on an unknown one."""
    unknown = [n for n in names if n not in PROTOCOLS]
    if unknown:
        raise SystemExit(f"error: unknown protocols {unknown}; available: {', '.join(PROTOCOLS)}")
    return [PROTOCOLS[n] for n in names]


def parse_protocol_variant(text: str) -> PhysicsProtocol:
    """``goag-mj-v1`` with the changes ``text`` gives as flags of its fields, read as `goag` reads
    settings (``'--timestep 0.004 --contact-solref 0.008 1.0'``; ``--variant --help`` lists them);
    named ``text`` unless it gives a ``--name``. A bad flag or value exits with a one-line error."""
    protocol = settings_from_args(PhysicsProtocol, shlex.split(text), prog="--variant", default=GOAG_MJ_V1)
    return protocol if protocol.name != GOAG_MJ_V1.name else protocol.replace(name=text)


def mesh_file(folder: Path, name: str) -> Path:
    """The mesh ``<folder>/<name>.<obj|stl|ply|off|glb>``; exits with a message when there is none."""
    for suffix in (".obj", ".stl", ".ply", ".off", ".glb"):
        if (folder / f"{name}{suffix}").is_file():
            return folder / f"{name}{suffix}"
    raise SystemExit(f"error: no mesh named {name} in {folder}; pass --objects-dir")


def planners_by_source(gripper: str) -> tuple[GraspPlanner, dict[str, GraspPlanner]]:
    """The shipped planner of ``gripper`` on the CPU, and one copy of it per registered contact
    source (the learned prior ``cvae``, ``random`` contacts, ...), alike otherwise."""
    base = GraspPlanner.from_pretrained(gripper, device="cpu")
    sources = {s: base.with_config(replace(base.cfg, contact_source=s)) for s in CONTACT_SOURCES}
    return base, sources
