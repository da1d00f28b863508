"""The benchmark's reports: text and Markdown tables in the layout of the paper's Table II, the
CSV files, the JSON report (schema ``goag-benchmark/2``) and the success-rate chart; in a run with
grasp types, also the per-type tables (success, GOAG against random contacts, type conformity and
the types reached), which a run without types leaves out, its reports unchanged."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ..paths import SOURCE_ROOT
from .environment import git_state
from .metrics import Diversity
from .results import (
    PAIRED_VARIANTS,
    PAPER_GRIPPERS,
    PAPER_REFERENCE,
    VARIANTS,
    BenchmarkResults,
    PairedComparison,
    wilson_interval,
)
from .sim import PhysicsProtocol
from .sim.protocol import AXIS_DIRECTIONS, DIRECTION_LABELS

__all__ = [
    "GRASP_COLUMNS",
    "OBJECT_COLUMNS",
    "TYPE_COLUMNS",
    "format_object_table",
    "format_paired_table",
    "format_paper_reference",
    "format_reached_table",
    "format_table_ii",
    "format_type_table",
    "json_safe",
    "results_json",
    "write_reports",
]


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
    errors = {
        (VARIANTS[v].label, x): n
        for v in results.variants
        for x in g
        if (n := results.summary(protocol, v, x).num_errors)
    }
    note = (
        f"ours, MuJoCo protocol {protocol}; success % = strict (plain), strict: initial "
        f"penetration ≤ {results.protocol(protocol).strict_penetration * 1000:g} mm; s/grasp: generation only, "
        "physics excluded; diversity over strict successes, per object then averaged"
        + (
            f"; planner changes: {' '.join(results.config['planner'])}"
            if results.config.get("planner")
            else ""
        )
        + (
            "; simulator errors (counted as failures): "
            + ", ".join(f"{label} {x} {n}" for (label, x), n in errors.items())
            if errors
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
    s/grasp, the mean initial penetration of its grasps, the grasps whose simulation ended in a
    simulator error and those with crossed fingers."""
    header = (
        ["gripper", "object"]
        + [f"{VARIANTS[v].label} %" for v in results.variants]
        + ["s/grasp", "pen0 mm", "sim errors", "crossed"]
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
                    "/".join(str(c.num_errors) for c in cells if c),
                    "/".join(str(c.num_crossed) for c in cells if c),
                ]
            )
    text = _render(header, rows, markdown)
    note = (
        f"protocol {protocol}; s/grasp, pen0 (mean initial penetration) and sim errors (grasps whose "
        "simulation ended in a simulator error, counted as failures) and crossed (grasps whose hand starts "
        "with two links more than 2 mm inside each other) per variant, in the column order above"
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
        + [str(x.only_a), str(x.only_b), _p_value(x.p_value)]
        for g, x in pairs.items()
        if x is not None
    ]
    keys = "object, grasp type and index" if results.grasp_types else "object and index"
    note = (
        f"{la} against {lb}, protocol {protocol}: strict success of the same grasps (paired by {keys}: "
        "same palm poses and seeds); only X = grasps only X held; exact two-sided McNemar test"
    )
    return (
        ("" if markdown else note + "\n")
        + _render(header, rows, markdown)
        + ("\n\n" + note if markdown else "")
    )


