"""A tab's planning: the gripper's :class:`~goag.plan.planner.GraspPlanner` run stage by stage on
the object shown at the hand's palm pose (proposal, force closure, joint optimisation with
closing), the physics test of the result and its replay, and export.

Every number comes from the planner and ``goag.eval.sim``; this module only keeps their outputs in
the numpy forms the view draws."""

from __future__ import annotations

import hashlib
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from goag.errors import GoagError
from goag.plan.optimize import Energies, OptimizeConfig

from .errors import WorkbenchError
from .hand_pose import HandPose
from .object_source import ObjectSource

if TYPE_CHECKING:
    from goag.eval.sim import ConvexDecomposition, PhysicsProtocol, PhysicsResult, Trajectory
    from goag.plan.grasps import Grasps
    from goag.plan.planner import GraspPlanner, ObjectEncoding, PreparedObject, Proposal, Realisation

    from .state import ObjectState, Resources

DEFAULT_PROTOCOL = "goag-mj-v1"
"""The physics protocol chosen when a tab opens (a key of ``goag.eval.sim.PROTOCOLS``)."""

ENERGY_TERMS: tuple[str, ...] = Energies._fields
"""The optimiser's energy terms (goag.plan.optimize.Energies fields)."""
WEIGHTED_TERMS = ENERGY_TERMS[1:]
"""The terms whose weighted sum is ``total``."""


def energy_weights(cfg: OptimizeConfig) -> dict[str, float]:
    """The weight of each term in ``cfg`` (dist, pen, spen, joints, cross)."""
    return {k: float(getattr(cfg, f"weight_{k}")) for k in WEIGHTED_TERMS}


def _energies_row(energies: Energies) -> dict[str, float]:
    return {k: float(torch.as_tensor(getattr(energies, k)).reshape(-1)[0]) for k in ENERGY_TERMS}


def _fingerprint(values: np.ndarray) -> str:
    return hashlib.sha1(np.round(np.asarray(values, dtype=np.float64), 4).tobytes()).hexdigest()[:10]


@dataclass
class Prediction:
    """The planner's stage outputs for the current pose and latent, as the view draws them."""

    contact: np.ndarray
    """(M,) predicted contact field ĉ in [0, 1] on the basis points."""
    index: np.ndarray
    """(K,) basis indices of the selected contacts (valid ones only)."""
    points: np.ndarray
    """(K, 3) selected contact points in the palm frame [m]."""
    links: np.ndarray
    """(K,) link label of each selected contact."""
    latency: float
    """Seconds for encode + decode + selection + link mapping."""
    grasp_type: str | None
    """The grasp type the planner was asked for (None: the mixture of all types)."""
    encoding: ObjectEncoding = field(repr=False)
    """The planner's encoding of the object at the palm pose, for the next stages."""
    proposal: Proposal = field(repr=False)
    """The planner's proposal (contacts, selection, links), for the next stages."""
    force_closure: bool | None = None
    """Force-closure verdict (None: not checked for this prediction)."""
    margin: float | None = None
    """Force-closure margin of the verdict."""
    tries: int = 0
    """Latent samples drawn for the verdict (0: not checked)."""

    @property
    def digest(self) -> str:
        """A short fingerprint of ĉ (changes when the prediction does)."""
        return _fingerprint(self.contact)


@dataclass
class PhysicsRun:
    """A finished physics test."""

    result: PhysicsResult
    """Its result (``wall_time``: the simulation alone; recorded, so its ``trajectory`` is set)."""
    protocol: PhysicsProtocol
    """The protocol it ran under."""
    decomposition: ConvexDecomposition
    """The object's convex decomposition (its method and parts)."""
    preparation_seconds: float
    """Time to get the object's collision shape and compile the scene: the convex decomposition
    is shipped for the demo objects, computed the first time another object is tested and read
    from the disk cache after that; the scene is compiled once per object and protocol."""
    seconds: float
    """The whole test: preparation and simulation."""

    @property
    def trajectory(self) -> Trajectory:
        """The simulated run, for the replay."""
        trajectory = self.result.trajectory
        assert trajectory is not None, "the physics test is run with record=True"
        return trajectory

    @property
    def slip_index(self) -> int | None:
        """The first sample of the replay at which the object had moved past the protocol's
        threshold during a push (None: it held)."""
        t = self.trajectory
        over = (t.phase >= 0) & (t.displacement > self.protocol.max_displacement)
        return int(np.argmax(over)) if over.any() else None


