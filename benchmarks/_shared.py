"""Helpers shared by the benchmark scripts (run as ``python benchmarks/<script>.py``)."""

from __future__ import annotations

import ast
from pathlib import Path

from goag.benchmark import PROTOCOLS
from goag.sim import GOAG_MJ_V1, PhysicsProtocol


def benchmark_output(out: Path, inside: str) -> Path:
    """``out/inside`` of a `goag benchmark` run; exits with a message when it is missing."""
    path = out / inside
    if not path.exists():
        raise SystemExit(f"error: {path} not found; pass the --out folder of a `goag benchmark` run")
    return path


def named_protocols(names: list[str]) -> list[PhysicsProtocol]:
    """The protocols of ``goag.benchmark.PROTOCOLS`` with these names; exits on an unknown one."""
    unknown = [n for n in names if n not in PROTOCOLS]
    if unknown:
        raise SystemExit(f"error: unknown protocols {unknown}; available: {', '.join(PROTOCOLS)}")
    return [PROTOCOLS[n] for n in names]


def parse_protocol_variant(text: str) -> PhysicsProtocol:
    """``goag-mj-v1`` with the changes ``'field=value;field=value'`` (values as Python literals);
    named ``text`` unless a ``name`` is given."""
    changes = {}
    for item in text.split(";"):
        key, _, value = item.partition("=")
        changes[key.strip()] = ast.literal_eval(value.strip())
    changes.setdefault("name", text)
    return GOAG_MJ_V1.replace(**changes)


def mesh_file(folder: Path, name: str) -> Path:
    """The mesh ``<folder>/<name>.<obj|stl|ply|off|glb>``; exits with a message when there is none."""
    for suffix in (".obj", ".stl", ".ply", ".off", ".glb"):
        if (folder / f"{name}{suffix}").is_file():
            return folder / f"{name}{suffix}"
    raise SystemExit(f"error: no mesh named {name} in {folder}; pass --objects-dir")
