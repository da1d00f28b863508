"""The Predict and Optimise tabs: the predicted contacts, the optimisation with its live energy
plots, force closure, the physics test with its replay, and export."""

from __future__ import annotations

import threading
import time

import numpy as np
import viser
import viser.uplot

from goag.eval.sim.protocol import AXIS_DIRECTIONS, DIRECTION_LABELS

from . import colors
from .gripper_panel import GripperPanel
from .planning_session import (
    DEFAULT_PROTOCOL,
    ENERGY_TERMS,
    WEIGHTED_TERMS,
    Optimisation,
    PhysicsRun,
    PlanningSession,
)
from .scene_view import SceneView
from .state import WorkbenchError
from .tab import Tab, message_of, palm_warning

_ENERGY_COLOURS = ("#222222", "#d62728", "#1f77b4", "#cc5500", "#238c23", "#7b3fa0")
_PLOT_LABELS = ("E", "λd·E_dist", "λp·E_pen", "λs·E_spen", "λj·E_j", "λx·E_cross")

ANY_GRASP_TYPE: str = "any (mixture)"
"""The grasp type dropdown's entry that asks for no type: the planner's mixture of all types."""

REPLAY_SPEEDS = ("1×", "0.5×", "0.25×")
"""Replay speeds (simulated seconds per second): real time, and slower to watch a slip."""
_TERM_NAMES = {
    "dist": "E_dist, contact distance [m²]",
    "pen": "E_pen, penetration [m]",
    "spen": "E_spen, self-penetration [m²]",
    "joints": "E_j, joint limits",
    "cross": "E_cross, crossed fingers [m]",
}


def _direction_label(direction: tuple[float, float, float]) -> str:
    return (
        DIRECTION_LABELS[AXIS_DIRECTIONS.index(direction)] if direction in AXIS_DIRECTIONS else str(direction)
    )


def phase_label(run: PhysicsRun, phase: int) -> str:
    """What the scene does during a replay phase (-1: settling or closing, k: the k-th push)."""
    if phase < 0:
        return "the hand closes" if run.protocol.closes else "the grasp settles"
    return f"push {_direction_label(run.protocol.directions[phase])}"


def physics_table(run: PhysicsRun) -> str:
    """The physics test's readout: each quantity once, named by what it measures."""
    r, p = run.result, run.protocol
    verdict = "holds" if r.success else "slips"
    strict = "passes" if r.strict_success else "fails"
    parts = len(run.decomposition)
    full = p.settle_time + len(p.directions) * p.force_time
    stopped = "" if r.simulated_time >= full - 1e-6 else " (stopped early: the object had slipped)"
    if not r.stable:
        stopped = " (the simulation diverged)"
    if r.error is not None:
        verdict, stopped = "could not be tested", f" (stopped by a simulator error: {r.error})"
    moved = f"{1000 * r.max_displacement:.1f} mm" if np.isfinite(r.max_displacement) else "diverged"
    when = "once the hand has closed" if p.closes else "after settling"
    return "\n".join(
        [
            f"**Physics ({r.protocol})**: the grasp **{verdict}** (strict: {strict})",
            "",
            "| quantity | value |",
            "| :-- | --: |",
            f"| object moved during the pushes (most) | {moved} (fails above {1000 * p.max_displacement:g} mm) |",
            f"| hand into the collision shape at t = 0 | {1000 * r.initial_penetration:.1f} mm "
            f"(strict: ≤ {1000 * p.strict_penetration:g} mm) |",
            f"| hand–object contacts {when} | {r.contacts} |",
            f"| simulated time | {r.simulated_time:.2f} s of {full:g} s{stopped} |",
            f"| wall time | {run.seconds:.2f} s: collision shape {run.preparation_seconds:.2f} s "
            f"({run.decomposition.method}, {parts} part{'s' if parts != 1 else ''}), "
            f"simulation {r.wall_time:.2f} s |",
        ]
    )


def energy_table(result: Optimisation) -> str:
    """The final energy as a Markdown table: each term, its weight and the weighted term, the
    weighted terms summing to E."""
    rows = [
        f"| {_TERM_NAMES[k]} | {result.energies[k]:.4g} | × {result.weights[k]:g} | {result.weighted[k]:.4g} |"
        for k in WEIGHTED_TERMS
    ]
    return "\n".join(
        [
            "| term | value | weight | weighted |",
            "| :-- | --: | --: | --: |",
            *rows,
            f"| **E** (sum of the weighted terms) | | | **{result.energies['total']:.4g}** |",
        ]
    )