@dataclass
class Optimisation:
    """A finished joint optimisation."""

    q: np.ndarray
    """(D,) final joint values."""
    T_object_palm: np.ndarray
    """(4, 4) final palm pose."""
    energies: dict[str, float]
    """Final energy terms (total, dist, pen, spen, joints, cross), the terms unweighted."""
    weights: dict[str, float]
    """The optimiser's weight of each term (dist, pen, spen, joints, cross): ``total`` is their
    weighted sum (see :attr:`weighted`)."""
    history: dict[str, np.ndarray]
    """Energy terms per step (step index under ``"step"``)."""
    penetration: float
    """Deepest penetration of the final (closed) hand [m], 0 when none: the planner's
    ``Realisation.max_penetration``, both ways between the links and the object."""
    contact_distance: float
    """Mean distance from each selected contact to the nearest handprint point of its link [m]."""
    steps: int
    """Optimiser steps taken."""
    seconds: float
    """Wall time of the optimisation."""
    prediction: Prediction = field(repr=False)
    """The contacts it went for."""
    result: Realisation = field(repr=False)
    """The planner's realisation (the optimiser's result and the closed hand)."""
    physics: PhysicsRun | None = None
    """The physics test, once run."""
    best_step: int = 0
    """The optimiser's step whose iterate was kept (0: the start)."""

    @property
    def weighted(self) -> dict[str, float]:
        """Each term times its weight (dist, pen, spen, joints, cross); they sum to ``energies["total"]``."""
        return {k: self.weights[k] * self.energies[k] for k in WEIGHTED_TERMS}