def _p_value(p: float) -> str:
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def format_type_table(results: BenchmarkResults, protocol: str, markdown: bool = False) -> str:
    """Per gripper and grasp type under ``protocol``: the grasps of each variant, its ``strict
    (plain)`` success %, GOAG against random contacts grasp by grasp (only X = grasps only X held
    strictly, exact McNemar p; when both ran) and the share of each variant's strict successes
    that conform to the type; empty for a run without grasp types."""
    if not results.grasp_types:
        return ""
    a, b = PAIRED_VARIANTS
    both = a in results.variants and b in results.variants
    labels = [VARIANTS[v].label for v in results.variants]
    header = (
        ["gripper", "type", "grasps"]
        + [f"{label} %" for label in labels]
        + ([f"only {VARIANTS[a].label}", f"only {VARIANTS[b].label}", "McNemar p"] if both else [])
        + [f"{label} conform %" for label in labels]
    )
    rows = []
    for g in results.grippers:
        for t in results.grasp_types.get(g, []):
            s = [results.type_summary(protocol, g, v, t) for v in results.variants]
            row = [g, t, "/".join(str(x.num_grasps) for x in s)]
            row += [_rate(x.strict_success_rate, x.success_rate) for x in s]
            pair = results.paired(protocol, g, a, b, t) if both else None
            if pair is not None:
                row += [str(pair.only_a), str(pair.only_b), _p_value(pair.p_value)]
            row += [_pct(x.conforming_success_rate) for x in s]
            rows.append(row)
    note = (
        f"protocol {protocol}, per grasp type: grasps per variant in the column order above; success % = "
        "strict (plain); "
        + (
            f"only X = grasps of the type only X held strictly ({VARIANTS[a].label} and {VARIANTS[b].label} "
            "paired by object, type and index: same palm poses and seeds), exact two-sided McNemar test; "
            if both
            else ""
        )
        + "conform % = share of the strict successes whose touching links conform to the type"
        + _conformity_note(results)
    )
    return (
        ("" if markdown else note + "\n")
        + _render(header, rows, markdown)
        + ("\n\n" + note if markdown else "")
    )


def _conformity_note(results: BenchmarkResults) -> str:
    c = results.conformity
    if c is None:
        return ""
    return (
        f" (links within {c.touch * 1000:g} mm of the object at the planned grasp; Tversky S with "
        f"α {c.alpha:g} for touching links outside the type, β {c.beta:g} for its links not touching; "
        f"conforms: S ≥ {c.threshold:g})"
    )


def _reached(counts: dict[str | None, int]) -> str:
    return ", ".join(f"{t or 'none'} {n}" for t, n in counts.items()) or "—"


def format_reached_table(results: BenchmarkResults, markdown: bool = False) -> str:
    """Per gripper, grasp type and variant, the planned grasps (the same under every protocol):
    the share that conform to their type, their mean Tversky S and the distribution of the types
    they reached; empty for a run without grasp types."""
    if not results.grasp_types or not results.protocols:
        return ""
    protocol = results.protocols[0].name
    header = ["gripper", "type", "method", "grasps", "conform %", "mean S", "reached types"]
    rows = []
    for g in results.grippers:
        for t in results.grasp_types.get(g, []):
            for v in results.variants:
                x = results.type_summary(protocol, g, v, t)
                rows.append(
                    [g, t, VARIANTS[v].label, str(x.num_grasps), _pct(x.conforming_rate)]
                    + [_num(x.mean_tversky, 2), _reached(x.reached_types)]
                )
    note = (
        "type conformity of the planned grasps, whatever the physics: conform % = share of the "
        "grasps whose touching links conform to the type; reached types = the type each grasp's touching "
        "links fit best (highest S; none: no link touches)" + _conformity_note(results)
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


def json_safe(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Diversity):
        return {k: json_safe(v) for k, v in x._asdict().items()}
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, np.generic):
        return json_safe(x.item())
    return x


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
                "num_errors": s.num_errors,
                "num_crossed": s.num_crossed,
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
            paired[g] = _paired_json(x, a, b)
    block = {
        "name": name,
        "description": protocol.describe(),
        "constants": dataclasses.asdict(protocol),
        "variants": variants,
        f"paired_{a}_vs_{b}": paired or None,
    }
    if results.grasp_types:
        block["grasp_types"] = _types_json(results, name)
    return block