def _legend_key(rgb: np.ndarray | tuple[int, int, int], label: str, diamond: bool = False) -> str:
    """A swatch of ``rgb`` (a diamond, as the contact markers, or a dot, as the handprint's points)
    and its label, for the legend's HTML."""
    shape = "transform:rotate(45deg)" if diamond else "border-radius:50%"
    return (
        '<span style="white-space:nowrap;margin-right:0.7em;font-size:0.85em">'
        '<span style="display:inline-block;width:0.7em;height:0.7em;margin:0 0.35em 0 0.1em;'
        f'{shape};background:{colors.hex_color(rgb)}"></span>{label}</span>'
    )


def _legend(keys: list[str]) -> str:
    """Legend keys as one HTML block, inset as the panel's markdown is (viser's HTML element has no
    padding of its own); empty without keys."""
    return f'<div style="padding:0 0.75em">{" ".join(keys)}</div>' if keys else ""


class PlanningPanel:
    """The Predict and Optimise tabs (built in ``predict_tab`` and ``optimise_tab``): they run the
    session's :class:`~workbench.planning_session.PlanningSession` and show its results; an
    optimised grasp is shown on the hand and the sliders (``gripper``)."""

    def __init__(
        self,
        tab: Tab,
        scene: SceneView,
        gripper: GripperPanel,
        predict_tab: viser.GuiTabHandle,
        optimise_tab: viser.GuiTabHandle,
    ) -> None:
        self.tab = tab
        self.scene = scene
        self.gripper = gripper
        self.live_frames = 0
        """Optimiser steps drawn live during the last optimisation."""
        self.drag_latency: float | None = None
        """Seconds from the end of the last palm drag to its contact field being sent."""
        self._last_live = 0.0
        self._last_plot = 0.0
        with predict_tab:
            self._build_predict_tab()
        with optimise_tab:
            self._build_optimise_tab()
        scene.on_replay_stopped(self._rewind_replay)

    @property
    def _planning(self) -> PlanningSession:
        return self.tab.session.planning

    def _build_predict_tab(self) -> None:
        gui, tab, scene, options = self.tab.gui, self.tab, self.scene, self.scene.options
        self.planner_md = gui.add_markdown("")
        self.grasp_type_dd = gui.add_dropdown(
            "Grasp type to plan", (ANY_GRASP_TYPE,), initial_value=ANY_GRASP_TYPE
        )
        self.grasp_type_md = gui.add_markdown("")
        self.grasp_type_key = gui.add_html("")
        self.live = gui.add_checkbox("Live prediction", True)
        self.show_field = gui.add_checkbox("Show contact field ĉ", options.show_field)
        self.field_threshold = gui.add_slider("Show ĉ above", 0.0, 1.0, 0.05, options.field_threshold)
        tab.button("Resample z", scene.outside_taxonomy(self.resample_z), needs="planner")
        tab.button("Check force closure", scene.outside_taxonomy(self._check_force_closure), needs="planner")
        self.prediction_md = gui.add_markdown("")
        self.legend = gui.add_html("")
        scene.bind_option(self.show_field, "show_field", scene.draw_prediction)
        scene.bind_option(self.field_threshold, "field_threshold", scene.draw_prediction, float)

        @self.grasp_type_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                choice = self.grasp_type_dd.value
                tab.submit(scene.outside_taxonomy(lambda: self.choose_grasp_type(choice)), "grasp type")

    def _build_optimise_tab(self) -> None:
        gui, tab, scene = self.tab.gui, self.tab, self.scene
        tab.button("Optimise", scene.outside_taxonomy(self.optimise), needs="planner")
        with gui.add_folder("Energy per step (each term on its own scale)"):
            self.energy_plots = [
                gui.add_uplot(
                    data=(np.zeros(1), np.zeros(1)),
                    series=(
                        viser.uplot.Series(label="step"),
                        viser.uplot.Series(label=label, stroke=colour, width=2),
                    ),
                    title=label,
                    scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                    legend=viser.uplot.Legend(show=False),
                    aspect=3.2,
                )
                for label, colour in zip(_PLOT_LABELS, _ENERGY_COLOURS, strict=True)
            ]
            self.energy_md = gui.add_markdown("")
        self.optimise_md = gui.add_markdown("")
        protocols = PlanningSession.physics_protocols()
        self.protocol_dd = gui.add_dropdown(
            "Physics protocol", tuple(protocols), initial_value=DEFAULT_PROTOCOL
        )
        with gui.add_folder("About the protocol", expand_by_default=False):
            self.protocol_md = gui.add_markdown(protocols[DEFAULT_PROTOCOL].describe())
        tab.button("Physics test", scene.outside_taxonomy(self.simulate), needs="optimised")
        self.physics_bar = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.physics_md = gui.add_markdown("")
        self.physics_result_md = gui.add_markdown("")
        self.replay_folder = gui.add_folder("Replay of the physics test", visible=False)
        with self.replay_folder:
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.replay_speed = gui.add_dropdown("Speed", REPLAY_SPEEDS, initial_value=REPLAY_SPEEDS[0])
            self.replay_slider: viser.GuiSliderHandle[float] | None = None
            self.replay_md = gui.add_markdown("")
            self.replay_back = gui.add_button("Back to the grasp")

        @self.protocol_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            self.protocol_md.content = PlanningSession.physics_protocols()[self.protocol_dd.value].describe()

        @self.play_button.on_click
        def _(event: viser.GuiEvent) -> None:
            if self.scene.replay_playing:
                self.scene.pause_replay()
            else:
                self._play_replay()

        @self.replay_back.on_click
        def _(event: viser.GuiEvent) -> None:
            self.scene.stop_replay()

        tab.button("Export grasp", scene.outside_taxonomy(self._export), needs="optimised")

    def show_planner(self) -> None:
        """Whether the gripper has a planner (and why not), and the grasp types it offers."""
        planning = self._planning
        if planning.has_planner:
            self.planner_md.content = f"Planner for **{self.tab.session.gripper_name}** loaded."
        else:
            self.planner_md.content = planning.planner_message
            self.optimise_md.content = planning.planner_message
        self.show_grasp_type()
        self.tab.sync_buttons()

    def show_grasp_type(self, refused: str = "") -> None:
        """The dropdown at the session's grasp type, among the planner's; what the type admits;
        ``refused``: why the planner refused the type last chosen."""
        planning = self._planning
        name = planning.grasp_type
        with self.tab.client.atomic():
            self.grasp_type_dd.options = (ANY_GRASP_TYPE, *planning.grasp_types)
            self.grasp_type_dd.value = ANY_GRASP_TYPE if name is None else name
            self.grasp_type_dd.disabled = not planning.grasp_types
            lines = [f"⚠️ {refused}"] if refused else []
            taxonomy = planning.planner.taxonomy if planning.planner is not None else None
            if name is None and planning.has_planner:
                lines.append(
                    "Contacts of any grasp type (the mixture); every link may take one and every finger closes."
                )
            elif taxonomy is not None:
                links = np.asarray(self.tab.session.gripper.link_names)[
                    taxonomy.admitted_links(name).cpu().numpy()
                ]
                joints = taxonomy.closing_joints(name).cpu().numpy()
                lines.append(
                    f"**{name}**: {taxonomy.grasp_types[name].description}\n\n"
                    f"Contacts only on its links ({', '.join(links)}); closing moves {int(joints.sum())} "
                    f"of {len(joints)} joints, the other fingers keep out of the way."
                )
            self.grasp_type_md.content = "\n\n".join(lines)
            self.grasp_type_key.content = _legend(
                []
                if planning.type_mask() is None
                else [
                    '<span style="font-size:0.85em;margin-right:0.2em">Handprint:</span>',
                    _legend_key(colors.ADMISSIBLE, f"{name}'s admissible regions"),
                    _legend_key(colors.NON_CONTACT, "the rest"),
                ]
            )

    def choose_grasp_type(self, choice: str) -> None:
        """Plan the dropdown's grasp type from now on: its proposal at the palm pose, its regions
        on the handprint. A type the planner refuses leaves the previous one, with the reason."""
        name = None if choice == ANY_GRASP_TYPE else choice
        self.scene.stop_replay()
        try:
            p = self._planning.set_grasp_type(name)
        except WorkbenchError as exc:
            self.show_grasp_type(refused=message_of(exc))
            self.tab.status(f"**grasp type {choice} refused:** {message_of(exc)}", error=True)
            return
        self.clear_results()
        with self.tab.client.atomic():
            self.show_grasp_type()
            self.scene.draw_handprint()
            self.scene.draw_prediction()
            self.show_prediction()
        self.scene.frame_camera()
        self.tab.sync_buttons()
        verdict = "passes" if p.force_closure else "fails"
        self.tab.status(
            f"grasp type **{choice}**: {len(p.index)} contacts, force closure {verdict} after "
            f"{p.tries} tr{'y' if p.tries == 1 else 'ies'}"
        )

    def show_prediction(self, drag_latency: float | None = None) -> None:
        """The prediction's readout and the legend of its links' colours (with the latency of the
        palm drag that led to it, when one did)."""
        if drag_latency is not None:
            self.drag_latency = drag_latency
        planning = self._planning
        p = planning.prediction
        if p is None:
            self.prediction_md.content = "No prediction." if planning.has_planner else ""
            self.legend.content = ""
            return
        if p.force_closure is None:
            fc = "force closure: not checked"
        else:
            verdict = "**passes**" if p.force_closure else "**fails**"
            fc = f"force closure {verdict} (margin {p.margin:.3g}) after {p.tries} tr{'y' if p.tries == 1 else 'ies'}"
        drag = (
            f" · last drag → field {1000 * self.drag_latency:.0f} ms" if self.drag_latency is not None else ""
        )
        kind = "any grasp type" if p.grasp_type is None else f"grasp type **{p.grasp_type}**"
        self.prediction_md.content = (
            f"Prediction `{p.digest}` ({kind}): {len(p.index)} contacts, max ĉ {p.contact.max():.2f}\n\n"
            f"{fc}\n\nencode + decode {1000 * p.latency:.0f} ms{drag}"
        )
        names = self.tab.session.gripper.link_names
        palette = colors.link_colors(len(names))
        used = sorted(set(int(i) for i in p.links))
        # A diamond swatch in the marker's own colour, then the link's name in the panel's text colour.
        self.legend.content = _legend([_legend_key(palette[i], names[i], diamond=True) for i in used])

    def predict_live(self) -> None:
        """Predict at the current pose with the current latent, and show it (with a planner)."""
        if not self._planning.has_planner:
            return
        self._planning.predict()
        self.scene.draw_prediction()
        self.show_prediction()

    def resample_z(self) -> None:
        p = self._planning.resample_latent()
        self.scene.draw_prediction()
        self.show_prediction()
        self.scene.frame_camera()
        verdict = "passes" if p.force_closure else "fails"
        self.tab.status(
            f"new latent: force closure {verdict} after {p.tries} tr{'y' if p.tries == 1 else 'ies'}"
        )

    def _check_force_closure(self) -> None:
        p = self._planning.check_force_closure()
        self.scene.draw_prediction()
        self.show_prediction()
        verdict = "passes" if p.force_closure else "fails"
        self.tab.status(f"force closure of prediction `{p.digest}` {verdict} (margin {p.margin:.3g})")

    def optimise(self) -> None:
        """Run the optimiser, the hand drawn live, then show the final grasp and its energies."""
        tab, scene, planning = self.tab, self.scene, self._planning
        self.clear_results()
        self.live_frames = 0
        self._last_live = self._last_plot = 0.0
        rows: list[dict[str, float]] = []
        self.optimise_md.content = "optimising…"
        depth = tab.session.hand.palm_penetration()
        if depth > 0:
            tab.status(f"optimising although {palm_warning(depth)}", error=True)

        def on_step(step: int, q: np.ndarray, energies: dict[str, float]) -> None:
            rows.append(energies)
            now = time.perf_counter()
            if now - self._last_live >= tab.config.live_interval:
                self._last_live = now
                self.live_frames += 1
                scene.pose_links(q)
                self.optimise_md.content = f"step {step}: E = {energies['total']:.4g}"
            if now - self._last_plot >= tab.config.plot_interval:
                self._last_plot = now
                self._plot(rows)

        result = planning.optimise(on_step)
        self._plot(rows)
        self.gripper.show_q()
        scene.place_palm()
        scene.style_hand()
        scene.frame_camera()
        rate = result.steps / result.seconds if result.seconds > 0 else float("nan")
        kept = "the start" if result.best_step == 0 else f"step {result.best_step}"
        kind = result.prediction.grasp_type
        closed = ""
        if planning.closes_the_hand:
            closed = (
                "; then the hand closed onto the object"
                if kind is None
                else f"; then the fingers of grasp type **{kind}** closed onto the object"
            )
        self.optimise_md.content = (
            f"**Final grasp** after {result.steps} steps ({result.seconds:.1f} s, {rate:.0f} steps/s, "
            f"{self.live_frames} shown live); lowest energy at {kept}{closed}\n\n"
            f"{energy_table(result)}\n\n"
            f"hand into the object mesh: {1000 * result.penetration:.1f} mm (deepest penetration of "
            f"the final grasp, links into the object or object into a link) · contact distance "
            f"{1000 * result.contact_distance:.1f} mm (optimiser's Q*)"
        )
        tab.sync_buttons()
        depth = tab.session.hand.palm_penetration()
        if depth > 0:
            tab.status(f"optimisation done, but {palm_warning(depth)}", error=True)
        else:
            tab.status("optimisation done: final grasp shown")

    def _plot(self, rows: list[dict[str, float]]) -> None:
        """E and each weighted term per step, each in its own plot and on its own linear scale (a
        term that stays 0 is a flat line, not hidden under the others), and their last values."""
        if not rows:
            return
        weights = {"total": 1.0, **self._planning.energy_weights}
        steps = np.arange(len(rows), dtype=np.float64)
        last = []
        with self.tab.client.atomic():
            for plot, label, k in zip(self.energy_plots, _PLOT_LABELS, ENERGY_TERMS, strict=True):
                values = weights[k] * np.array([r[k] for r in rows])
                plot.data = (steps, values)
                last.append(f"{label} = {values[-1]:.4g}")
            self.energy_md.content = f"step {len(rows) - 1}: " + " · ".join(last)

    def clear_results(self) -> None:
        """Forget the readouts of a grasp that is gone (a new object, gripper or palm pose)."""
        self.scene.stop_replay()
        with self.tab.client.atomic():
            for plot in self.energy_plots:
                plot.data = (np.zeros(1), np.zeros(1))
            self.energy_md.content = ""
            self.optimise_md.content = ""
            self.physics_result_md.content = ""
            self.replay_folder.visible = False
            self.scene.style_hand()

    def simulate(self) -> None:
        """Run the physics test, with its progress, then show its readout and the replay controls."""
        self.scene.stop_replay()
        self.physics_result_md.content = ""
        name = self.protocol_dd.value
        protocol = PlanningSession.physics_protocols()[name]
        start = time.perf_counter()
        phase = ["starting", start]
        done = threading.Event()

        def on_phase(what: str) -> None:
            phase[:] = [what, time.perf_counter()]

        def progress(text: str) -> None:
            self.physics_md.content = text  # beside the button: the status line may be scrolled away
            self.tab.status(text)

        def show_progress() -> None:
            """Every half second until the test ends: what it is doing and for how long."""
            while not done.wait(0.5):
                now = time.perf_counter()
                if phase[0] == "decomposing":
                    limit = protocol.coacd_timeout
                    self.physics_bar.value = min(99.0, 100.0 * (now - phase[1]) / limit)
                    progress(
                        f"physics test ({name}): decomposing the object into convex parts with CoACD, "
                        f"{now - phase[1]:.0f} s so far (the first physics test of an object only: "
                        f"cached on disk after; at most {limit:.0f} s, then its convex hull is used)"
                    )
                elif phase[0] == "simulating":
                    self.physics_bar.visible = False
                    progress(
                        f"physics test ({name}): simulating the grasp in MuJoCo, {now - start:.0f} s in all"
                    )

        progress(f"physics test ({name}) starting…")
        self.physics_bar.value, self.physics_bar.visible = 0.0, True
        ticker = threading.Thread(target=show_progress, name="physics-progress", daemon=True)
        ticker.start()
        try:
            run = self._planning.simulate(name, on_phase)
        finally:
            done.set()
            ticker.join()
            self.physics_bar.visible = False
            self.physics_md.content = ""
        r = run.result
        self.physics_result_md.content = physics_table(run)
        if r.error is not None:
            self.tab.status(f"**Physics test ({r.protocol}):** the simulator stopped: {r.error}", error=True)
            return
        verdict = "holds" if r.success else "slips"
        self._show_replay_controls(run)
        self.tab.status(
            f"physics test ({r.protocol}) done in {run.seconds:.1f} s: the grasp {verdict}; "
            "**Play** replays it"
        )

    # Replay -------------------------------------------------------------------------------------

    def _show_replay_controls(self, run: PhysicsRun) -> None:
        """A timeline of the run: marks where each phase starts, and where the object slipped."""
        t = run.trajectory
        end = float(t.time[-1])
        slip = run.slip_index
        starts = [int(i) for i in np.flatnonzero(np.diff(t.phase, prepend=-2))]
        marks: list[tuple[float, str]] = [
            (
                float(t.time[i]),
                "settle" if t.phase[i] < 0 else _direction_label(run.protocol.directions[t.phase[i]]),
            )
            for i in starts
        ]
        if slip is not None:
            t_slip = float(t.time[slip])
            marks = [m for m in marks if abs(m[0] - t_slip) > 0.35 * max(end, 1.0) / 8] + [(t_slip, "slip")]
        with self.tab.client.atomic():
            if self.replay_slider is not None:
                self.replay_slider.remove()
            with self.replay_folder:
                self.replay_slider = slider = self.tab.gui.add_slider(
                    "Time [s]",
                    0.0,
                    max(end, run.protocol.check_interval),
                    run.protocol.check_interval,
                    0.0,
                    marks=tuple(marks),
                    order=0.5 * (self.replay_speed.order + self.replay_md.order),
                )
            self.replay_folder.visible = True
            self.play_button.label, self.play_button.icon = "Play", viser.Icon.PLAYER_PLAY
        self.replay_md.content = self._replay_text(run, 0)

        @slider.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.scene.pause_replay()
                self._show_replay_time(float(slider.value))

    def _replay_text(self, run: PhysicsRun, index: int) -> str:
        t = run.trajectory
        text = (
            f"t = {t.time[index]:.2f} s · {phase_label(run, int(t.phase[index]))} · "
            f"object moved {1000 * t.displacement[index]:.1f} mm"
        )
        slip = run.slip_index
        if slip is not None:
            mark = "⚠️ **slipped**" if index >= slip else "slips"
            text += (
                f"\n\n{mark} at t = {t.time[slip]:.2f} s, during the {phase_label(run, int(t.phase[slip]))} "
                f"(moved {1000 * t.displacement[slip]:.1f} mm > {1000 * run.protocol.max_displacement:g} mm)"
            )
        else:
            text += "\n\nthe object held through every push"
        return text

    def _show_replay_time(self, seconds: float) -> int:
        """Show the replay sample nearest ``seconds``; returns its index."""
        opt = self._planning.optimisation
        run = opt.physics if opt is not None else None
        if run is None:
            return 0
        t = run.trajectory
        index = int(np.clip(np.searchsorted(t.time, seconds - 1e-9), 0, len(t.time) - 1))
        with self.scene.replay_lock:
            if self.tab.closed:
                return index
            self.scene.show_replay_sample(index)
            self.replay_md.content = self._replay_text(run, index)
        return index

    def _play_replay(self) -> None:
        opt = self._planning.optimisation
        run = opt.physics if opt is not None else None
        slider = self.replay_slider
        if run is None or slider is None:
            return
        t = run.trajectory
        end = float(t.time[-1])
        start = float(slider.value)
        if start >= end - 1e-9:
            start = 0.0
        speed = float(str(self.replay_speed.value).rstrip("×"))
        self.play_button.label, self.play_button.icon = "Pause", viser.Icon.PLAYER_PAUSE

        def show(seconds: float) -> None:
            index = self._show_replay_time(seconds)
            slider.value = float(t.time[index])

        def done() -> None:
            self.play_button.label, self.play_button.icon = "Play", viser.Icon.PLAYER_PLAY

        self.scene.play_replay(start, end, speed, show, done)

    def _rewind_replay(self) -> None:
        """After the replay stopped: its timeline back at the start."""
        if self.replay_slider is not None:
            self.replay_slider.value = 0.0

    def _export(self) -> None:
        files = self._planning.export_grasp()
        for name, content in files.items():
            self.tab.client.send_file_download(name, content, save_immediately=True)
        self.tab.status("exported " + ", ".join(f"`{n}`" for n in files))
