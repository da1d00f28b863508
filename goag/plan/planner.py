"""GOAG inference: from an unseen object to optimised, force-closure-checked grasps.

:meth:`GraspPlanner.plan` runs one fixed pipeline; every stage is a public method as well:

* :meth:`~GraspPlanner.prepare`: what planning needs of the object, built once, as a
  :class:`PreparedObject` (its precomputed distance field; its hull and surface tree are cached on
  the object) that every later stage takes;
* palm poses ``T_object_palm`` (B, 4, 4): sampled on the object's dilated convex hull
  (:meth:`~GraspPlanner.sample_poses`), or imposed;
* :meth:`~GraspPlanner.encode`: the object's aligned distance field F_O on the basis points W seen
  from each palm pose, object normals negated (see :mod:`goag.hand.fields`);

then, in :meth:`~GraspPlanner.propose`,

1. contact source, :meth:`~GraspPlanner.predict_contacts`: z ~ N(0, I), and the source named by
   ``PlannerConfig.contact_source`` (:mod:`goag.plan.contact_sources`: the CVAE decoder, or noise
   for the random-contact baseline) gives ĉ (B, M), kept on the basis points nearest the object
   (the source's surface gate);
2. selection, :meth:`~GraspPlanner.select_contacts`: basis points with ĉ > τ (the top k when too
   few pass);
3. link assignment, :meth:`~GraspPlanner.map_links`: the links mapper labels each selected point
   with a link;
4. force-closure filter, :meth:`~GraspPlanner.check_force_closure` (``PlannerConfig.force_closure``):
   one barycentre per link projected on the object, friction cones, origin strictly inside the
   wrench hull. Stages 1-4 are one :meth:`~GraspPlanner.draw`; the grasps that fail get a new draw
   (up to ``max_tries``) and the ones that never pass are reported;

and, in :meth:`~GraspPlanner.realise`,

5. optimiser, :meth:`~GraspPlanner.optimize`: batched joint optimisation of all grasps at once;
6. closing: the closer of ``PlannerConfig.closing`` (:class:`goag.plan.closing.Closer`; the default
   advances every closing joint until its links touch), or none.

The two stages whose implementation varies, the contact source and the closer, are parts the
pipeline takes: each is a class registered by name (:data:`~goag.plan.contact_sources.CONTACT_SOURCES`,
:data:`~goag.plan.closing.CLOSERS`), and the planner never asks which one it has.

Distance field speed-up: the object's field is precomputed once in its own frame and read at the
basis points for any pose (:mod:`goag.plan.object_field`), instead of the minimum over every object
point for every pose (M × P per pose; tests/test_planner.py computes it so, as the reference).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, NamedTuple

import numpy as np
import torch
import tyro
from torch import Tensor

from ..errors import GoagError
from ..hand.fields import FieldConfig
from ..hand.gripper import GRIPPERS_ROOT, Gripper
from ..hand.taxonomy import Taxonomy
from ..hand.workspace import Workspace
from ..models.checkpoint import basis_meta, check_weights, default_weights, load_cvae, load_links_mapper
from ..models.cvae import CVAE
from ..models.links_mapper import ContactSelection, LinksMapper, select_contact_points
from ..settings import check_choices
from .closing import Closer, ClosingConfig, closed_hand, closer_choices, link_distances
from .contact_sources import DEFAULT_CONTACT_SOURCE, ContactSource, registered_contact_source
from .force_closure import FrictionConfig, force_closure_batch, link_barycentres_batch
from .grasps import Grasps
from .object_field import ObjectField, ObjectFieldConfig
from .objects import GraspObject
from .optimize import OptimizationResult, OptimizeConfig, optimize_grasps
from .palm_poses import DEFAULT_HULL_DILATION, sample_palm_poses, validate_palm_poses
from .ranking import TouchingPoints, opposition, rank_score, touching_points


@dataclass(frozen=True)
class PlannerConfig:
    """Inference settings: the paper's, except where a field says otherwise.

    Measurements behind the defaults: ``docs/results/planner_settings.md``; options measured not to
    help and removed: ``docs/results/removed_options.md``."""

    tau: float = 0.8
    """Contact threshold τ on ĉ."""
    top_k: int = 100
    """Points kept when fewer than ``min_contacts`` pass τ (their top ``top_k`` by ĉ)."""
    min_contacts: int = 8
    """Fewest selected points; below it the top ``top_k`` are used instead."""
    max_contacts: int = 128
    """Most selected points per grasp (a random subset beyond it): the links mapper's input size,
    as it was trained."""
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    """Friction model of the force-closure check."""
    force_closure: bool = True
    """Run the force-closure check with resampling (off: the paper's ablation "w/o FC")."""
    max_tries: int = 20
    """Latent samples tried per grasp before giving up on force closure."""
    min_points_per_link: int = 3
    """Selected points a link needs before it counts as a contact in the force-closure check."""
    optimizer: OptimizeConfig = field(default_factory=OptimizeConfig)
    """Joint optimisation settings."""
    closing: Annotated[Closer | None, tyro.conf.arg(constructor_factory=closer_choices)] = field(
        default_factory=ClosingConfig
    )
    """The closer that closes the hand onto the object after the optimisation, with its settings
    (:mod:`goag.plan.closing`; the default, ``advance``: every closing joint advances until a link
    it moves touches); ``None``: the optimiser's Q* as it is (the paper). A deviation from the
    paper, measured in docs/results/closing.md."""
    hull_dilation: float = DEFAULT_HULL_DILATION
    """Scale of the convex hull on which palm poses are sampled (default: the raw hull, as the
    release; the paper states 1.1)."""
    object_field: ObjectFieldConfig = field(default_factory=ObjectFieldConfig)
    """Grids of the precomputed object field (see the module docstring)."""
    fields: FieldConfig = field(default_factory=FieldConfig)
    """Aligned-distance formulas; must match those the CVAE was trained with."""
    surface_gate: float | None = 0.05
    """Keep ĉ only on the basis points nearest the object, those whose F_O is within this lowest
    quantile of the grasp's field (the restriction the random-contact baseline has); ``None``: the
    paper's pipeline, ĉ everywhere. On by default, a deviation from the paper that measured better
    (``docs/results/planner_settings.md``)."""
    contact_source: str = DEFAULT_CONTACT_SOURCE
    """Name of the stage-1 contact source (:data:`goag.plan.contact_sources.CONTACT_SOURCES`):
    ``cvae`` (the learned prior) or ``random`` (noise, the baseline measuring what the prior adds)."""
    candidates: int = 4
    """Grasps planned per returned grasp: each returned grasp is the best of this many candidates
    (their own palm poses), ranked on the closed hand's real contacts (:mod:`goag.plan.ranking`,
    :meth:`GraspPlanner.rank`); 1 returns every planned grasp. A deviation from the paper: 4
    against 2 (50 grasps per object on the real scans, every hand, and the Shadow on the demo
    objects) raised strict success under every protocol, significantly in most, lost nowhere, and
    doubles the planning time (docs/results/candidates_session24.md); 2 against 1:
    docs/results/ranking_session15.md."""

    palm_standoff: float = 0.02
    """How far back along the palm normal [m] the palm poses of a grasp type that does not admit
    the palm stand from the hull (a pinch, a fingertip grasp): on the hull the palm would touch
    the object and make the grasp another type. Measured in docs/results/grasp_types.md."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not 0.0 <= self.palm_standoff <= 0.2:
            raise GoagError(f"PlannerConfig: palm_standoff must be in [0, 0.2] m, got {self.palm_standoff}")
        if not 0.0 <= self.tau <= 1.0:
            raise GoagError(f"PlannerConfig: tau must be in [0, 1] (a threshold on ĉ), got {self.tau}")
        registered_contact_source(self.contact_source)
        if self.surface_gate is not None and not 0.0 < self.surface_gate <= 1.0:
            raise GoagError(f"PlannerConfig: surface_gate must be in (0, 1] or None, got {self.surface_gate}")
        if self.candidates < 1:
            raise GoagError(f"PlannerConfig: candidates must be >= 1, got {self.candidates}")


@dataclass(frozen=True, eq=False)
class PreparedObject:
    """An object with what planning needs of it built once (:meth:`GraspPlanner.prepare`).

    Every stage takes it instead of keeping per-object state in the planner, so one planner serves
    any number of objects (and threads) at once, and any planner with the same field settings can
    use it."""

    obj: GraspObject
    """The object (its convex hull and, when force closure is checked, its surface tree built)."""
    field: ObjectField
    """Its precomputed distance field."""


class ObjectEncoding(NamedTuple):
    """The object seen from each palm pose, and the grasp type asked of each grasp."""

    field: Tensor
    """(B, M) aligned distance field F_O on the basis points."""
    T_object_palm: Tensor
    """(B, 4, 4) palm poses in the object frame."""
    grasp_type: Tensor | None = None
    """(B,) the grasp type asked of each grasp, an index into `GraspPlanner.grasp_types`; None: no
    type asked, the mixture of all types (the CVAE draws one per grasp, every link may take a
    contact and every finger closes)."""

    def rows(self, index: Tensor) -> ObjectEncoding:
        """The encoding of the grasps ``index`` (R,) only."""
        types = None if self.grasp_type is None else self.grasp_type[index]
        return ObjectEncoding(self.field[index], self.T_object_palm[index], types)


class ContactPrediction(NamedTuple):
    contact: Tensor
    """(B, M) predicted contact field ĉ in [0, 1]."""
    z: Tensor
    """(B, ψ) latent samples that produced it."""
    grasp_type: Tensor
    """(B,) long: the type (index into `GraspPlanner.grasp_types`) each field was decoded for:
    the asked one, or in the mixture the one drawn with z; -1: none (an untyped CVAE's mixture)."""


class ForceClosureCheck(NamedTuple):
    passed: Tensor
    """(B,) bool."""
    margin: Tensor
    """(B,) wrench-space margin (> 0 inside)."""
    num_links: Tensor
    """(B,) links in contact (barycentres)."""


class Proposal(NamedTuple):
    """What stages 1-4 (:meth:`GraspPlanner.draw`, :meth:`GraspPlanner.propose`) give each grasp."""

    prediction: ContactPrediction
    selection: ContactSelection
    links: Tensor
    """(B, K) link labels (index into ``gripper.link_names``)."""
    force_closure: ForceClosureCheck | None
    """None when the check is off."""
    tries: Tensor
    """(B,) latent samples tried."""


class Realisation(NamedTuple):
    """What :meth:`GraspPlanner.realise` made of a proposal."""

    optimisation: OptimizationResult
    """The joint optimiser's result (Q* and its energies)."""
    q: Tensor
    """(B, D) the planned joint values: Q* after closing the hand (Q* itself without closing)."""
    max_penetration: Tensor
    """(B,) deepest penetration at ``q`` [m], both ways, with or without closing: a link's
    collision point into the object or an object point into a link's hull
    (`goag.plan.closing.link_distances`, the one measure of a planned grasp's penetration; the
    optimiser's ``OptimizationResult.max_penetration`` is its own one-way diagnostic at Q*)."""


def _device(device: str | torch.device) -> torch.device:
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class GraspPlanner:
    """The GOAG pipeline for one gripper with its trained CVAE and links mapper.

    It holds no per-object state: :meth:`prepare` returns what an object needs, and the stages
    take it."""

    def __init__(
        self,
        gripper: Gripper,
        workspace: Workspace,
        cvae: CVAE,
        links_mapper: LinksMapper,
        cfg: PlannerConfig = PlannerConfig(),
        taxonomy: Taxonomy | None = None,
        cards: dict | None = None,
    ):
        self.gripper = gripper
        self.workspace = workspace
        self.cvae = cvae.eval().to(gripper.device)
        self.links_mapper = links_mapper.eval().to(gripper.device)
        self.cfg = cfg
        self.taxonomy = taxonomy
        self.cards = cards or {}
        self.device = gripper.device
        self.basis = workspace.points.to(self.device)
        self.grasp_types = _grasp_types(self.cvae, self.cards.get("cvae", {}), taxonomy)
        """The grasp types a grasp may be asked for (`plan(grasp_type=...)`): those the CVAE was
        trained on, in its order (an unconditioned CVAE: the taxonomy's)."""
        self._type_parts: dict[str, tuple[Tensor, Tensor]] = {}
        self._type_reach: dict[str, Tensor] = {}

    @classmethod
    def from_pretrained(
        cls,
        gripper: str = "allegro",
        cfg: PlannerConfig = PlannerConfig(),
        device: str | torch.device = "auto",
        weights: dict[str, Path] | None = None,
        root: Path = GRIPPERS_ROOT,
    ) -> GraspPlanner:
        """Load a gripper with its shipped (or given) checkpoints; checks that they match it."""
        g = Gripper.from_name(gripper, root=root, device=_device(device))
        stems = weights or default_weights(g.name if (root / g.name).is_dir() else str(g.folder), root)
        check_weights(g.name, stems)
        ws = Workspace.for_gripper(g)
        expected = basis_meta(g, ws)
        cvae, cvae_card = load_cvae(stems["cvae"], expected)
        lm, lm_card = load_links_mapper(stems["links_mapper"], expected)
        return cls(
            g, ws, cvae, lm, cfg, Taxonomy.for_gripper(g), {"cvae": cvae_card, "links_mapper": lm_card}
        )

    def with_config(self, cfg: PlannerConfig) -> GraspPlanner:
        """This planner with other settings: a shallow copy (same class, networks and any state a
        subclass added)."""
        planner = copy.copy(self)
        planner.cfg = cfg
        return planner

    # The object and the palm poses ---------------------------------------------------------------

    def prepare(self, obj: GraspObject) -> PreparedObject:
        """Build what planning needs of ``obj`` once: its convex hull (for the palm poses), its
        object field, its surface tree (for the force-closure check) and
        the tree of its collision points (for closing and ranking)."""
        obj.convex_hull  # noqa: B018 - cached on the object
        lookup = ObjectField(obj, self.cfg.fields, self.cfg.object_field)
        if self.cfg.force_closure:
            obj.surface_tree  # noqa: B018 - cached on the object
        obj.collision_tree  # noqa: B018 - cached on the object; closing and ranking read it
        return PreparedObject(obj, lookup)

    def sample_poses(self, obj: GraspObject, n: int, seed: int = 0, grasp_type: str | None = None) -> Tensor:
        """(n, 4, 4) palm poses on the dilated hull, the palm centre on the hull (T_object_palm); for a
        ``grasp_type`` that does not admit the palm, ``cfg.palm_standoff`` back along the palm normal."""
        normal = np.asarray(self.gripper.config.palm_normal, dtype=np.float64)
        T = sample_palm_poses(
            obj,
            n,
            palm_normal=normal,
            dilation=self.cfg.hull_dilation,
            seed=seed,
            palm_center=self.gripper.config.palm_center,
        )
        if grasp_type is not None and not self.admits_palm(grasp_type):
            back = torch.as_tensor(normal / np.linalg.norm(normal), dtype=T.dtype)
            T[:, :3, 3] -= self.cfg.palm_standoff * (T[:, :3, :3] @ back)
        return T.to(self.device)

    def admits_palm(self, grasp_type: str) -> bool:
        """Whether ``grasp_type`` admits a contact on the palm link (some region of it)."""
        palm = self.gripper.link_index(self.gripper.config.palm_link)
        return bool(self._parts(grasp_type)[0][palm])

    def encode(
        self, prepared: PreparedObject, T_object_palm: Tensor | np.ndarray, grasp_type: str | None = None
    ) -> ObjectEncoding:
        """F_O (B, M) of the object seen from each palm pose (normals negated), every grasp asked
        for ``grasp_type`` (None: the mixture of all types)."""
        T = validate_palm_poses(torch.as_tensor(T_object_palm, dtype=torch.float32)).to(self.device)
        lookup = self._object_field(prepared)
        field = torch.cat([lookup(T[rows], self.basis) for rows in _batches(len(T), _FIELD_BATCH)])
        types = None
        if grasp_type is not None:
            types = torch.full((len(T),), self.type_index(grasp_type), dtype=torch.long, device=self.device)
        return ObjectEncoding(field, T, types)

    # Grasp types ---------------------------------------------------------------------------------

    def type_index(self, grasp_type: str) -> int:
        """The index of ``grasp_type`` in `grasp_types`; an unknown name raises, listing them."""
        if grasp_type not in self.grasp_types:
            raise GoagError(
                f"unknown grasp type {grasp_type!r} for {self.gripper.name}; its types are "
                f"{', '.join(self.grasp_types)}"
            )
        return self.grasp_types.index(grasp_type)

    def _parts(self, grasp_type: str) -> tuple[Tensor, Tensor]:
        """(L,) links the type admits and (D,) joints it closes (`Taxonomy.admitted_links`,
        `Taxonomy.closing_joints`)."""
        if grasp_type not in self._type_parts:
            if self.taxonomy is None or grasp_type not in self.taxonomy.grasp_type_names:
                raise GoagError(
                    f"grasp type {grasp_type!r} is not in {self.gripper.name}'s taxonomy, so its links are "
                    "unknown: give the planner the taxonomy its CVAE was trained on"
                )
            self._type_parts[grasp_type] = (
                self.taxonomy.admitted_links(grasp_type).to(self.device),
                self.taxonomy.closing_joints(grasp_type).to(self.device),
            )
        return self._type_parts[grasp_type]

    def admitted_links(self, grasp_type: Tensor) -> Tensor:
        """(B, L) bool: the links each grasp's type (B,) (indices into `grasp_types`) admits."""
        return torch.stack([self._parts(name)[0] for name in self.grasp_types])[grasp_type]

    def closing_joints(self, grasp_type: Tensor) -> Tensor:
        """(B, D) bool: the joints that close for each grasp's type (B,), those moving its links."""
        return torch.stack([self._parts(name)[1] for name in self.grasp_types])[grasp_type]

    def type_reach(self, grasp_type: Tensor) -> Tensor:
        """(B, M) bool: the basis points the links of each grasp's type (B,) can reach
        (`Workspace.reach`, computed once per type)."""
        masks = []
        for name in self.grasp_types:
            if name not in self._type_reach and bool((grasp_type == self.grasp_types.index(name)).any()):
                self._type_reach[name] = self.workspace.reach(self.gripper, self._parts(name)[0])
            masks.append(self._type_reach.get(name, torch.zeros(len(self.basis), dtype=torch.bool)))
        return torch.stack(masks).to(self.device)[grasp_type]

    def _object_field(self, prepared: PreparedObject) -> ObjectField:
        """The prepared object's field, checked to be the one this planner's settings build."""
        lookup = prepared.field
        if lookup.fields != self.cfg.fields or lookup.cfg != self.cfg.object_field:
            raise GoagError(
                f"object '{prepared.obj.name}' was prepared with other field settings than this planner's "
                "(fields, object_field): prepare it with this planner (GraspPlanner.prepare)"
            )
        return lookup

    # Stages 1-4: contact source, selection, link assignment, force-closure filter ----------------

    @property
    def contact_source(self) -> ContactSource:
        """The stage-1 contact source ``cfg.contact_source`` names."""
        return registered_contact_source(self.cfg.contact_source)

    @torch.no_grad()
    def predict_contacts(
        self,
        enc: ObjectEncoding,
        generator: torch.Generator | None = None,
        z: Tensor | None = None,
        mixture_type: Tensor | None = None,
    ) -> ContactPrediction:
        """ĉ (B, M) for latent samples z ~ N(0, I) (or the given z (B, ψ)). With no type asked of a
        typed CVAE, each field is decoded for a type drawn uniformly with z (the mixture the CVAE
        was trained on), or for ``mixture_type`` (B,) when given (`ContactPrediction.grasp_type` of
        an earlier prediction, to decode the same latent again)."""
        return self._predict(enc, self._near(enc.field), generator, z, mixture_type)

    def _near(self, field: Tensor) -> Tensor | None:
        """(B, M) bool: the basis points ĉ is kept on, those nearest the object (the contact
        source's `ContactSource.surface_gate`); None: everywhere."""
        quantile = self.contact_source.surface_gate(self.cfg)
        return None if quantile is None else _near_object(field, quantile)

    @torch.no_grad()
    def _predict(
        self,
        enc: ObjectEncoding,
        near: Tensor | None,
        generator: torch.Generator | None = None,
        z: Tensor | None = None,
        mixture_type: Tensor | None = None,
    ) -> ContactPrediction:
        """`predict_contacts` with the surface gate's mask (B, M) given (`_near`): it depends on the
        pose only, so resampling finds it once."""
        B = enc.field.shape[0]
        if z is None:
            z = torch.randn(B, self.cvae.config.latent_dim, generator=generator).to(self.device)
        types = enc.grasp_type
        if types is None and self.cvae.typed:
            if mixture_type is None or mixture_type.shape != (B,) or bool((mixture_type < 0).any()):
                mixture_type = torch.randint(self.cvae.config.num_types, (B,), generator=generator)
            types = mixture_type.to(self.device)
        elif types is not None and not self.cvae.typed:
            raise GoagError(
                f"{self.gripper.name}'s CVAE was trained without grasp types, so it cannot be asked for one; "
                f"retrain it with `goag train --gripper {self.gripper.name} --skip-links-mapper`"
            )
        contact = self.contact_source.predict(self, enc, z, types, generator)
        if near is not None:
            contact = contact * near
        drawn = types if types is not None else torch.full((B,), -1, dtype=torch.long, device=self.device)
        return ContactPrediction(contact, z, drawn)

    def select_contacts(
        self, pred: ContactPrediction, generator: torch.Generator | None = None
    ) -> ContactSelection:
        """Basis points with ĉ > τ (or the top k), at most ``max_contacts`` per grasp."""
        contact = pred.contact
        threshold = self.cfg.tau
        # Rows with too few points above τ keep their top k. (Top-k for every row, the release's
        # selection, measured no better on objects: docs/results/prior_factors.md.)
        keep = contact > threshold
        use_topk = keep.sum(1) < self.cfg.min_contacts
        rows = use_topk.nonzero().squeeze(1)
        if len(rows) > 0:
            k = min(self.cfg.top_k, contact.shape[1])
            top = torch.zeros_like(keep[rows]).scatter_(1, contact[rows].topk(k, dim=1).indices, True)
            keep = keep.index_put((rows,), top)
        sel = select_contact_points(
            self.basis,
            keep.float(),
            None,
            threshold=0.5,
            num_points=self.cfg.max_contacts,
            generator=generator,
        )
        return sel._replace(values=contact.gather(1, sel.index))

    @torch.no_grad()
    def map_links(self, sel: ContactSelection, grasp_type: Tensor | None = None) -> Tensor:
        """(B, K) link label of each selected point (index into ``gripper.link_names``); with
        ``grasp_type`` (B,), the most likely of the links each grasp's type admits."""
        features = sel.values[..., None] if self.links_mapper.config.point_features else None
        logits = torch.cat(
            [
                self.links_mapper(sel.points[rows], None if features is None else features[rows])
                for rows in _batches(len(sel.points))
            ]
        )
        if grasp_type is not None:
            logits = logits.masked_fill(~self.admitted_links(grasp_type)[:, None, :], -torch.inf)
        return logits.argmax(-1)

    def check_force_closure(
        self,
        prepared: PreparedObject,
        enc: ObjectEncoding,
        sel: ContactSelection,
        links: Tensor,
        exact_margins: bool = False,
    ) -> ForceClosureCheck:
        """Per grasp: contacts grouped by link, one barycentre per link projected on the object
        surface (its outward normal), then the wrench-hull test of :mod:`goag.force_closure`.
        The verdicts are exact; the margins are too with ``exact_margins`` (for showing them), else
        some are bounds (`force_closure_batch`, faster)."""
        obj = prepared.obj
        B = links.shape[0]
        passed = torch.zeros(B, dtype=torch.bool)
        margin = torch.full((B,), -float("inf"))
        T = enc.T_object_palm.detach().cpu().numpy().astype(np.float64)
        p_obj = sel.points.detach().cpu().numpy() @ T[:, :3, :3].transpose(0, 2, 1) + T[:, None, :3, 3]
        labels = np.where(sel.valid.cpu().numpy(), links.cpu().numpy(), -1)
        # Links with fewer than min_points_per_link selected points do not count as contacts.
        num_links = len(self.gripper.link_names)
        flat = np.arange(B)[:, None] * num_links + labels.clip(min=0)
        per_link = np.bincount(flat[labels >= 0], minlength=B * num_links)
        labels[(labels >= 0) & (per_link[flat] < self.cfg.min_points_per_link)] = -1
        bary = link_barycentres_batch(p_obj, labels, obj.points, obj.normals, obj.surface_tree)
        count = torch.tensor([len(links_b) for _, _, links_b in bary], dtype=torch.long)
        tested = [b for b in range(B) if count[b] >= 2]
        center = obj.points.mean(0)
        results = force_closure_batch(
            [bary[b][:2] for b in tested], [center] * len(tested), self.cfg.friction, exact_margins
        )
        for b, res in zip(tested, results, strict=True):
            passed[b] = res.passed
            margin[b] = res.margin
        return ForceClosureCheck(passed.to(self.device), margin.to(self.device), count.to(self.device))

    def draw(
        self,
        prepared: PreparedObject,
        enc: ObjectEncoding,
        generator: torch.Generator | None = None,
        z: Tensor | None = None,
        mixture_type: Tensor | None = None,
    ) -> Proposal:
        """Stages 1-4 once: contacts for latent samples z ~ N(0, I) (or the given z (B, ψ), and in
        the mixture the given types, as `predict_contacts`), their selection and links, and the
        force-closure check (when ``cfg.force_closure``)."""
        return self._draw(prepared, enc, self._near(enc.field), generator, z, mixture_type)

    def _draw(
        self,
        prepared: PreparedObject,
        enc: ObjectEncoding,
        near: Tensor | None,
        generator: torch.Generator | None,
        z: Tensor | None,
        mixture_type: Tensor | None = None,
    ) -> Proposal:
        """`draw` with the surface gate's mask given (see `_predict`)."""
        prediction = self._predict(enc, near, generator, z, mixture_type)
        selection = self.select_contacts(prediction, generator)
        links = self.map_links(selection, enc.grasp_type)
        fc = self.check_force_closure(prepared, enc, selection, links) if self.cfg.force_closure else None
        tries = torch.ones(len(links), dtype=torch.long, device=self.device)
        return Proposal(prediction, selection, links, fc, tries)

    def propose(self, prepared: PreparedObject, enc: ObjectEncoding, generator: torch.Generator) -> Proposal:
        """Stages 1-4 with resampling: a :meth:`draw` for every grasp, then new draws for the
        grasps that fail the force-closure check, until they pass or ``max_tries`` were drawn."""
        near = self._near(enc.field)
        proposal = self._draw(prepared, enc, near, generator, None)
        for _ in range(self.cfg.max_tries - 1):
            if proposal.force_closure is None:
                break
            todo = (~proposal.force_closure.passed).nonzero().squeeze(1)
            if len(todo) == 0:
                break
            again = self._draw(
                prepared, enc.rows(todo), None if near is None else near[todo], generator, None
            )
            proposal = _accept(proposal, todo, again)
        return proposal

    # Stage 5: optimiser ---------------------------------------------------------------------------

    def optimize(
        self,
        prepared: PreparedObject,
        enc: ObjectEncoding,
        sel: ContactSelection,
        links: Tensor,
        callback: Callable[[int, Tensor, object], None] | None = None,
    ) -> OptimizationResult:
        """Joint values that put the assigned links on the selected points, for all grasps at once,
        from the open hand."""
        cfg = self.cfg.optimizer
        if cfg.self_penetration_margin is None:
            cfg = replace(cfg, self_penetration_margin=self.gripper.config.self_penetration_margin)
        return optimize_grasps(
            self.gripper,
            prepared.obj,
            enc.T_object_palm,
            sel.points,
            links,
            sel.valid,
            cfg,
            callback=callback,
        )

    def realise(
        self,
        prepared: PreparedObject,
        enc: ObjectEncoding,
        proposal: Proposal,
        callback: Callable[[int, Tensor, object], None] | None = None,
        timings: dict[str, float] | None = None,
    ) -> Realisation:
        """The stages after the proposal, for all its grasps at once: the optimiser (``callback``
        sees its iterates), then the closer (``PlannerConfig.closing``). :meth:`plan` and the
        workbench both run them through here; ``timings``, when given, receives the seconds of
        ``optimize`` and ``closing``."""
        start = time.perf_counter()
        result = self.optimize(prepared, enc, proposal.selection, proposal.links, callback)
        optimised = time.perf_counter()
        links = None if enc.grasp_type is None else self.admitted_links(enc.grasp_type)
        closed = closed_hand(
            self.cfg.closing, self.gripper, prepared.obj, result.T_object_palm, result.q, links
        )
        realised = Realisation(result, closed.q, closed.max_penetration)
        if timings is not None:
            timings["optimize"] = optimised - start
            timings["closing"] = time.perf_counter() - optimised
        return realised

    # All stages ----------------------------------------------------------------------------------

    def plan(
        self,
        obj: GraspObject | PreparedObject,
        num_grasps: int = 100,
        seed: int = 0,
        palm_poses: Tensor | np.ndarray | None = None,
        callback: Callable[[int, Tensor, object], None] | None = None,
        grasp_type: str | None = None,
    ) -> Grasps:
        """``num_grasps`` grasps of ``obj`` (palm poses sampled on its hull unless imposed), of
        ``grasp_type`` (one of `grasp_types`; None: the mixture of all types).

        A grasp of a type takes its contacts from the CVAE conditioned on that type, gives them only
        to the links the type admits, and closes only the fingers that move those links; the other
        links back out to ``ClosingConfig.keep_off`` from the object, and for a type that does not
        admit the palm the palm stands ``cfg.palm_standoff`` back from the hull.

        ``obj`` may be prepared already (:meth:`prepare`), so that several calls on one object
        build its field once."""
        if grasp_type is not None:
            self.type_index(grasp_type)
        if palm_poses is None and not num_grasps >= 1:
            raise GoagError(f"GraspPlanner.plan: num_grasps must be >= 1, got {num_grasps}")
        if palm_poses is not None and len(palm_poses) == 0:
            raise GoagError("GraspPlanner.plan: palm_poses is empty; expected (n, 4, 4) poses with n >= 1")
        timings: dict[str, float] = {}
        t_all = t = time.perf_counter()
        prepared = obj if isinstance(obj, PreparedObject) else self.prepare(obj)
        timings["prepare_object"], t = time.perf_counter() - t, time.perf_counter()
        generator = torch.Generator().manual_seed(seed)
        k = self.cfg.candidates
        if palm_poses is None:
            T = self.sample_poses(prepared.obj, num_grasps * k, seed, grasp_type)
        else:
            T = validate_palm_poses(torch.as_tensor(palm_poses, dtype=torch.float32)).to(self.device)
            T = T.repeat(k, 1, 1)  # each imposed pose: k candidates from their own latent draws
        timings["poses"], t = time.perf_counter() - t, time.perf_counter()
        enc = self.encode(prepared, T, grasp_type)
        timings["encode"], t = time.perf_counter() - t, time.perf_counter()
        proposal = self.propose(prepared, enc, generator)
        timings["contacts_and_force_closure"] = time.perf_counter() - t
        realised = self.realise(prepared, enc, proposal, callback, timings)
        grasps = self.grasps(prepared.obj.name, proposal, realised, timings, grasp_type)
        if k > 1:
            t = time.perf_counter()
            score = self.rank(prepared, enc.T_object_palm, realised.q, realised.max_penetration)
            # Candidate i + j·n is the j-th of returned grasp i: its best.
            best = score.reshape(k, -1).argmax(dim=0)
            chosen = best * (len(score) // k) + torch.arange(len(score) // k, device=score.device)
            grasps = grasps.take(chosen.cpu().numpy())
            timings["ranking"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t_all
        return grasps

    @torch.no_grad()
    def rank(
        self, prepared: PreparedObject, T_object_palm: Tensor, q: Tensor, penetration: Tensor | None = None
    ) -> Tensor:
        """(B,) :func:`goag.plan.ranking.rank_score` of planned grasps, from the contacts the hand
        makes at ``q`` (B, D): :meth:`realised_force_closure`, the deepest self-penetration (on the
        hand's collision geometry as MuJoCo collides it, `Gripper.crossing_depth`), the
        deepest penetration into the object (both ways; ``penetration`` (B,) [m] when it is known
        already, as `Realisation.max_penetration`), whether two touching links push against each other
        (:func:`goag.plan.ranking.opposition`) and the number of links touching. No physics."""
        touching = touching_points(self.gripper, prepared.obj, T_object_palm, q)
        realised_fc = self.realised_force_closure(prepared, T_object_palm, touching)
        self_penetration = self.gripper.crossing_depth(q)
        L = len(self.gripper.link_names)
        near_points = torch.zeros(len(q), L, device=q.device).scatter_add_(
            1, touching.links, touching.near.float()
        )
        if penetration is None:
            depth = link_distances(self.gripper, prepared.obj, T_object_palm, q)
            penetration = torch.relu(-depth).amax(dim=1)
        return rank_score(
            realised_fc,
            self_penetration.to(q.device),
            penetration,
            opposition(prepared.obj, T_object_palm, touching, L),
            (near_points > 0).sum(dim=1),
            L,
        )

    def realised_force_closure(
        self, prepared: PreparedObject, T_object_palm: Tensor, touching: TouchingPoints
    ) -> Tensor:
        """(B,) bool: :meth:`check_force_closure` on the contacts the hand makes, the collision
        points within touch of the object (:func:`goag.plan.ranking.touching_points`) standing in
        for the selected contacts."""
        # Collision points, not basis points: no index into W (the check reads points and validity).
        selection = ContactSelection(
            touching.points,
            torch.full_like(touching.links, -1),
            touching.near,
            touching.near.float(),
            touching.links,
        )
        encoding = ObjectEncoding(
            torch.empty(len(touching.points), 0, device=T_object_palm.device), T_object_palm
        )
        return self.check_force_closure(prepared, encoding, selection, touching.links).passed

    def grasps(
        self,
        object_name: str,
        proposal: Proposal,
        realised: Realisation,
        timings: dict[str, float],
        grasp_type: str | None = None,
    ) -> Grasps:
        """The planned grasps of a proposal and its realisation, with everything that produced them."""
        sel, fc, result = proposal.selection, proposal.force_closure, realised.optimisation
        return Grasps(
            gripper=self.gripper.name,
            object_name=object_name,
            joint_names=list(self.gripper.joint_names),
            link_names=list(self.gripper.link_names),
            T_object_palm=result.T_object_palm.detach().cpu().numpy(),
            q=realised.q.detach().cpu().numpy(),
            contacts=sel.points.detach().cpu().numpy(),
            contact_valid=sel.valid.cpu().numpy(),
            contact_links=proposal.links.cpu().numpy(),
            force_closure=(
                fc.passed.cpu().numpy() if fc is not None else np.zeros(len(realised.q), dtype=bool)
            ),
            force_closure_checked=fc is not None,
            force_closure_tries=proposal.tries.cpu().numpy(),
            energies={k: v.detach().cpu().numpy() for k, v in result.energies._asdict().items()},
            max_penetration=realised.max_penetration.detach().cpu().numpy(),
            contact_distance=result.contact_distance.detach().cpu().numpy(),
            timings=timings,
            grasp_type=grasp_type,
        )


def _grasp_types(cvae: CVAE, card: dict, taxonomy: Taxonomy | None) -> list[str]:
    """The grasp types of a planner: the typed CVAE's, from its card, else the taxonomy's."""
    if cvae.typed:
        names = card.get("grasp_types")
        if not isinstance(names, list) or len(names) != cvae.config.num_types:
            raise GoagError(
                f"the CVAE is conditioned on {cvae.config.num_types} grasp types but its card names "
                f"{names!r}; retrain it with goag train"
            )
        return [str(n) for n in names]
    return [] if taxonomy is None else list(taxonomy.grasp_type_names)


def _near_object(field: Tensor, quantile: float) -> Tensor:
    """(B, M) bool: the basis points whose F_O is within the lowest ``quantile`` of each grasp's
    (``F_O < torch.quantile(F_O, quantile)``, found by one order statistic instead of a sort)."""
    position = quantile * (field.shape[1] - 1)
    kth = field.kthvalue(math.floor(position) + 1, dim=1, keepdim=True).values
    return field <= kth if position > math.floor(position) else field < kth


def _accept(proposal: Proposal, rows: Tensor, again: Proposal) -> Proposal:
    """``proposal`` after a new draw ``again`` for its grasps ``rows`` (R,): each of them counts
    one more try, and takes the new draw where that passed the force-closure check."""
    assert again.force_closure is not None and proposal.force_closure is not None
    tries = proposal.tries.clone()
    tries[rows] += 1
    better = again.force_closure.passed
    upd = rows[better]
    if len(upd) == 0:
        return proposal._replace(tries=tries)

    def take(old: tuple, new: tuple) -> list[Tensor]:
        return [_put(a, upd, b[better]) for a, b in zip(old, new, strict=True)]

    return Proposal(
        ContactPrediction(*take(proposal.prediction, again.prediction)),
        ContactSelection(*take(proposal.selection, again.selection)),
        _put(proposal.links, upd, again.links[better]),
        ForceClosureCheck(*take(proposal.force_closure, again.force_closure)),
        tries,
    )


_NETWORK_BATCH = 64
"""Grasps per pass through the links mapper: past about a hundred its time per grasp grows with
the batch, as the activations outgrow the caches (``docs/results/planner_settings.md``)."""
_FIELD_BATCH = 128
"""Palm poses per object-field lookup (M points each), for the same reason."""


def _batches(count: int, size: int = _NETWORK_BATCH) -> list[slice]:
    """Consecutive slices of at most ``size`` covering ``range(count)`` (one, empty, for 0)."""
    return [slice(start, start + size) for start in range(0, max(count, 1), size)]


def _put(dst: Tensor, index: Tensor, values: Tensor) -> Tensor:
    out = dst.clone()
    out[index] = values
    return out