def _paired_json(x: PairedComparison, a: str, b: str) -> dict[str, Any]:
    return {
        "pairs": x.num_pairs,
        f"{a}_strict_success_rate": x.strict_success_rate_a,
        f"{b}_strict_success_rate": x.strict_success_rate_b,
        f"only_{a}": x.only_a,
        f"only_{b}": x.only_b,
        "mcnemar_p": x.p_value,
    }


def _types_json(results: BenchmarkResults, protocol: str) -> dict[str, Any]:
    """Per gripper and grasp type under ``protocol``: each variant's rates and conformity, and the
    paired comparison of GOAG with random contacts on the type."""
    a, b = PAIRED_VARIANTS
    out: dict[str, Any] = {}
    for g in results.grippers:
        per: dict[str, Any] = {}
        for t in results.grasp_types.get(g, []):
            variants = {}
            for v in results.variants:
                x = results.type_summary(protocol, g, v, t)
                variants[v] = {
                    "num_grasps": x.num_grasps,
                    "success_rate": x.success_rate,
                    "strict_success_rate": x.strict_success_rate,
                    "strict_success_ci95": wilson_interval(x.strict_success_rate, x.num_grasps),
                    "conforming_rate": x.conforming_rate,
                    "conforming_success_rate": x.conforming_success_rate,
                    "mean_tversky": x.mean_tversky,
                    "reached_types": {k or "none": n for k, n in x.reached_types.items()},
                }
            pair = results.paired(protocol, g, a, b, t)
            per[t] = {"variants": variants, f"paired_{a}_vs_{b}": _paired_json(pair, a, b) if pair else None}
        out[g] = per
    return out


def results_json(results: BenchmarkResults, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """The JSON report (schema ``goag-benchmark/2``): one block per protocol under ``protocols``
    (by name, in command order), the run's shared fields once; non-finite numbers become null."""
    a, b = PAIRED_VARIANTS
    typed = (
        {
            "grasp_types": results.grasp_types,
            "conformity": dataclasses.asdict(results.conformity) if results.conformity else None,
        }
        if results.grasp_types
        else {}
    )
    metrics_typed = (
        {
            "grasp_types": "per protocol, gripper and grasp type: each variant's rates over the grasps planned for the type, and the paired comparison on them (paired by object, type and index)",
            "conforming_rate": "share of the planned grasps whose touching links (within conformity.touch of the object) score a Tversky S >= conformity.threshold against the type's admitted links",
            "conforming_success_rate": "the same share among the strict successes",
            "reached_types": "planned grasps per type their touching links fit best (highest S); none: no link touches",
        }
        if results.grasp_types
        else {}
    )
    return json_safe(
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
                "num_crossed": "grasps whose hand starts with two links more than 2 mm inside each other (crossed fingers, MuJoCo's contacts on the hand's collision geometry)",
                "num_errors": "grasps whose simulation ended in a simulator error (MuJoCo FatalError, divergence); counted as failures",
                "diversity": "std of T [m], R (rotation vector) [rad], Q [rad] over strict successes, per object, averaged",
                f"paired_{a}_vs_{b}": f"per gripper, {a} against {b} on the same grasps (paired by {'object, grasp type and index' if results.grasp_types else 'object and index'}): strict successes only one of them had, exact two-sided McNemar p; null unless both ran",
                **metrics_typed,
            },
            "variants": results.variants,
            "grippers": results.grippers,
            **typed,
            "skipped_grippers": results.skipped_grippers,
            "objects": [{"name": o.name, "path": str(o.path), "source": o.source} for o in results.objects],
            "failed_objects": results.failed_objects,
            "hull_objects": results.hull_objects,
            "config": results.config,
            "command": list(argv) if argv is not None else sys.argv,
            "git": git_state(SOURCE_ROOT),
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
    "initial_self_penetration_m",
    "max_displacement_m",
    "max_rotation_rad",
    "settle_displacement_m",
    "settle_rotation_rad",
    "stable",
    "sim_contacts",
    "force_closure",
    "force_closure_tries",
    "planner_penetration_m",
    "contact_distance_m",
    "energy_total",
    "sim_wall_s",
    "error",
)
"""Columns of ``grasps.csv`` (then one ``displacement_<dir>_m`` column per force direction).
``error`` is the simulator error that ended the grasp's run, empty when none."""