class PlanningSession:
    """The planner's stages for one tab and one gripper, on ``objects``'s object at ``hand``'s palm
    pose. Without a planner (no trained weights) every stage raises :class:`WorkbenchError` with
    :attr:`planner_message`.

    The object's preparation (``GraspPlanner.prepare``) is shared with the other tabs through
    ``resources``, on behalf of ``user`` (the tab's session); ``generator`` draws the latents."""

    def __init__(
        self,
        resources: Resources,
        hand: HandPose,
        objects: ObjectSource,
        user: object,
        generator: torch.Generator,
    ) -> None:
        self.resources = resources
        self.hand = hand
        self.objects = objects
        self.user = user
        self.generator = generator
        planner, message = resources.planner(hand.gripper.name)
        self.planner: GraspPlanner | None = planner
        """The gripper's planner (None without trained weights)."""
        self.planner_message = message
        """Why there is no planner ("" when there is one)."""
        self.prediction: Prediction | None = None
        """The latest contact prediction."""
        self.optimisation: Optimisation | None = None
        """The latest optimised grasp (None once the palm or the object moved)."""
        self.grasp_type: str | None = None
        """The grasp type every planning call asks for (one of :attr:`grasp_types`; None: the
        mixture of all types). Set it with :meth:`set_grasp_type`."""
        self._latent: tuple[torch.Tensor, torch.Tensor] | None = None
        """The latent of the current prediction, kept while the palm moves: z (1, ψ) and the type
        its field was decoded for (1,) (`ContactPrediction.grasp_type`, drawn in the mixture)."""
        self._object_state: ObjectState | None = None
        self.object_changed()

    @property
    def has_planner(self) -> bool:
        return self.planner is not None

    @property
    def grasp_types(self) -> list[str]:
        """The grasp types the planner offers (``GraspPlanner.grasp_types``; none without one)."""
        return [] if self.planner is None else list(self.planner.grasp_types)

    def set_grasp_type(self, name: str | None) -> Prediction:
        """Ask every later planning call for grasp type ``name`` (None: the mixture of all types)
        and return the planner's proposal for it at the palm pose (:meth:`resample_latent`): the
        contacts, their links and the closing all follow the type, and the grasp optimised for
        another type is gone.

        The planner decides what it can plan: a type it refuses (an unknown name, a CVAE trained
        without grasp types) raises :class:`WorkbenchError` with its message, and the session keeps
        the type, prediction and grasp it had."""
        self._need_planner()
        kept = (self.grasp_type, self._latent, self.prediction, self.optimisation)
        self.grasp_type, self._latent, self.optimisation = name, None, None
        try:
            return self.resample_latent()
        except GoagError as exc:
            self.grasp_type, self._latent, self.prediction, self.optimisation = kept
            raise WorkbenchError(f"the planner cannot plan grasp type '{name}': {exc}") from exc

    def type_mask(self) -> np.ndarray | None:
        """(N,) bool over the handprint: the admissible points of the chosen grasp type in the
        planner's taxonomy, the one that decides its links and closing (not the Taxonomy tab's
        unsaved edits); None when no type is chosen or the planner has no taxonomy."""
        if self.grasp_type is None or self.planner is None or self.planner.taxonomy is None:
            return None
        return self.planner.taxonomy.type_mask(self.grasp_type).cpu().numpy()

    @property
    def object_state(self) -> ObjectState | None:
        """The shared planner state of the object shown (None without a planner or once closed)."""
        return self._object_state

    def object_changed(self) -> None:
        """Another object is shown: use its shared state, forget the results of the last one."""
        self._object_state = self.resources.object_state(self.hand.gripper.name, self.objects.obj, self.user)
        self.prediction = None
        self.optimisation = None
        self._latent = None

    def pose_changed(self, new_latent: bool = False) -> None:
        """The palm moved: the optimised grasp is gone; with ``new_latent`` (a sampled pose) the
        next prediction is the planner's proposal there."""
        self.optimisation = None
        if new_latent:
            self._latent = None

    def close(self) -> None:
        """The tab closed: let go of the per-object planner state it used."""
        self.resources.release(self.user)
        self._object_state = None

    def _need_planner(self) -> tuple[GraspPlanner, PreparedObject]:
        """The planner and the object shown, prepared for it."""
        if self._object_state is None:
            raise WorkbenchError(self.planner_message)
        return self._object_state.planner, self.resources.prepared(self._object_state)

    def _encode(self, planner: GraspPlanner, prepared: PreparedObject) -> ObjectEncoding:
        """The object at the palm pose, asked for the chosen grasp type: the encoding carries it to
        every later stage (contacts, links, optimiser, closing)."""
        T = torch.as_tensor(self.hand.T_object_palm, dtype=torch.float32)[None]
        return planner.encode(prepared, T, self.grasp_type)

    # Stages 1-4: the proposal -------------------------------------------------------------------

    def predict(self) -> Prediction:
        """Encode the object at the palm pose and decode the contact field with the current latent;
        then select contacts and map them to links.

        Without a latent to keep (a new tab, gripper, object or sampled palm pose) this is the
        planner's proposal, :meth:`resample_latent`: a single raw latent, unchecked, is not what
        the planner would ever use (on the Allegro hand and the mug the first one selects 8 points,
        all of them labelled ``base_link``, which fails the force-closure test)."""
        if self._latent is None:
            return self.resample_latent()
        planner, prepared = self._need_planner()
        start = time.perf_counter()
        with torch.no_grad():
            enc = self._encode(planner, prepared)
            z, mixture_type = self._latent
            proposal = planner.draw(prepared, enc, self.generator, z=z, mixture_type=mixture_type)
        self._latent = (proposal.prediction.z, proposal.prediction.grasp_type)
        self.prediction = self._prediction(enc, proposal, time.perf_counter() - start)
        return self.prediction

    def _prediction(self, enc: ObjectEncoding, proposal: Proposal, latency: float) -> Prediction:
        sel = proposal.selection
        valid = sel.valid[0].cpu().numpy().astype(bool)
        return Prediction(
            contact=proposal.prediction.contact[0].detach().cpu().numpy(),
            index=sel.index[0].cpu().numpy()[valid],
            points=sel.points[0].detach().cpu().numpy()[valid],
            links=proposal.links[0].cpu().numpy()[valid],
            latency=latency,
            grasp_type=self.grasp_type,
            encoding=enc,
            proposal=proposal,
        )

    def check_force_closure(self) -> Prediction:
        """Force-closure verdict of the current prediction (one try)."""
        planner, prepared = self._need_planner()
        prediction = self.prediction or self.predict()
        proposal = prediction.proposal
        check = planner.check_force_closure(
            prepared, prediction.encoding, proposal.selection, proposal.links, exact_margins=True
        )
        prediction.force_closure = bool(check.passed[0])
        prediction.margin = float(check.margin[0])
        prediction.tries = max(prediction.tries, 1)
        return prediction

    def resample_latent(self) -> Prediction:
        """New latents until the contacts pass the force-closure test (the planner's ``propose``:
        at most ``max_tries`` samples); the verdict records the tries."""
        planner, prepared = self._need_planner()
        start = time.perf_counter()
        with torch.no_grad():
            enc = self._encode(planner, prepared)
            proposal = planner.propose(prepared, enc, self.generator)
        self._latent = (proposal.prediction.z, proposal.prediction.grasp_type)
        prediction = self._prediction(enc, proposal, time.perf_counter() - start)
        prediction.tries = int(proposal.tries[0])
        if proposal.force_closure is not None:
            # The same verdict with the exact margin: the batch test may report a bound, and this one is shown.
            check = planner.check_force_closure(
                prepared, enc, proposal.selection, proposal.links, exact_margins=True
            )
            prediction.force_closure = bool(check.passed[0])
            prediction.margin = float(check.margin[0])
        self.prediction = prediction
        return prediction

    # Stages 5-6: the grasp ------------------------------------------------------------------------

    def optimise(
        self, callback: Callable[[int, np.ndarray, dict[str, float]], None] | None = None
    ) -> Optimisation:
        """Run the planner's stages after the proposal (``GraspPlanner.realise``: the joint
        optimiser, from the open hand, towards the selected contacts, then closing the hand), and
        show the result on the hand.

        ``callback(step, q (D,), energies)`` sees every iterate (the view throttles its redraws).
        """
        planner, prepared = self._need_planner()
        prediction = self.prediction or self.predict()
        rows: list[dict[str, float]] = []

        def on_step(step: int, q: torch.Tensor, energies: object) -> None:
            assert isinstance(energies, Energies)
            row = _energies_row(energies)
            rows.append(row)
            if callback is not None:
                callback(int(step), q[0].detach().cpu().numpy().astype(np.float64), row)

        start = time.perf_counter()
        realised = planner.realise(prepared, prediction.encoding, prediction.proposal, callback=on_step)
        result = realised.optimisation
        seconds = time.perf_counter() - start
        q = realised.q[0].detach().cpu().numpy().astype(np.float64)
        T = result.T_object_palm[0].detach().cpu().numpy().astype(np.float64)
        history = {k: np.array([r[k] for r in rows]) for k in ENERGY_TERMS}
        history["step"] = np.arange(len(rows), dtype=np.float64)
        self.hand.set_q(q)
        self.hand.T_object_palm = T
        self.optimisation = Optimisation(
            q=q,
            T_object_palm=T,
            energies=_energies_row(result.energies),
            weights=energy_weights(planner.cfg.optimizer),
            history=history,
            penetration=float(realised.max_penetration[0]),
            contact_distance=float(result.contact_distance[0]),
            steps=max(len(rows) - 1, 0),
            seconds=seconds,
            prediction=prediction,
            result=realised,
            best_step=int(result.best_step[0]),
        )
        return self.optimisation

    @property
    def energy_weights(self) -> dict[str, float]:
        """The optimiser's weight of each energy term (the planner's ``OptimizeConfig``)."""
        if self.planner is None:
            raise WorkbenchError(self.planner_message)
        return energy_weights(self.planner.cfg.optimizer)

    @property
    def closes_the_hand(self) -> bool:
        """Whether the planner closes the hand onto the object after the optimiser."""
        return self.planner is not None and self.planner.cfg.closing is not None

    # Physics --------------------------------------------------------------------------------------

    @staticmethod
    def physics_protocols() -> dict[str, PhysicsProtocol]:
        """The physics protocols by name (``goag.eval.sim.PROTOCOLS``)."""
        from goag.eval.sim import PROTOCOLS

        return dict(PROTOCOLS)

    def simulate(
        self, protocol: str = DEFAULT_PROTOCOL, on_phase: Callable[[str], None] | None = None
    ) -> PhysicsRun:
        """Run the physics success test (``goag.eval.sim.GraspSimulator``) on the optimised grasp
        under the named protocol of ``goag.eval.sim.PROTOCOLS``, recording it for the replay.

        Two phases, each announced to ``on_phase`` as it starts: ``"decomposing"``, the object's
        collision shape for the protocol (``goag.eval.sim.object_spec``: its CoACD convex decomposition,
        shipped for the demo objects, else tens of seconds the first time an object is tested, then
        read from the disk cache) and the compiled scene, and ``"simulating"``, the test itself."""
        if self.optimisation is None:
            raise WorkbenchError("optimise a grasp first")
        mesh = self.objects.obj.mesh
        if mesh is None:
            raise WorkbenchError("the physics test needs a mesh; this object is a point cloud")
        from goag.eval.sim import object_spec

        protocols = self.physics_protocols()
        if protocol not in protocols:
            raise WorkbenchError(f"unknown physics protocol '{protocol}' (known: {', '.join(protocols)})")
        chosen = protocols[protocol]
        entry = self._object_state
        if entry is None:
            raise WorkbenchError(self.planner_message)
        start = time.perf_counter()
        if on_phase is not None:
            on_phase("decomposing")
        spec = object_spec(mesh, chosen)
        sim = self.resources.simulator(entry, self.hand.gripper, chosen, spec)
        prepared = time.perf_counter()
        if on_phase is not None:
            on_phase("simulating")
        with entry.simulator_lock:
            result = sim.simulate(
                self.optimisation.T_object_palm,
                self.optimisation.q,
                record=True,
                closing_joints=self._closing_joints(chosen),
            )
        run = PhysicsRun(
            result=result,
            protocol=chosen,
            decomposition=spec.decomposition,
            preparation_seconds=prepared - start,
            seconds=time.perf_counter() - start,
        )
        self.optimisation.physics = run
        return run

    def _closing_joints(self, protocol: PhysicsProtocol) -> np.ndarray | None:
        """(D,) bool, the joints the optimised grasp's type closes, for a protocol that closes only
        those (``close_type_only``, the ``-type`` protocols); None (every joint may close) for any
        other protocol or a grasp planned as the mixture, as in ``goag benchmark``."""
        assert self.optimisation is not None
        name = self.optimisation.prediction.grasp_type
        if (
            not protocol.close_type_only
            or name is None
            or self.planner is None
            or self.planner.taxonomy is None
        ):
            return None
        return self.planner.taxonomy.closing_joints(name).cpu().numpy()

    def replay_q(self, index: int) -> np.ndarray:
        """(D,) the hand's joint values at sample ``index`` of the last physics test's replay
        (a joint the simulation does not move keeps its optimised value)."""
        if self.optimisation is None or self.optimisation.physics is None:
            raise WorkbenchError("run a physics test first")
        t = self.optimisation.physics.trajectory
        values = dict(zip(t.joint_names, t.joint_values[index].tolist(), strict=True))
        return np.array(
            [values.get(n, q) for n, q in zip(self.hand.joint_names, self.optimisation.q, strict=True)]
        )

    # Export -------------------------------------------------------------------------------------

    def grasps(self) -> Grasps:
        """The optimised grasp as goag ``Grasps`` (one grasp)."""
        if self.optimisation is None:
            raise WorkbenchError("optimise a grasp first")
        opt = self.optimisation
        planner, _ = self._need_planner()
        return planner.grasps(
            self.objects.obj.name,
            opt.prediction.proposal,
            opt.result,
            {"optimize": opt.seconds},
            opt.prediction.grasp_type,
        )

    def export_grasp(self) -> dict[str, bytes]:
        """The optimised grasp as files (name → bytes), written by ``Grasps.save`` (NPZ + JSON)."""
        grasps = self.grasps()
        with tempfile.TemporaryDirectory(prefix="goag-export-") as folder:
            grasps.save(Path(folder) / f"{self.hand.gripper.name}_{self.objects.obj.name}_grasp")
            return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir()) if p.is_file()}
