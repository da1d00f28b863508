"""GOAG inference: from an unseen object to optimised, force-closure-checked grasps.

Stages (each callable on its own; :meth:`GraspPlanner.plan` runs them all):

1. palm poses ``T_object_palm`` (B, 4, 4): sampled on the object's dilated convex hull, or imposed;
2. :meth:`~GraspPlanner.encode`: the object's aligned distance field F_O on the basis points W,
   object normals negated (see :mod:`goag.fields`);
3. :meth:`~GraspPlanner.predict_contacts`: z ~ N(0, I), the CVAE decoder gives ĉ (B, M);
4. :meth:`~GraspPlanner.select_contacts`: basis points with ĉ > τ (or the top k);
5. :meth:`~GraspPlanner.map_links`: the links mapper labels each selected point with a link;
6. :meth:`~GraspPlanner.check_force_closure`: one barycentre per link projected on the object,
   friction cones, origin strictly inside the wrench hull; grasps that fail get a new z (up to
   ``max_tries``) and the ones that never pass are reported;
7. :meth:`~GraspPlanner.optimize`: batched joint optimisation of all grasps at once.

Distance field speed-up: ``field_method="grid"`` (default) precomputes the object's field once in
its own frame and reads it at the basis points for any pose (:mod:`goag.object_field`);
``"exact"`` computes the minimum over every object point for every pose (M × P per pose).
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import torch
from torch import Tensor

from .checkpoint import load_cvae, load_links_mapper
from .errors import GoagError
from .fields import FieldConfig, distance_field
from .force_closure import FrictionConfig, force_closure_batch, link_barycentres_batch
from .grasps import Grasps
from .gripper import GRIPPERS_ROOT, Gripper
from .hand_library import ConfigurationLibrary, LibraryConfig
from .models.cvae import CVAE
from .models.links_mapper import LinksMapper, select_contact_points
from .object_field import ObjectField, ObjectFieldConfig
from .objects import GraspObject, load_object, resolve_object
from .optimize import OptimizationResult, OptimizeConfig, optimize_grasps
from .palm_poses import DEFAULT_HULL_DILATION, sample_palm_poses, validate_palm_poses
from .recipe import basis_meta, default_weights
from .settings import check_choices, convert_field
from .taxonomy import Taxonomy
from .workspace import Workspace, reach_table


@dataclass(frozen=True)
class PlannerConfig:
    """Inference settings (defaults: the paper's, where the release differs see DESIGN.md)."""

    tau: float = 0.8
    """Contact threshold τ on ĉ."""
    top_k: int = 100
    """Points kept when fewer than ``min_contacts`` pass τ (their top ``top_k`` by ĉ)."""
    min_contacts: int = 8
    """Fewest selected points; below it the top ``top_k`` are used instead."""
    max_contacts: int = 128
    """Most selected points per grasp (a random subset beyond it), the links mapper's input size
    (128, as it was trained; the optimiser's cost grows with it)."""
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    """Friction model of the force-closure check (μ = 0.3, 8 cone edges)."""
    force_closure: bool = True
    """Run the force-closure check with resampling (off: the paper's ablation "w/o FC")."""
    max_tries: int = 20
    """Latent samples tried per grasp before giving up on force closure."""
    min_points_per_link: int = 3
    """Selected points a link needs before it counts as a contact in the force-closure check."""
    optimizer: OptimizeConfig = field(default_factory=OptimizeConfig)
    """Joint optimisation settings."""
    hull_dilation: float = DEFAULT_HULL_DILATION
    """Scale of the convex hull on which palm poses are sampled (``goag.palm_poses.DEFAULT_HULL_DILATION``:
    the raw hull, as the release; the paper states 1.1)."""
    field_method: Literal["grid", "exact"] = "grid"
    """How the object's distance field is computed (see the module docstring)."""
    object_field: ObjectFieldConfig = field(default_factory=ObjectFieldConfig)
    """Grids of the precomputed object field (``field_method="grid"``)."""
    fields: FieldConfig = field(default_factory=FieldConfig)
    """Aligned-distance formulas; must match those the CVAE was trained with."""
    surface_gate: float | None = 0.05
    """Keep ĉ only on the basis points nearest the object: those whose F_O is within this lowest
    quantile of the grasp's field (the same restriction the random-contact baseline has); ``None``:
    the paper's pipeline, ĉ everywhere. A deviation from the paper, on by default because it is
    measured: the shipped CVAEs put some of their points above τ 10-40 mm off the object, and on the
    14 demo objects × 10 grasps (same seeds) strict success went from 12.9 / 7.9 / 1.4 % (Allegro /
    Barrett / Shadow, ``None``) to 17.1 / 12.1 / 7.1 % with 0.05 (15.7 / 7.9 / 2.9 % with 0.1)."""
    inside_gate: float | None = None
    """Drop ĉ on the basis points more than this far inside the object [m] (its signed distance at
    each palm pose): no link can touch there. ``None``: the paper's pipeline, no such test. Alone
    it lowered Allegro's strict success (21.1 → 17.0 %, 14 demo objects × 50 grasps); it is meant
    for ``link_assignment="configurations"``."""
    reach_mask: bool = False
    """Let the links mapper choose, for each point, only among the links that can reach that basis
    point at all (:func:`goag.workspace.reach_table`, built from the gripper on first use, ~10 s).
    Off by default (the paper's pipeline): on the 14 demo objects it helped Allegro (strict (plain)
    success 20.4 (27.7) → 21.6 (29.6) % with 100 grasps each, 17.1 → 23.6 % with 10) and not
    Barrett (12.1 → 11.4 %, 10 grasps) or Shadow (7.1 → 3.6 %, 10 grasps)."""
    link_assignment: Literal["links_mapper", "configurations"] = "links_mapper"
    """How the selected points get their links. ``links_mapper``: the paper's, each point labelled
    by the links mapper, the optimiser starting from the open hand. ``configurations``: the
    configuration of the gripper's own library (:mod:`goag.hand_library`) whose handprint comes
    closest to the selected points without entering the object labels them, and is the start
    (``library.start="open"``: the labels only). Off by default because success did not follow
    (README, "Jointly reachable labels"): with ``inside_gate=0.002`` and the open start, 14 demo
    objects × 100 grasps, strict success 19.6 / 15.0 / 6.6 % against 20.4 / 15.9 / 5.6 % (Allegro /
    Barrett / Shadow; median contact distance 13 / 28 / 14 mm against 25 / 44 / 20 mm); with the
    random contacts (``contact_source="random"``) it raised Allegro's from 23.0 to 29.6 % and lowered
    Barrett's from 21.5 to 17.4 % (Shadow 13.9 → 12.6 %)."""
    library: LibraryConfig = field(default_factory=LibraryConfig)
    """The configuration library of ``link_assignment="configurations"``."""
    contact_source: Literal["cvae", "random"] = "cvae"
    """``random`` replaces ĉ by noise (a baseline measuring what the learned prior adds)."""
    project_contacts: bool = False
    """Move each selected basis point onto the nearest sample of the object's surface before the
    force-closure test and the optimisation (:meth:`GraspPlanner.project_contacts`). The predicted
    points lie off the surface (median 14 mm for the shipped Allegro CVAE on primitives); projected,
    they are on it but often out of the fingers' reach from the fixed palm pose (measured: median
    contact distance 13-44 mm per demo object with it, 24-37 mm without). ``False`` (default):
    the paper's pipeline, the basis points themselves."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.surface_gate is not None and not 0.0 < self.surface_gate <= 1.0:
            raise GoagError(f"PlannerConfig: surface_gate must be in (0, 1] or None, got {self.surface_gate}")


class ObjectEncoding(NamedTuple):
    """The object seen from each palm pose."""

    field: Tensor
    """(B, M) aligned distance field F_O on the basis points."""
    T_object_palm: Tensor
    """(B, 4, 4) palm poses in the object frame."""
    inside: Tensor | None = None
    """(B, M) bool: basis points deeper inside the object than ``PlannerConfig.inside_gate``
    (None when that gate is off)."""


class ContactPrediction(NamedTuple):
    contact: Tensor
    """(B, M) predicted contact field ĉ in [0, 1]."""
    z: Tensor
    """(B, ψ) latent samples that produced it."""


class ContactSelection(NamedTuple):
    points: Tensor
    """(B, K, 3) selected basis points, palm frame [m]."""
    index: Tensor
    """(B, K) their indices in W."""
    valid: Tensor
    """(B, K) bool; padding slots are False."""
    values: Tensor
    """(B, K) their ĉ."""


class LinkAssignment(NamedTuple):
    links: Tensor
    """(B, K) link label of each selected point (index into ``gripper.link_names``)."""
    q_init: Tensor | None
    """(B, D) the optimiser's start, or None for the open hand."""


class ForceClosureCheck(NamedTuple):
    passed: Tensor
    """(B,) bool."""
    margin: Tensor
    """(B,) wrench-space margin (> 0 inside)."""
    num_links: Tensor
    """(B,) links in contact (barycentres)."""


class Proposal(NamedTuple):
    """What :meth:`GraspPlanner.propose` accepted for each grasp."""

    prediction: ContactPrediction
    selection: ContactSelection
    links: Tensor
    """(B, K) link labels."""
    force_closure: ForceClosureCheck | None
    """None when the check is off."""
    tries: Tensor
    """(B,) latent samples tried."""
    q_init: Tensor | None
    """(B, D) the optimiser's start, None for the open hand."""


def _device(device: str | torch.device) -> torch.device:
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class GraspPlanner:
    """The GOAG pipeline for one gripper with its trained CVAE and links mapper."""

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
        self._basis_np = workspace.points.cpu().numpy().astype(np.float64)
        self._field: ObjectField | None = None
        self._field_for: GraspObject | None = None
        self._reach: dict[str, Tensor] = {}
        self._library: dict[tuple, ConfigurationLibrary] = {}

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
        missing = [k for k, s in stems.items() if not s.with_suffix(".safetensors").is_file()]
        if missing:
            raise GoagError(
                f"no trained {' and '.join(missing)} weights for gripper '{g.name}' in {g.folder / 'weights'}: "
                f"run `goag train --gripper {g.name}`"
            )
        ws = Workspace.for_gripper(g)
        expected = basis_meta(g, ws)
        cvae, cvae_card = load_cvae(stems["cvae"], expected)
        lm, lm_card = load_links_mapper(stems["links_mapper"], expected)
        return cls(
            g, ws, cvae, lm, cfg, Taxonomy.for_gripper(g), {"cvae": cvae_card, "links_mapper": lm_card}
        )

    def with_config(self, cfg: PlannerConfig) -> GraspPlanner:
        """This planner with other settings: a shallow copy (same class, networks and any state a
        subclass added) whose object-field cache starts empty."""
        planner = copy.copy(self)
        planner.cfg = cfg
        planner._field, planner._field_for = None, None
        return planner

    # Stage 1 -------------------------------------------------------------------------------------

    def sample_poses(self, obj: GraspObject, n: int, seed: int = 0) -> Tensor:
        """(n, 4, 4) palm poses on the dilated hull, the palm centre on the hull (T_object_palm)."""
        T = sample_palm_poses(
            obj,
            n,
            palm_normal=np.asarray(self.gripper.config.palm_normal),
            dilation=self.cfg.hull_dilation,
            seed=seed,
        )
        offset = torch.eye(4)
        offset[:3, 3] = -torch.tensor(self.gripper.config.palm_center)
        return (T @ offset).to(self.device)

    # Stage 2 -------------------------------------------------------------------------------------

    def encode(self, obj: GraspObject, T_object_palm: Tensor | np.ndarray) -> ObjectEncoding:
        """F_O (B, M) of the object seen from each palm pose (normals negated)."""
        T = validate_palm_poses(torch.as_tensor(T_object_palm, dtype=torch.float32)).to(self.device)
        if self.cfg.field_method == "exact":
            Rt = T[:, :3, :3].transpose(1, 2)
            pts = torch.as_tensor(obj.points, device=self.device)
            nrm = torch.as_tensor(obj.normals, device=self.device)
            p_palm = (pts[None] - T[:, None, :3, 3]) @ Rt.transpose(1, 2)
            n_palm = nrm[None] @ Rt.transpose(1, 2)
            field = distance_field(p_palm, -n_palm, self.basis, self.cfg.fields)
        else:
            lookup = self.object_field(obj)
            field = torch.cat([lookup(T[rows], self.basis) for rows in _batches(len(T), _FIELD_BATCH)])
        return ObjectEncoding(field, T, self._inside(obj, T))

    @torch.no_grad()
    def _inside(self, obj: GraspObject, T: Tensor) -> Tensor | None:
        if self.cfg.inside_gate is None:
            return None
        x = self.basis @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
        return obj.signed_distance(x) < -self.cfg.inside_gate

    def prepare(self, obj: GraspObject) -> None:
        """Build what planning needs of ``obj`` once (its convex hull, its object field, its surface
        tree); later calls, and the stages, reuse them."""
        obj.convex_hull  # noqa: B018 - cached on the object
        if self.cfg.field_method != "exact":
            self.object_field(obj)
        if self.cfg.force_closure or self.cfg.project_contacts:
            obj.surface_tree  # noqa: B018 - cached on the object

    def object_field(self, obj: GraspObject) -> ObjectField:
        """The object's precomputed field (built on first use, then reused for every pose)."""
        if self._field_for is not obj:
            self._field = ObjectField(obj, self.cfg.fields, self.cfg.object_field)
            self._field_for = obj
        assert self._field is not None
        return self._field

    # Stage 3-5 -----------------------------------------------------------------------------------

    @torch.no_grad()
    def predict_contacts(
        self, enc: ObjectEncoding, generator: torch.Generator | None = None, z: Tensor | None = None
    ) -> ContactPrediction:
        """ĉ (B, M) for latent samples z ~ N(0, I) (or the given z (B, ψ))."""
        return self._predict(enc, self._near(enc.field), generator, z)

    def _near(self, field: Tensor) -> Tensor | None:
        """(B, M) bool: the basis points ĉ is kept on, those nearest the object (the surface gate;
        random fields always keep the lowest 5 % of F_O, where the object is, as any contact must
        be); None: everywhere."""
        quantile = 0.05 if self.cfg.contact_source == "random" else self.cfg.surface_gate
        return None if quantile is None else _near_object(field, quantile)

    @torch.no_grad()
    def _predict(
        self,
        enc: ObjectEncoding,
        near: Tensor | None,
        generator: torch.Generator | None = None,
        z: Tensor | None = None,
    ) -> ContactPrediction:
        """`predict_contacts` with the surface gate's mask (B, M) given (`_near`): it depends on the
        pose only, so resampling finds it once."""
        B = enc.field.shape[0]
        if z is None:
            z = torch.randn(B, self.cvae.config.latent_dim, generator=generator).to(self.device)
        if self.cfg.contact_source == "random":
            contact = torch.rand(B, self.basis.shape[0], generator=generator).to(self.device)
        else:
            contact = self.cvae.decode(enc.field, z)
        if near is not None:
            contact = contact * near
        if enc.inside is not None:
            contact = contact.masked_fill(enc.inside, 0.0)
        return ContactPrediction(contact, z)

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
        return ContactSelection(sel.points, sel.index, sel.valid, contact.gather(1, sel.index))

    @torch.no_grad()
    def map_links(self, sel: ContactSelection) -> Tensor:
        """(B, K) link label of each selected point (index into ``gripper.link_names``)."""
        features = sel.values[..., None] if self.links_mapper.config.point_features else None
        logits = torch.cat(
            [
                self.links_mapper(sel.points[rows], None if features is None else features[rows])
                for rows in _batches(len(sel.points))
            ]
        )
        if self.cfg.reach_mask:
            allowed = self.reach[sel.index]  # (B, K, L)
            allowed = allowed | ~allowed.any(-1, keepdim=True)  # a point no link reaches: unmasked
            logits = logits.masked_fill(~allowed, -torch.inf)
        return logits.argmax(-1)

    def assign_links(self, obj: GraspObject, enc: ObjectEncoding, sel: ContactSelection) -> LinkAssignment:
        """Links of the selected points and the optimiser's start, as ``cfg.link_assignment`` says:
        the links mapper's labels and the open hand, or a library configuration's."""
        if self.cfg.link_assignment == "links_mapper":
            return LinkAssignment(self.map_links(sel), None)
        match = self.library.match(obj, enc.T_object_palm, sel.index, sel.valid)
        return LinkAssignment(match.links, match.q if self.cfg.library.start == "configuration" else None)

    @property
    def library(self) -> ConfigurationLibrary:
        """The gripper's configuration library for ``cfg.library`` (loaded or built on first use;
        its tables are shared with the planners :meth:`with_config` derives, whatever their search
        settings)."""
        key = self.cfg.library.tables
        if key not in self._library:
            self._library[key] = ConfigurationLibrary.for_gripper(self.gripper, self.basis, self.cfg.library)
        return self._library[key].searched_with(self.cfg.library)

    @property
    def reach(self) -> Tensor:
        """(M, L) bool: the links that can reach each basis point (:func:`goag.workspace.reach_table`),
        built on first use and shared with the planners :meth:`with_config` derives."""
        if "table" not in self._reach:
            self._reach["table"] = reach_table(self.gripper, self.basis)
        return self._reach["table"]

    @reach.setter
    def reach(self, table: Tensor) -> None:
        self._reach["table"] = table

    @torch.no_grad()
    def project_contacts(
        self, obj: GraspObject, enc: ObjectEncoding, sel: ContactSelection
    ) -> ContactSelection:
        """The selection with each point moved onto the nearest object surface sample (palm frame);
        unchanged when ``cfg.project_contacts`` is off."""
        if not self.cfg.project_contacts:
            return sel
        T = enc.T_object_palm
        R, t = T[:, :3, :3], T[:, None, :3, 3]
        p_obj = sel.points @ R.transpose(1, 2) + t  # (B, K, 3)
        surface = torch.as_tensor(obj.points, dtype=p_obj.dtype, device=p_obj.device)
        nearest = torch.cat(
            [torch.cdist(chunk, surface[None]).argmin(-1) for chunk in p_obj.split(16)], dim=0
        )
        return sel._replace(points=(surface[nearest] - t) @ R)

    # Stage 6 -------------------------------------------------------------------------------------

    def check_force_closure(
        self,
        obj: GraspObject,
        enc: ObjectEncoding,
        sel: ContactSelection,
        links: Tensor,
        exact_margins: bool = False,
    ) -> ForceClosureCheck:
        """Per grasp: contacts grouped by link, one barycentre per link projected on the object
        surface (its outward normal), then the wrench-hull test of :mod:`goag.force_closure`.
        The margins are exact with ``exact_margins``, else some are bounds (`force_closure_batch`)."""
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

    # Stage 7 -------------------------------------------------------------------------------------

    def optimize(
        self,
        obj: GraspObject,
        enc: ObjectEncoding,
        sel: ContactSelection,
        links: Tensor,
        callback: Callable[[int, Tensor, object], None] | None = None,
        q_init: Tensor | None = None,
    ) -> OptimizationResult:
        """Joint values that put the assigned links on the selected points, for all grasps at once,
        from ``q_init`` (B, D) or the open hand."""
        cfg = self.cfg.optimizer
        if cfg.self_penetration_margin is None:
            cfg = replace(cfg, self_penetration_margin=self.gripper.config.self_penetration_margin)
        return optimize_grasps(
            self.gripper, obj, enc.T_object_palm, sel.points, links, sel.valid, cfg, q_init, callback
        )

    # All stages ----------------------------------------------------------------------------------

    def propose(
        self, obj: GraspObject, enc: ObjectEncoding, generator: torch.Generator, exact_margins: bool = False
    ) -> Proposal:
        """Stages 3–6 with resampling: the accepted prediction, selection, links and start, the
        force-closure check and the number of tries per grasp (B,); ``exact_margins`` as for
        :meth:`check_force_closure`."""
        near = self._near(enc.field)
        pred = self._predict(enc, near, generator)
        sel = self.select_contacts(pred, generator)
        links, q_init = self.assign_links(obj, enc, sel)
        sel = self.project_contacts(obj, enc, sel)
        tries = torch.ones(len(links), dtype=torch.long, device=self.device)
        if not self.cfg.force_closure:
            return Proposal(pred, sel, links, None, tries, q_init)
        fc = self.check_force_closure(obj, enc, sel, links, exact_margins)
        for _ in range(self.cfg.max_tries - 1):
            todo = (~fc.passed).nonzero().squeeze(1)
            if len(todo) == 0:
                break
            sub = ObjectEncoding(
                enc.field[todo], enc.T_object_palm[todo], None if enc.inside is None else enc.inside[todo]
            )
            p2 = self._predict(sub, None if near is None else near[todo], generator)
            s2 = self.select_contacts(p2, generator)
            l2, q2 = self.assign_links(obj, sub, s2)
            s2 = self.project_contacts(obj, sub, s2)
            f2 = self.check_force_closure(obj, sub, s2, l2, exact_margins)
            tries[todo] += 1
            better = f2.passed
            upd = todo[better]
            if len(upd) == 0:
                continue
            pred = ContactPrediction(
                _put(pred.contact, upd, p2.contact[better]), _put(pred.z, upd, p2.z[better])
            )
            sel = ContactSelection(*(_put(a, upd, b[better]) for a, b in zip(sel, s2, strict=True)))
            links = _put(links, upd, l2[better])
            if q_init is not None and q2 is not None:
                q_init = _put(q_init, upd, q2[better])
            fc = ForceClosureCheck(*(_put(a, upd, b[better]) for a, b in zip(fc, f2, strict=True)))
        return Proposal(pred, sel, links, fc, tries, q_init)

    def plan(
        self,
        obj: GraspObject,
        num_grasps: int = 100,
        seed: int = 0,
        palm_poses: Tensor | np.ndarray | None = None,
        callback: Callable[[int, Tensor, object], None] | None = None,
    ) -> Grasps:
        """``num_grasps`` grasps of ``obj`` (palm poses sampled on its hull unless imposed)."""
        if palm_poses is None and not num_grasps >= 1:
            raise GoagError(f"GraspPlanner.plan: num_grasps must be >= 1, got {num_grasps}")
        if palm_poses is not None and len(palm_poses) == 0:
            raise GoagError("GraspPlanner.plan: palm_poses is empty; expected (n, 4, 4) poses with n >= 1")
        if self.cfg.link_assignment == "configurations":
            self.library  # noqa: B018 - loaded (or built) once per gripper, outside the timings
        timings: dict[str, float] = {}
        t_all = t = time.perf_counter()
        self.prepare(obj)
        timings["prepare_object"], t = time.perf_counter() - t, time.perf_counter()
        generator = torch.Generator().manual_seed(seed)
        if palm_poses is None:
            T = self.sample_poses(obj, num_grasps, seed)
        else:
            T = validate_palm_poses(torch.as_tensor(palm_poses, dtype=torch.float32)).to(self.device)
        timings["poses"], t = time.perf_counter() - t, time.perf_counter()
        enc = self.encode(obj, T)
        timings["encode"], t = time.perf_counter() - t, time.perf_counter()
        pred, sel, links, fc, tries, q_init = self.propose(obj, enc, generator)
        timings["contacts_and_force_closure"], t = time.perf_counter() - t, time.perf_counter()
        result = self.optimize(obj, enc, sel, links, callback, q_init)
        timings["optimize"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t_all
        return Grasps(
            gripper=self.gripper.name,
            object_name=obj.name,
            joint_names=list(self.gripper.joint_names),
            link_names=list(self.gripper.link_names),
            T_object_palm=result.T_object_palm.detach().cpu().numpy(),
            q=result.q.detach().cpu().numpy(),
            contacts=sel.points.cpu().numpy(),
            contact_valid=sel.valid.cpu().numpy(),
            contact_links=links.cpu().numpy(),
            force_closure=(fc.passed.cpu().numpy() if fc is not None else np.zeros(len(T), dtype=bool)),
            force_closure_checked=fc is not None,
            force_closure_tries=tries.cpu().numpy(),
            energies={k: v.detach().cpu().numpy() for k, v in result.energies._asdict().items()},
            max_penetration=result.max_penetration.detach().cpu().numpy(),
            contact_distance=result.contact_distance.detach().cpu().numpy(),
            timings=timings,
        )


def _near_object(field: Tensor, quantile: float) -> Tensor:
    """(B, M) bool: the basis points whose F_O is within the lowest ``quantile`` of each grasp's
    (``F_O < torch.quantile(F_O, quantile)``, found by one order statistic instead of a sort)."""
    position = quantile * (field.shape[1] - 1)
    kth = field.kthvalue(math.floor(position) + 1, dim=1, keepdim=True).values
    return field <= kth if position > math.floor(position) else field < kth


_NETWORK_BATCH = 64
"""Grasps per pass through the links mapper. Past about a hundred its time per grasp grows with
the batch, as the activations outgrow the caches: 0.8-0.9 ms per grasp at 50-100, 1.5 ms at 400
and 2.0 ms at 1000 (Allegro, P = 128, this 2-core VM, session 7)."""
_FIELD_BATCH = 128
"""Palm poses per object-field lookup (M points each), for the same reason."""


def _batches(count: int, size: int = _NETWORK_BATCH) -> list[slice]:
    """Consecutive slices of at most ``size`` covering ``range(count)`` (one, empty, for 0)."""
    return [slice(start, start + size) for start in range(0, max(count, 1), size)]


def _put(dst: Tensor, index: Tensor, values: Tensor) -> Tensor:
    out = dst.clone()
    out[index] = values
    return out


def planner_changes(items: Sequence[str], cfg: PlannerConfig) -> PlannerConfig:
    """``cfg`` with the ``field=value`` / ``section.field=value`` changes of ``--planner`` applied.

    Values are Python literals (``0.001``, ``'collision'``, ``True``); a bare word is taken as a
    string. Each value is checked against its field's type (an integer is taken for a float); unknown
    fields, values of the wrong type, unknown choices and invalid values raise a :class:`GoagError`
    that names them.
    """
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise GoagError(f"--planner expects field=value, got {item!r}")
        try:
            value = ast.literal_eval(text.strip())
        except (ValueError, SyntaxError):
            value = text.strip()
        *sections, name = key.strip().split(".")
        path, owner = [], cfg
        for section in sections:
            if not dataclasses.is_dataclass(getattr(owner, section, None)):
                raise GoagError(
                    f"--planner {item!r}: {section!r} is not a settings section of {type(owner).__name__}"
                )
            path.append((owner, section))
            owner = getattr(owner, section)
        fields = {f.name for f in dataclasses.fields(owner)}  # type: ignore[arg-type]
        if name not in fields:
            raise GoagError(
                f"--planner {item!r}: {type(owner).__name__} has no field {name!r}; fields: {', '.join(sorted(fields))}"
            )
        try:
            value = convert_field(type(owner), name, value)
            changed = replace(owner, **{name: value})  # type: ignore[type-var]
            for parent, section in reversed(path):
                changed = replace(parent, **{section: changed})  # type: ignore[type-var]
        except (GoagError, TypeError, ValueError) as error:
            raise GoagError(f"--planner {item!r}: {error}") from error
        cfg = changed  # type: ignore[assignment]
    return cfg


@dataclass(frozen=True)
class PlanCommand:
    """Plan grasps of one object and save them (NPZ + JSON)."""

    object: Path
    """Mesh or point cloud (OBJ, STL, PLY, OFF, GLB, NPY/NPZ, XYZ), or a demo object name."""
    gripper: str = "allegro"
    """Registered gripper name."""
    num: int = 100
    """Number of grasps."""
    out: Path = Path("grasps.npz")
    """Output file (a ``.json`` with the metadata is written beside it)."""
    seed: int = 0
    """Seed of the palm poses and the latent samples."""
    no_force_closure: bool = False
    """Skip the force-closure check (the paper's "w/o FC" ablation)."""
    device: str = "auto"
    """``cpu``, ``cuda`` or ``auto`` (CUDA when present)."""
    planner: tuple[str, ...] = ()
    """Planner settings changed from the defaults, as ``field=value`` of ``PlannerConfig`` or
    ``optimizer.field=value`` of its ``OptimizeConfig`` (values as Python literals, e.g.
    ``tau=0.7 optimizer.iterations=300``), as ``goag benchmark --planner`` takes them."""


def check_plan_command(cmd: PlanCommand) -> tuple[PlannerConfig, Path]:
    """The planner settings and the object file of ``goag plan``, after checking what can be
    checked before anything is loaded: ``--num``, the ``--out`` folder, ``--planner`` and
    ``--object`` (a :class:`GoagError` names the first bad one)."""
    if cmd.num < 1:
        raise GoagError(f"--num must be >= 1 (the number of grasps to plan), got {cmd.num}")
    out = cmd.out.with_suffix(".npz")
    if cmd.out.is_dir() or out.is_dir():
        raise GoagError(
            f"--out {cmd.out}: is a folder; expected a file path such as {cmd.out / 'grasps.npz'}"
        )
    if not out.parent.is_dir():
        raise GoagError(
            f"--out {cmd.out}: the folder {out.parent} does not exist; expected the path of a file in an "
            "existing folder (create the folder first)"
        )
    if not os.access(out.parent, os.W_OK):
        raise GoagError(
            f"--out {cmd.out}: the folder {out.parent} is not writable; expected a folder you can write to"
        )
    cfg = planner_changes(cmd.planner, PlannerConfig(force_closure=not cmd.no_force_closure))
    return cfg, resolve_object(cmd.object)


def run_plan_command(cmd: PlanCommand) -> None:
    cfg, path = check_plan_command(cmd)
    obj = load_object(path)
    planner = GraspPlanner.from_pretrained(cmd.gripper, cfg, device=cmd.device)
    grasps = planner.plan(obj, cmd.num, seed=cmd.seed)
    grasps.save(cmd.out)
    print(grasps.summary())
    print(f"saved {cmd.out} and {cmd.out.with_suffix('.json')}")