TYPE_COLUMNS = ("grasp_type", "tversky", "conforms", "reached_type")
"""Columns of ``grasps.csv`` after :data:`GRASP_COLUMNS` in a run with grasp types: the type the
grasp was planned for, the Tversky S of its touching links against the type's, whether it conforms
(0/1) and the type it reached (empty: none). A run without types has none of them."""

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
    "sim_errors",
    "crossed_fingers",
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
        typed = bool(results.grasp_types)
        w.writerow([*GRASP_COLUMNS, *(TYPE_COLUMNS if typed else ()), *(f"displacement_{d}_m" for d in dirs)])
        for r in results.records:
            by_label = dict(zip(labels[r.protocol], r.displacement, strict=True))
            type_cells = [r.grasp_type or "", r.tversky, int(r.conforms), r.reached_type or ""]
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
                    r.initial_self_penetration,
                    r.max_displacement,
                    r.max_rotation,
                    r.settle_displacement,
                    r.settle_rotation,
                    int(r.stable),
                    r.sim_contacts,
                    int(r.force_closure),
                    r.force_closure_tries,
                    r.planner_penetration,
                    r.contact_distance,
                    r.energy_total,
                    r.sim_wall_s,
                    r.error,
                    *(type_cells if typed else ()),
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
                    c.num_errors,
                    c.num_crossed,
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


def _weights_lines(weights: dict[str, Any]) -> list[str]:
    """One line per gripper: the weights folder and each checkpoint's creation time and revision."""

    def card(kind: str, info: dict[str, Any]) -> str:
        entry = info.get(kind) or {}
        revision = str(entry.get("git_revision") or "unknown")[:12]
        return f"{kind.replace('_', ' ')} {entry.get('created') or 'unknown'} (revision {revision})"

    return [
        f"- weights, {name}: `{info.get('folder')}`: {card('cvae', info)}, {card('links_mapper', info)}"
        for name, info in weights.items()
    ]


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
        *_weights_lines(cfg.get("weights") or {}),
        f"- objects ({len(results.objects)}, from `{cfg.get('objects')}`): {objects}",
        f"- {cfg.get('grasps')} grasps per gripper × object × variant, batches of {cfg.get('batch_size') or 'all'}, "
        f"seed {cfg.get('seed')}; planned once, the same grasps simulated under each protocol; total "
        f"wall time {results.wall_s:.0f} s",
        "- variants: "
        + "; ".join(f"**{VARIANTS[v].label}**: {VARIANTS[v].description}" for v in results.variants),
        *(
            [
                "- grasp types (each planned apart, the grasps above per type, same seeds): "
                + "; ".join(f"{g} {', '.join(t)}" for g, t in results.grasp_types.items())
            ]
            if results.grasp_types
            else []
        ),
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
        by_type = format_type_table(results, name, markdown=True)
        if by_type:
            lines += [f"### Per grasp type: `{name}`", "", by_type, ""]
        lines += [f"### Per object: `{name}`", "", format_object_table(results, name, markdown=True), ""]
    reached = format_reached_table(results, markdown=True)
    if reached:
        lines += ["## Grasp types reached (the planned grasps)", "", reached, ""]
    if results.skipped_grippers or results.failed_objects:
        lines += ["## Skipped", ""]
        lines += [f"- gripper {g}: {why}" for g, why in results.skipped_grippers.items()]
        lines += [f"- object {o}: {why}" for o, why in results.failed_objects.items()]
        lines += [""]
    if results.hull_objects:
        lines += [
            "## Simulated as their convex hull (CoACD gave no decomposition; concavities are solid)",
            "",
        ]
        lines += [f"- object {o}: {why}" for o, why in results.hull_objects.items()]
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
