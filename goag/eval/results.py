"""What a benchmark measured: per-grasp records, per-object cells and the summaries the reports
print (pooled rates, means over grippers, paired comparisons), plus the variants compared and
the paper's Table II kept as a reference."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ..plan.contact_sources import CONTACT_SOURCES, DEFAULT_CONTACT_SOURCE
from .conformity import ConformitySettings
from .datasets import DatasetObject
from .metrics import Diversity, mcnemar_exact
from .sim import PhysicsProtocol

__all__ = [
    "PAIRED_VARIANTS",
    "PAPER_GRIPPERS",
    "PAPER_REFERENCE",
    "VARIANTS",
    "BenchmarkResults",
    "CellResult",
    "GraspRecord",
    "GripperSummary",
    "PairedComparison",
    "PaperRow",
    "TypeSummary",
    "Variant",
    "wilson_interval",
]


class Variant(NamedTuple):
    label: str
    """Row label in the tables."""
    description: str
    overrides: dict[str, Any]
    """:class:`~goag.plan.planner.PlannerConfig` fields changed from the base planner's config."""


class _Variants(Mapping[str, Variant]):
    """``goag`` and ``no-fc`` (the method's contact source with and without the force-closure check),
    then one variant per other registered contact source, named as the source: read from
    :data:`goag.plan.contact_sources.CONTACT_SOURCES` at each use, so a source registered later is a
    variant too."""

    def _all(self) -> dict[str, Variant]:
        variants = {
            "goag": Variant("GOAG", "the full pipeline (force-closure check with resampling)", {}),
            "no-fc": Variant(
                "GOAG w/o FC", "the paper's ablation: no force-closure check", {"force_closure": False}
            ),
        }
        for name, source in CONTACT_SOURCES.items():
            if name != DEFAULT_CONTACT_SOURCE:
                variants[name] = Variant(source.label, source.description, {"contact_source": name})
        return variants

    def __getitem__(self, name: str) -> Variant:
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


VARIANTS: Mapping[str, Variant] = _Variants()
"""The planner variants a benchmark can compare, by name."""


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
    max_rotation: float
    """[rad] from the settled orientation over the force phases (a lower bound after an early stop)."""
    settle_displacement: float
    """[m]."""
    settle_rotation: float
    """[rad] turned while settling."""
    displacement: tuple[float, ...]
    """[m] per force direction (NaN after an early stop)."""
    stable: bool
    sim_contacts: int
    force_closure: bool
    force_closure_tries: int
    planner_penetration: float
    """The planned grasp's ``Grasps.max_penetration`` [m]: its deepest penetration both ways at the
    planned q (after closing), `goag.plan.closing.link_distances`."""
    contact_distance: float
    """Mean contact-to-link distance after the optimisation [m]."""
    energy_total: float
    sim_wall_s: float
    error: str = ""
    """The simulator error that ended the grasp's run ("" when none); such a grasp fails."""
    initial_self_penetration: float = float("nan")
    """[m] deepest link–link penetration of the hand at the planned grasp, from the physics test
    at t = 0 (crossed fingers)."""
    grasp_type: str | None = None
    """The grasp type it was planned for; None: the mixture of all types (a run without
    ``--grasp-types``)."""
    tversky: float = float("nan")
    """Tversky index S of the links it touches against its type's admitted links
    (:mod:`goag.eval.conformity`, the planned grasp); NaN without a type."""
    conforms: bool = False
    """S reaches the conformity threshold (False without a type)."""
    reached_type: str | None = None
    """The type its touching links fit best (None: none; or planned without a type)."""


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
    num_errors: int = 0
    """Grasps whose simulation ended in a simulator error (failures, counted in the rates)."""
    num_crossed: int = 0
    """Grasps whose hand starts with two links more than 2 mm inside each other (crossed fingers,
    MuJoCo's ``initial_self_penetration``)."""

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
    num_errors: int = 0
    """Grasps whose simulation ended in a simulator error."""
    num_crossed: int = 0
    """Grasps with crossed fingers (`CellResult.num_crossed`)."""


