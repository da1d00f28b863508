"""The Predict and Optimise tabs: the predicted contacts, the optimisation with its live energy
plot, force closure, the physics test and export."""

from __future__ import annotations

import threading
import time

import numpy as np
import viser
import viser.uplot

from . import colors
from .state import DEFAULT_PROTOCOL, ENERGY_TERMS, WEIGHTED_TERMS, Optimisation, Session
from .view_base import ViewBase, _palm_warning

_ENERGY_COLOURS = ("#222222", "#d62728", "#1f77b4", "#ff7f0e", "#2ca02c")
_PLOT_LABELS = ("E", "λd·dist", "λp·pen", "λs·spen", "λj·joints")
_TERM_NAMES = {
    "dist": "E_dist, contact distance [m²]",
    "pen": "E_pen, penetration [m]",
    "spen": "E_spen, self-penetration [m²]",
    "joints": "E_j, joint limits",
}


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


class PlanningPanel(ViewBase):
    """The Predict and Optimise tabs."""

    def _build_predict_tab(self) -> None:
        gui = self.gui
        self.planner_md = gui.add_markdown("")
        self.live = gui.add_checkbox("Live prediction", True, hint="Recompute ĉ while the palm gizmo moves")
        self.show_field = gui.add_checkbox("Show contact field ĉ", True)
        self.field_threshold = gui.add_slider("Show ĉ above", 0.0, 1.0, 0.05, 0.5)
        self._button("Resample z", self._resample_z, kind="planner")
        self._button("Check force closure", self._check_force_closure, kind="planner")
        self.prediction_md = gui.add_markdown("")
        self.legend = gui.add_html("")
        self._redraw_on(self.show_field, self._draw_prediction)
        self._redraw_on(self.field_threshold, self._draw_prediction)

    def _build_optimise_tab(self) -> None:
        gui = self.gui
        self._button("Optimise", self._optimise, kind="planner")
        empty = np.zeros(1)
        self.plot = gui.add_uplot(
            data=(empty,) * (1 + len(ENERGY_TERMS)),
            series=(
                viser.uplot.Series(label="step"),
                *(
                    viser.uplot.Series(label=label, stroke=colour, width=2)
                    for label, colour in zip(_PLOT_LABELS, _ENERGY_COLOURS, strict=True)
                ),
            ),
            title="log10 of E and its weighted terms per step",
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            aspect=1.4,
        )
        self.optimise_md = gui.add_markdown("")
        protocols = Session.physics_protocols()
        self.protocol_dd = gui.add_dropdown(
            "Physics protocol",
            tuple(protocols),
            initial_value=DEFAULT_PROTOCOL,
            hint="The physics test's constants (goag.eval.sim.PROTOCOLS); see 'About the protocol'",
        )
        with gui.add_folder("About the protocol", expand_by_default=False):
            self.protocol_md = gui.add_markdown(protocols[DEFAULT_PROTOCOL].describe())
        self._button("Physics test", self._simulate, kind="optimised")
        self.physics_bar = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.physics_md = gui.add_markdown("")

        @self.protocol_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            self.protocol_md.content = Session.physics_protocols()[self.protocol_dd.value].describe()

        self._button("Export grasp", self._export, kind="optimised")

    def _show_planner(self) -> None:
        s = self.session
        if s.has_planner:
            self.planner_md.content = f"Planner for **{s.gripper_name}** loaded."
        else:
            self.planner_md.content = s.planner_message
            self.optimise_md.content = s.planner_message
        self._sync_buttons()

    def _show_prediction(self) -> None:
        s = self.session
        p = s.prediction
        if p is None:
            self.prediction_md.content = "No prediction." if s.has_planner else ""
            self.legend.content = ""
            return
        if p.force_closure is None:
            fc = "force closure: not checked"
        else:
            verdict = "**passes**" if p.force_closure else "**fails**"
            fc = f"force closure {verdict} (margin {p.margin:.3g}) after {p.tries} tr{'y' if p.tries == 1 else 'ies'}"
        drag = f" · last drag → field {1000 * self.pose_latencies[-1]:.0f} ms" if self.pose_latencies else ""
        self.prediction_md.content = (
            f"Prediction `{p.digest}`: {len(p.index)} contacts, max ĉ {p.contact.max():.2f}\n\n"
            f"{fc}\n\nencode + decode {1000 * p.latency:.0f} ms{drag}"
        )
        names = self.session.gripper.link_names
        palette = colors.link_colors(len(names))
        used = sorted(set(int(i) for i in p.links))
        self.legend.content = " ".join(
            f'<span style="color:{colors.hex_color(palette[i])};font-size:0.8em">◆ {names[i]}</span>'
            for i in used
        )

    def _predict_live(self) -> None:
        if not self.session.has_planner:
            return
        self.session.predict()
        self._draw_prediction()

    def _resample_z(self) -> None:
        p = self.session.resample_latent()
        self._draw_prediction()
        verdict = "passes" if p.force_closure else "fails"
        self.status(f"new latent: force closure {verdict} after {p.tries} tr{'y' if p.tries == 1 else 'ies'}")

    def _check_force_closure(self) -> None:
        p = self.session.check_force_closure()
        self._draw_prediction()
        verdict = "passes" if p.force_closure else "fails"
        self.status(f"force closure of prediction `{p.digest}` {verdict} (margin {p.margin:.3g})")

    def _optimise(self) -> None:
        self.live_frames = 0
        self._last_live = self._last_plot = 0.0
        rows: list[dict[str, float]] = []
        self.optimise_md.content = "optimising…"
        depth = self.session.palm_penetration()
        if depth > 0:
            self.status(f"optimising although {_palm_warning(depth)}", error=True)

        def on_step(step: int, q: np.ndarray, energies: dict[str, float]) -> None:
            rows.append(energies)
            now = time.perf_counter()
            if now - self._last_live >= self.config.live_interval:
                self._last_live = now
                self.live_frames += 1
                self._pose_links(q)
                self.optimise_md.content = f"step {step}: E = {energies['total']:.4g}"
            if now - self._last_plot >= self.config.plot_interval:
                self._last_plot = now
                self._plot(rows)

        result = self.session.optimise(on_step)
        self._plot(rows)
        self._after_q()
        self._place_palm()
        rate = result.steps / result.seconds if result.seconds > 0 else float("nan")
        kept = "the start" if result.best_step == 0 else f"step {result.best_step}"
        planner = self.session.planner
        closing = planner is not None and planner.cfg.closing is not None
        closed = "; then the hand closed onto the object" if closing else ""
        self.optimise_md.content = (
            f"**Final grasp** after {result.steps} steps ({result.seconds:.1f} s, {rate:.0f} steps/s, "
            f"{self.live_frames} shown live); lowest energy at {kept}{closed}\n\n"
            f"{energy_table(result)}\n\n"
            f"penetration {1000 * result.penetration:.1f} mm (final grasp) · contact distance "
            f"{1000 * result.contact_distance:.1f} mm (optimiser's Q*)"
        )
        self._sync_buttons()
        depth = self.session.palm_penetration()
        if depth > 0:
            self.status(f"optimisation done, but {_palm_warning(depth)}", error=True)
        else:
            self.status("optimisation done: final grasp shown")

    def _plot(self, rows: list[dict[str, float]]) -> None:
        """log10 of E and of each weighted term per step, the parts that sum to E (a zero term sits
        on the floor, -6)."""
        if not rows:
            return
        weights = {"total": 1.0, **self.session.energy_weights}
        steps = np.arange(len(rows), dtype=np.float64)
        columns = [
            np.log10(np.maximum(weights[k] * np.array([r[k] for r in rows]), 1e-6)) for k in ENERGY_TERMS
        ]
        self.plot.data = (steps, *columns)

    def _simulate(self) -> None:
        name = self.protocol_dd.value
        protocol = Session.physics_protocols()[name]
        start = time.perf_counter()
        phase = ["starting", start]
        done = threading.Event()

        def on_phase(what: str) -> None:
            phase[:] = [what, time.perf_counter()]

        def progress(text: str) -> None:
            self.physics_md.content = text  # beside the button: the status line may be scrolled away
            self.status(text)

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
            run = self.session.simulate(name, on_phase)
        finally:
            done.set()
            ticker.join()
            self.physics_bar.visible = False
            self.physics_md.content = ""
        r = run.result
        verdict = "holds" if r.success else "slips"
        strict = "passes" if r.strict_success else "fails"
        parts = len(run.decomposition)
        shape = f"{run.decomposition.method}, {parts} part{'s' if parts != 1 else ''}"
        self.optimise_md.content += (
            f"\n\n**Physics ({r.protocol})**: the grasp {verdict} (strict: {strict}); "
            f"max displacement {1000 * r.max_displacement:.1f} mm, initial penetration "
            f"{1000 * r.initial_penetration:.1f} mm, {r.contacts} contacts; "
            f"**{run.seconds:.1f} s** in all: collision shape {run.preparation_seconds:.1f} s ({shape}), "
            f"simulation {r.wall_time:.1f} s"
        )
        self.status(f"physics test ({r.protocol}) done in {run.seconds:.1f} s: the grasp {verdict}")

    def _export(self) -> None:
        files = self.session.export_grasp()
        for name, content in files.items():
            self.client.send_file_download(name, content, save_immediately=True)
        self.status("exported " + ", ".join(f"`{n}`" for n in files))