@dataclass(frozen=True)
class TypeSummary:
    """One variant's grasps of one grasp type on one gripper under one protocol, over all its
    objects."""

    num_grasps: int
    success_rate: float
    strict_success_rate: float
    conforming_rate: float
    """Share of the planned grasps that conform to the type (the same under every protocol)."""
    conforming_success_rate: float
    """Share of the strict successes that conform to the type (NaN without a strict success)."""
    mean_tversky: float
    """Mean S of the planned grasps against the type."""
    reached_types: dict[str | None, int]
    """Reached type (None: none) → planned grasps that reached it, most frequent first."""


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
    hull_objects: dict[str, str] = field(default_factory=dict)
    """Object → why the physics test simulates it as its single convex hull (CoACD failed or ran
    out of time): its concavities are solid there."""
    hardware: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    wall_s: float = math.nan
    grasp_types: dict[str, list[str]] = field(default_factory=dict)
    """Gripper → the grasp types planned for it, in order; empty: the run planned the mixture of
    all types (no ``--grasp-types``) and the reports have no per-type parts."""
    conformity: ConformitySettings | None = None
    """How typed grasps were scored against their type (None in an untyped run)."""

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
            num_errors=sum(c.num_errors for c in cells),
            num_crossed=sum(c.num_crossed for c in cells),
        )

    def overall(self, protocol: str, variant: str) -> dict[str, Any]:
        """Means over the grippers (the paper's "Avg."), and diversity averaged over grippers."""
        s = [self.summary(protocol, variant, g) for g in self.grippers]
        return {
            "success_rate": _nanmean([x.success_rate for x in s]),
            "strict_success_rate": _nanmean([x.strict_success_rate for x in s]),
            "num_grasps": sum(x.num_grasps for x in s),
            "num_errors": sum(x.num_errors for x in s),
            "diversity": _mean_diversity([x.diversity for x in s]),
            "diversity_plain": _mean_diversity([x.diversity_plain for x in s]),
        }

    def paired(
        self, protocol: str, gripper: str, a: str, b: str, grasp_type: str | None = None
    ) -> PairedComparison | None:
        """Variant ``a`` against ``b`` on the gripper's grasps under ``protocol``, paired by
        (object, grasp type, index); only the grasps of ``grasp_type`` when given (None: all of
        them); None unless both variants ran."""
        if a not in self.variants or b not in self.variants:
            return None
        outcome: dict[str, dict[tuple[str, str | None, int], bool]] = {a: {}, b: {}}
        for r in self._records(protocol, gripper, grasp_type):
            if r.variant in outcome:
                outcome[r.variant][(r.object, r.grasp_type, r.index)] = r.strict_success
        keys = sorted(outcome[a].keys() & outcome[b].keys(), key=lambda k: (k[0], k[1] or "", k[2]))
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

    def type_summary(self, protocol: str, gripper: str, variant: str, grasp_type: str) -> TypeSummary:
        """The variant's grasps of ``grasp_type`` on the gripper under ``protocol``, pooled over
        objects, from the per-grasp records."""
        rows = [r for r in self._records(protocol, gripper, grasp_type) if r.variant == variant]
        strict = [r for r in rows if r.strict_success]
        reached: dict[str | None, int] = {}
        for r in rows:
            reached[r.reached_type] = reached.get(r.reached_type, 0) + 1
        return TypeSummary(
            num_grasps=len(rows),
            success_rate=_share([r.success for r in rows]),
            strict_success_rate=_share([r.strict_success for r in rows]),
            conforming_rate=_share([r.conforms for r in rows]),
            conforming_success_rate=_share([r.conforms for r in strict]),
            mean_tversky=_nanmean([r.tversky for r in rows]),
            reached_types=dict(sorted(reached.items(), key=lambda kv: -kv[1])),
        )

    def _records(self, protocol: str, gripper: str, grasp_type: str | None) -> Iterator[GraspRecord]:
        """The gripper's records under ``protocol``, of ``grasp_type`` when given."""
        for r in self.records:
            if r.protocol == protocol and r.gripper == gripper:
                if grasp_type is None or r.grasp_type == grasp_type:
                    yield r


def _share(flags: Sequence[bool]) -> float:
    return sum(flags) / len(flags) if flags else math.nan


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
