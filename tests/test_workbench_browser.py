"""The workbench in a real browser (Playwright + the system Chromium, headless, SwiftShader WebGL).

One app and one browser page for the whole module (a second page for the multi-tab and grasp
type tests); the app runs in-process on a free port with a copy of the Allegro folder (taxonomy
edits are saved there) and an untrained planner (the prediction panels work, their output means
nothing), untyped as the shipped CVAEs still are, and the tiny hand with a typed one.
Screenshots of the main views go to ``tests/artifacts/``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from goag.hand.gripper import GRIPPERS_ROOT
from goag.hand.taxonomy import Taxonomy

if TYPE_CHECKING:
    from playwright.sync_api import BrowserContext, Page

    from workbench import ClientView, Workbench

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
GRIPPER = "allegro"
VIEWPORT = {"width": 1120, "height": 720}
PANEL_WIDTH = 420
"""The control panel floats over the right of the canvas; pixel statistics leave it out."""

playwright_sync = pytest.importorskip("playwright.sync_api")
if not CHROMIUM.is_file():
    pytest.skip(f"no Chromium at {CHROMIUM}", allow_module_level=True)
pytest.importorskip("goag.plan.planner")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition: Callable[[], object], timeout: float = 60.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.1)


@dataclass
class App:
    workbench: Workbench
    page: Page
    context: BrowserContext
    root: Path
    client_id: int | None = None
    """The tab ``page`` shows (None: the first one)."""

    @property
    def view(self) -> ClientView:
        return self.workbench.views[min(self.workbench.views) if self.client_id is None else self.client_id]

    def idle(self, timeout: float = 90.0) -> None:
        for view in list(self.workbench.views.values()):
            assert view.worker.wait_idle(timeout), "the session worker did not finish"

    def tab(self, name: str) -> None:
        self.page.get_by_role("tab", name=name).click()

    def button(self, name: str) -> None:
        self.page.get_by_role("button", name=name, exact=True).click()

    def choose(self, label: str, option: str) -> None:
        self.page.get_by_label(label, exact=True).click()
        self.page.get_by_role("option", name=option, exact=True).click()

    def text_input(self, label: str):
        # viser's text inputs carry a label whose ``for`` is not the input's id: find it by its row.
        return self.page.locator("label", has_text=label).locator("xpath=ancestor::div[2]//input").first

    def pixel(self, world: np.ndarray) -> np.ndarray:
        """Page pixel coordinates of world points (N, 3) in this view's camera."""
        return self.project(world)[0]

    def project(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Page pixel coordinates (N, 2) and depths (N,) [m] of world points (N, 3) in this view's
        camera (the canvas fills the page; the camera reports its drawing buffer's size, which
        viser scales down while frames are slow)."""
        from workbench.picking import CameraView, project_to_screen

        cam = self.view.client.camera
        uv, depth = project_to_screen(
            np.atleast_2d(world), CameraView(np.array(cam.wxyz), np.array(cam.position), cam.fov, cam.aspect)
        )
        return uv * [VIEWPORT["width"], VIEWPORT["height"]], depth

    def panel_left(self) -> float:
        """Page x of the control panel's left edge."""
        box = self.page.locator("[role=tablist]").first.bounding_box()
        assert box is not None
        return float(box["x"])

    def framed(self, name: str) -> np.ndarray:
        """Wait until the browser shows the camera the workbench framed, check that the hand, the
        object (outside the Taxonomy view) and the contacts lie in front of the camera, inside the
        canvas and left of the panel, and return the screenshot ``name``."""
        view = self.view
        self.idle()

        def arrived() -> bool:
            pose, cam = view.scene.framed_pose, view.client.camera
            return pose is not None and bool(
                np.allclose(cam.position, pose.position, atol=1e-4)
                and np.allclose(cam.look_at, pose.look_at, atol=1e-4)
            )

        wait_until(arrived, what=f"the framed camera after {name}")
        s = view.session
        parts = {"hand": s.hand.hand_surface_in_world(view.scene.shown_q())}
        if not view.scene.taxonomy_view:
            parts["object"] = s.obj.points
        if view.scene.contacts_world is not None:
            parts["contacts"] = view.scene.contacts_world
        right = self.panel_left()
        for what, points in parts.items():
            px, depth = self.project(points)
            assert (depth > 0).all(), f"{name}: part of the {what} is behind the camera"
            lo, hi = px.min(axis=0), px.max(axis=0)
            inside = lo[0] >= 0 and hi[0] <= right and lo[1] >= 0 and hi[1] <= VIEWPORT["height"]
            assert inside, f"{name}: the {what} spans x {lo[0]:.0f}..{hi[0]:.0f}, y {lo[1]:.0f}..{hi[1]:.0f}"
        return self.screenshot(name)

    def screenshot(self, name: str) -> np.ndarray:
        """Save ``tests/artifacts/<name>.png`` and return the canvas part as an RGB array."""
        from PIL import Image

        ARTIFACTS.mkdir(exist_ok=True)
        time.sleep(1.5)  # let SwiftShader draw the last scene update
        path = ARTIFACTS / f"{name}.png"
        self.page.screenshot(path=str(path))
        image = np.asarray(Image.open(path).convert("RGB"))
        return image[:, : image.shape[1] - PANEL_WIDTH]


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory, add_tiny_hand) -> Iterator[App]:
    from goag.models.cvae import CVAEConfig
    from goag.models.links_mapper import LinksMapperConfig
    from goag.plan.object_field import ObjectFieldConfig
    from goag.plan.optimize import OptimizeConfig
    from goag.plan.planner import PlannerConfig
    from workbench import Workbench, WorkbenchConfig
    from workbench.untrained import untrained_planner_loader

    root = tmp_path_factory.mktemp("grippers")
    shutil.copytree(
        GRIPPERS_ROOT / GRIPPER, root / GRIPPER, ignore=shutil.ignore_patterns("weights", "cache")
    )
    add_tiny_hand(root)
    planner = PlannerConfig(
        max_tries=4,
        optimizer=OptimizeConfig(iterations=40),
        object_field=ObjectFieldConfig(fine_spacing=0.008, coarse_spacing=0.04, max_points=512),
    )
    untyped = untrained_planner_loader(
        cvae=CVAEConfig(latent_dim=16, hidden_dim=64), links_mapper=LinksMapperConfig(), planner=planner
    )
    typed = untrained_planner_loader(
        cvae=CVAEConfig(latent_dim=8, hidden_dim=32),
        links_mapper=LinksMapperConfig(),
        planner=planner,
        typed=True,
    )
    workbench = Workbench(
        WorkbenchConfig(gripper=GRIPPER, object="mug", port=_free_port(), grippers_root=root),
        planner_loader=lambda gripper: typed(gripper) if gripper.name == "tiny_hand" else untyped(gripper),
    )
    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport=VIEWPORT)
        page = context.new_page()
        page.set_default_timeout(180_000)
        try:
            page.goto(workbench.url)
            page.get_by_role("tab", name="Taxonomy").wait_for(timeout=240_000)
            wait_until(lambda: workbench.views, what="the tab's session")
            app = App(workbench, page, context, root)
            app.idle()
            page.get_by_text("ready", exact=True).wait_for()
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():
                close.first.click()  # the "software WebGL" notice
            # The untrained decoder gives ĉ ≈ 0.5 everywhere: show only its top, or it hides the scene.
            app.view.planning.field_threshold.value = 0.62
            app.view.worker.submit(app.view.scene.draw_prediction, busy=False).result(timeout=30)
            yield app
        finally:
            context.close()  # before stopping the server, or the stop hangs
            browser.close()
            workbench.stop()


def test_page_shows_the_hand_and_the_object(app: App) -> None:
    canvas = app.screenshot("workbench_main")
    assert canvas.std() > 15, "the 3D view looks blank"
    assert len(np.unique(canvas.reshape(-1, 3), axis=0)) > 300, "too few colours: no shaded meshes"
    # Hand and mug both drawn: the pixels around their projections are not the background.
    session = app.view.session
    background = canvas[5, canvas.shape[1] // 2].astype(int)
    for world in (np.zeros(3), session.hand.T_object_palm[:3, 3]):
        x, y = app.pixel(world)[0].astype(int)
        patch = canvas[y - 12 : y + 12, x - 12 : x + 12].astype(int)
        assert np.abs(patch - background).sum(-1).mean() > 30
    assert "no trained weights" not in app.page.content()


def test_each_action_frames_the_hand_and_the_object(app: App) -> None:
    """Issue 28: after switching to the banana it hid behind the palm, after "Sample palm pose" the
    fingertips ran under the panel, and "Face the palm" put the mug between camera and hand."""
    view = app.view
    app.framed("framed_01_start")
    app.tab("Object")
    app.choose("Object", "banana")
    app.page.get_by_text("object banana loaded", exact=False).wait_for()
    app.framed("framed_02_banana")
    for k in range(2):
        seed = view.session.pose_seed
        app.button("Sample palm pose")
        app.page.get_by_text(f"palm pose {seed + 1} sampled", exact=False).wait_for()
        app.framed(f"framed_03_sampled_pose_{k}")
    app.tab("Predict")
    before = view.session.planning.prediction.digest
    app.button("Resample z")
    wait_until(lambda: view.session.planning.prediction.digest != before, what="a new prediction")
    app.framed("framed_04_resampled")
    app.tab("Taxonomy")
    app.button("Face the palm")
    app.page.get_by_text("camera on the grasping side", exact=False).wait_for()
    assert view.scene.taxonomy_view and not view.scene.object_handle.visible, "the object hides the palm"
    np.testing.assert_allclose(
        [h.position for h in view.scene.link_handles],
        view.session.hand.link_poses(view.session.hand.open_q)[:, :3, 3],
    )
    assert view.scene.field_pc is None or not view.scene.field_pc.visible
    app.framed("framed_05_face_the_palm")
    app.tab("Object")
    app.choose("Object", "mug")
    app.page.get_by_text("object mug loaded", exact=False).wait_for()
    assert not view.scene.taxonomy_view and view.scene.object_handle.visible
    app.framed("framed_06_mug_again")
    # "Frame the view" off: the camera stays where the user left it.
    view.auto_frame.value = False
    pose = view.scene.framed_pose
    seed = view.session.pose_seed
    app.button("Sample palm pose")
    app.page.get_by_text(f"palm pose {seed + 1} sampled", exact=False).wait_for()
    app.idle()
    assert view.scene.framed_pose is pose
    view.auto_frame.value = True


def test_resample_z_changes_the_prediction(app: App) -> None:
    app.tab("Predict")
    before = app.view.session.planning.prediction.digest
    app.page.get_by_text(f"Prediction {before}").wait_for()
    app.button("Resample z")
    wait_until(lambda: app.view.session.planning.prediction.digest != before, what="a new prediction")
    app.idle()
    after = app.view.session.planning.prediction
    app.page.get_by_text(f"Prediction {after.digest}").wait_for()
    tries = "try" if after.tries == 1 else "tries"
    app.page.get_by_text(f"after {after.tries} {tries}").first.wait_for()
    app.screenshot("workbench_prediction")


def test_dragging_the_palm_updates_the_contact_field(app: App) -> None:
    view = app.view
    T = view.session.hand.T_object_palm.copy()
    digest = view.session.planning.prediction.digest
    latencies = len(view.objects.pose_latencies)
    start, end = app.pixel(np.stack([T[:3, 3], T[:3, 3] + 0.06 * T[:3, 0]]))
    app.page.mouse.move(*end)
    app.page.mouse.down()
    app.page.mouse.move(end[0] + 50, end[1] + 20, steps=10)
    app.page.mouse.up()
    wait_until(lambda: len(view.objects.pose_latencies) > latencies, what="the field update after the drag")
    app.idle()
    assert not np.allclose(view.session.hand.T_object_palm, T), "the drag did not move the palm"
    assert view.session.planning.prediction.digest != digest
    app.page.get_by_text("palm moved", exact=False).first.wait_for()
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "workbench_latency.json").write_text(
        json.dumps({"drag_end_to_field_ms": [1000 * t for t in view.objects.pose_latencies]}, indent=2)
    )


def test_optimise_closes_the_hand_and_shows_the_final_grasp(app: App) -> None:
    app.tab("Optimise")
    app.button("Optimise")
    app.page.get_by_text("Final grasp", exact=True).wait_for(timeout=180_000)
    app.idle()
    view = app.view
    result = view.session.planning.optimisation
    assert result is not None and result.steps == 40
    assert view.planning.live_frames >= 2, "the optimisation was not shown step by step"
    app.page.get_by_text("penetration", exact=False).first.wait_for()
    np.testing.assert_allclose(view.session.hand.q, result.q)
    # The readout's table: each term, its weight and the weighted term; the weighted terms add up
    # to E as the page shows them (4 significant digits each).
    table = app.page.locator("table", has_text="sum of the weighted terms").first
    rows = [r.split("\t") for r in table.locator("tbody tr").all_inner_texts()]
    terms = {r[0].split(",")[0].strip(): [c.strip() for c in r[1:]] for r in rows}
    assert set(terms) == {"E_dist", "E_pen", "E_spen", "E_j", "E_cross", "E (sum of the weighted terms)"}
    total = float(terms.pop("E (sum of the weighted terms)")[-1])
    weights = dict(
        zip(
            ("E_dist", "E_pen", "E_spen", "E_j", "E_cross"),
            view.session.planning.energy_weights.values(),
            strict=True,
        )
    )
    for name, (value, weight, weighted) in terms.items():
        assert float(weight.lstrip("× ")) == pytest.approx(weights[name])
        assert float(weighted) == pytest.approx(float(value) * weights[name], rel=2e-3, abs=1e-12)
    assert sum(float(c[-1]) for c in terms.values()) == pytest.approx(total, rel=1e-3, abs=1e-9)
    assert total == pytest.approx(result.energies["total"], rel=1e-3)
    app.screenshot("workbench_optimised")
    with app.page.expect_download() as download:
        app.button("Export grasp")
    assert download.value.suggested_filename.startswith("allegro_mug_grasp.")


def test_the_physics_test_replays_in_the_scene(app: App) -> None:
    """Issue 28: physics was a verdict, not a view; the first test of an object spent 12.6 s in
    CoACD; goag-mj-close reported "0 contacts … simulation 0.0 s"."""
    from goag.eval.sim.decomposition import SHIPPED_DIR

    view = app.view
    app.tab("Optimise")
    assert view.session.planning.optimisation is not None
    app.framed("replay_00_final_grasp")
    palm = view.scene.link_handles[view.session.gripper.link_index(view.session.gripper.palm_link)]
    assert palm.opacity is not None and palm.opacity < 0.5, "the palm box hides the fingers"
    # goag-mj-close opens the hand and closes it again, so the replay moves the scene even when the
    # object holds still (under goag-mj-v1 a grasp that holds shows no motion to look for).
    view.planning.protocol_dd.value = "goag-mj-close"
    app.button("Physics test")
    app.page.get_by_text("Physics (goag-mj-close)", exact=False).wait_for()
    app.idle()
    run = view.session.planning.optimisation.physics
    assert (SHIPPED_DIR / f"{run.decomposition.key}.npz").is_file(), "the mug's shipped decomposition"
    (ARTIFACTS / "workbench_physics.json").write_text(
        json.dumps({"first_physics_test_s": run.seconds, "collision_shape_s": run.preparation_seconds})
    )
    r = run.result
    app.page.get_by_text(f"{r.simulated_time:.2f} s of ", exact=False).first.wait_for()
    app.page.get_by_text("hand into the collision shape at t = 0", exact=False).first.wait_for()
    app.page.get_by_text("hand into the object mesh", exact=False).first.wait_for()
    readouts = view.planning.optimise_md.content + view.planning.physics_result_md.content
    assert "initial penetration" not in readouts and "penetration 0" not in readouts
    trajectory = run.trajectory
    assert trajectory.time[-1] == pytest.approx(r.simulated_time)
    if run.slip_index is not None:
        app.page.get_by_text("slips at t = ", exact=False).first.wait_for()
    else:
        app.page.get_by_text("held through every push", exact=False).first.wait_for()
    before = app.screenshot("replay_01_before")
    view.planning.replay_speed.value = "0.25×"  # slow enough for two screenshots of software WebGL
    app.button("Play")
    end = float(trajectory.time[-1])
    wait_until(lambda: view.planning.replay_slider.value >= min(0.5, end / 4), what="the replay to advance")
    first = app.screenshot("replay_02_playing")
    shown = float(view.planning.replay_slider.value)
    assert view.scene.replaying and shown < end, "the replay ran to its end before the first look"
    wait_until(lambda: not view.scene.replay_playing, what="the end", timeout=60)
    assert view.planning.replay_slider.value == pytest.approx(end)
    last = app.screenshot("replay_03_end")
    assert np.abs(first.astype(int) - before.astype(int)).sum(-1).mean() > 0.5, "the replay shows nothing"
    assert np.abs(last.astype(int) - first.astype(int)).sum(-1).mean() > 0.5, "the replay did not move"
    app.page.get_by_text(f"t = {end:.2f} s", exact=False).first.wait_for()
    if run.slip_index is not None:
        app.page.get_by_text("slipped at t = ", exact=False).first.wait_for()
    app.button("Back to the grasp")

    def grasp_again() -> bool:
        # The flag drops before the scene is posed (the prediction's drawing reads it), so the
        # handles are waited for too: under load the posing can lag the flag.
        links = np.array([h.position for h in view.scene.link_handles])
        at_grasp = np.allclose(links, view.session.hand.link_poses()[:, :3, 3], atol=1e-6)
        return not view.scene.replaying and at_grasp and np.allclose(view.scene.object_handle.position, 0.0)

    wait_until(grasp_again, what="the grasp again, object and links")

    # Every protocol reports its contacts and its simulated time.
    app.choose("Physics protocol", "goag-mj-close")
    app.button("Physics test")
    app.page.get_by_text("Physics (goag-mj-close)", exact=False).wait_for()
    app.idle()
    r = view.session.planning.optimisation.physics.result
    assert r.protocol == "goag-mj-close" and r.simulated_time > 0
    app.page.get_by_text(f"{r.simulated_time:.2f} s of ", exact=False).first.wait_for()
    app.page.get_by_text("contacts once the hand has closed", exact=False).first.wait_for()
    app.choose("Physics protocol", "goag-mj-v1")


def test_a_new_object_clears_the_grasp_readouts(app: App) -> None:
    """Issue 28: after switching objects, the Optimise tab still showed the previous energy plot."""
    view = app.view
    assert view.session.planning.optimisation is not None
    assert all(len(plot.data[0]) > 2 for plot in view.planning.energy_plots)
    app.page.get_by_text("Final grasp", exact=True).wait_for()
    app.tab("Object")
    app.choose("Object", "box")
    app.page.get_by_text("object box loaded", exact=False).wait_for()
    app.idle()
    assert all(len(plot.data[0]) <= 1 for plot in view.planning.energy_plots)
    assert (
        view.planning.energy_md.content
        == view.planning.optimise_md.content
        == view.planning.physics_result_md.content
        == ""
    )
    assert not view.planning.replay_folder.visible
    app.tab("Optimise")
    content = app.page.content()
    assert "Final grasp" not in content and "Physics (" not in content and "step 40:" not in content
    app.screenshot("workbench_optimise_after_object_switch")
    app.tab("Object")
    app.choose("Object", "mug")
    app.page.get_by_text("object mug loaded", exact=False).wait_for()
    app.idle()


def test_sample_pose_and_open_hand_update_the_status(app: App) -> None:
    view = app.view
    view.worker.submit(lambda: view.tab.status("an earlier message"), busy=False).result(timeout=30)
    app.tab("Object")
    seed = view.session.pose_seed
    app.button("Sample palm pose")
    app.page.get_by_text(f"palm pose {seed + 1} sampled", exact=False).wait_for()
    app.idle()
    assert "an earlier message" not in view.tab.status_md.content
    app.tab("Gripper")
    app.button("Open hand")
    app.page.get_by_text("hand opened", exact=False).wait_for()
    app.idle()
    np.testing.assert_allclose(view.session.hand.q, view.session.gripper.open_q.numpy(), atol=1e-6)


def test_a_new_object_starts_from_the_open_hand(app: App) -> None:
    view = app.view
    lo, hi = view.session.hand.limits

    def close_the_hand() -> None:
        view.session.hand.set_q(lo + 0.6 * (hi - lo))
        view.gripper.show_q()

    view.worker.submit(close_the_hand, busy=False).result(timeout=30)
    open_q = view.session.gripper.open_q.numpy()
    assert not np.allclose(view.session.hand.q, open_q)
    app.tab("Object")
    app.choose("Object", "box")
    app.page.get_by_text("object box loaded; the hand is open", exact=False).wait_for()
    app.idle()
    np.testing.assert_allclose(view.session.hand.q, open_q, atol=1e-6)
    np.testing.assert_allclose([s.value for s in view.gripper.joint_sliders], open_q, atol=1e-6)
    np.testing.assert_allclose(
        [h.position for h in view.scene.link_handles],
        view.session.hand.link_poses(open_q)[:, :3, 3],
        atol=1e-6,
    )
    app.screenshot("workbench_new_object_open_hand")
    app.choose("Object", "mug")
    app.page.get_by_text("object mug loaded", exact=False).wait_for()
    app.idle()


def test_leaving_the_taxonomy_tab_restores_the_hand_colours(app: App) -> None:
    from workbench import colors

    view = app.view
    s = view.session
    link_colours = colors.labels_to_colors(s.hand.link_labels, len(s.gripper.link_names))
    np.testing.assert_array_equal(view.scene.handprint_pc.colors, link_colours)
    app.tab("Taxonomy")
    other = next(t for t in s.editor.taxonomy.grasp_type_names if t != s.editor.grasp_type)
    app.choose("Grasp type", other)
    wait_until(lambda: s.editor.grasp_type == other, what="the grasp type")
    app.idle()
    np.testing.assert_array_equal(
        view.scene.handprint_pc.colors,
        colors.taxonomy_colors(
            s.editor.type_mask(), s.editor.region_mask(), s.editor.examples, s.editor.selection
        ),
    )
    app.tab("Object")
    seed = s.pose_seed
    app.button("Sample palm pose")
    app.page.get_by_text(f"palm pose {seed + 1} sampled", exact=False).wait_for()
    app.idle()
    np.testing.assert_array_equal(view.scene.handprint_pc.colors, link_colours)
    assert view.gripper.colouring.value == "link"
    app.screenshot("workbench_after_taxonomy_tab")


def test_taxonomy_edit_is_saved_to_disk_and_reloads(app: App) -> None:
    view = app.view
    path = app.root / GRIPPER / "taxonomy.json"
    original = path.read_text()
    app.tab("Taxonomy")
    app.choose("Grasp type", "f34")
    wait_until(lambda: view.session.editor.grasp_type == "f34", what="the grasp type")
    # Look at the grasping side (earlier tests dragged the palm around), and wait until the
    # browser reports that camera back: the rectangle is projected with it on both sides.
    app.button("Face the palm")
    app.framed("workbench_taxonomy_face_the_palm")
    app.choose("Pick points", "rectangle")
    # The status line is sent after the pick callback is registered: once the page shows it,
    # the browser knows that a drag selects instead of orbiting.
    app.page.get_by_text("drag a rectangle", exact=False).wait_for()
    app.idle()
    for _attempt in range(3):
        # Centre the box on a handprint point that faces the camera (only those are picked), the
        # one drawn nearest the middle of the handprint: the middle itself can fall in a gap
        # between the fingers of the optimised hand.
        points, normals = view.session.hand.handprint_in_world(view.scene.shown_q())
        pixels = app.pixel(points)
        facing = np.einsum("ij,ij->i", normals, np.asarray(view.client.camera.position) - points) > 0
        assert facing.any(), "no handprint point faces the camera"
        middle = np.median(pixels, axis=0)
        centre = pixels[facing][np.argmin(np.linalg.norm(pixels[facing] - middle, axis=1))]
        assert 0 < centre[0] < VIEWPORT["width"] - PANEL_WIDTH and 0 < centre[1] < VIEWPORT["height"]
        app.page.mouse.move(*(centre - 35))
        app.page.mouse.down()
        app.page.mouse.move(*(centre + 35), steps=8)
        app.page.mouse.up()
        try:
            wait_until(lambda: view.session.editor.selection.any(), timeout=15, what="picked points")
            break
        except AssertionError:
            # The status line in this screenshot tells the two failures apart: "0 points added" (the
            # drag arrived and the box held no facing point) or the picking prompt (the browser was
            # still orbiting). Choose the mode again before the next try.
            app.screenshot(f"workbench_taxonomy_pick_retry_{_attempt}")
            app.choose("Pick points", "off")
            app.choose("Pick points", "rectangle")
            app.idle()
            time.sleep(1.0)
    wait_until(lambda: view.session.editor.selection.any(), timeout=15, what="picked points")
    app.idle()
    picked = np.flatnonzero(view.session.editor.selection)
    app.page.get_by_text(f"{len(picked)} points selected").wait_for()
    app.choose("Pick points", "off")
    app.screenshot("workbench_taxonomy_selection")

    # Add them to a region that does not hold them all yet (the edit must change the taxonomy).
    s = view.session
    target = next(
        r
        for r in s.editor.taxonomy.region_names("f34")
        if not s.editor.taxonomy.region_mask("f34", r)[picked].all()
    )
    if target != s.editor.region:
        app.choose("Region", target)
        wait_until(lambda: s.editor.region == target, what="the region")
        app.idle()
    app.button("Add selection to region")
    wait_until(lambda: view.session.editor.dirty, what="the edit")
    app.button("Save taxonomy")
    app.page.get_by_text("taxonomy saved").wait_for()
    assert (path.parent / "taxonomy.json.bak").read_text() == original
    saved = Taxonomy.load(path, view.session.gripper)
    assert saved == view.session.editor.taxonomy
    assert saved.region_mask("f34", view.session.editor.region)[picked].all()

    # An invalid edit is refused with the reason and changes nothing.
    app.text_input("Type name").fill("c1")
    wait_until(lambda: view.taxonomy.type_name_text.value == "c1", what="the typed name")
    app.button("Rename grasp type")
    app.page.get_by_text("edit refused").wait_for()
    app.page.get_by_text("a grasp type 'c1' exists").wait_for()
    assert Taxonomy.load(path, view.session.gripper) == view.session.editor.taxonomy
    app.screenshot("workbench_taxonomy")

    # The file changes on disk (another tab or an editor): the save is refused with the reason
    # until the user overwrites on purpose.
    changed = path.read_text() + "\n"
    path.write_text(changed)
    app.button("Save taxonomy")
    app.page.get_by_text("changed on disk since this tab read it", exact=False).first.wait_for()
    app.idle()
    assert path.read_text() == changed
    app.button("Overwrite taxonomy file")
    app.page.get_by_text("taxonomy overwritten", exact=False).wait_for()
    app.idle()
    assert (path.parent / "taxonomy.json.bak").read_text() == changed
    assert not view.taxonomy.overwrite_button.visible


def test_invalid_upload_shows_an_error_and_the_app_keeps_working(app: App, tmp_path: Path) -> None:
    view = app.view
    app.tab("Object")
    bad = tmp_path / "broken.obj"
    bad.write_bytes(b"this is not a mesh \x00\xff\xfe")
    before = view.session.obj
    with app.page.expect_file_chooser() as chooser:
        app.page.get_by_role("button", name="Upload mesh or point cloud", exact=False).click()
    chooser.value.set_files(str(bad))
    app.page.get_by_text("upload refused").wait_for()
    app.page.get_by_text("broken.obj", exact=False).first.wait_for()
    app.idle()
    assert view.session.obj is before
    T = view.session.hand.T_object_palm.copy()
    app.button("Sample palm pose")
    wait_until(lambda: not np.allclose(view.session.hand.T_object_palm, T), what="a new palm pose")
    app.idle()
    assert view.session.planning.prediction is not None
    app.screenshot("workbench_upload_error")


def test_the_object_dropdown_shows_the_uploaded_object(app: App, tmp_path: Path) -> None:
    import trimesh

    view = app.view
    app.tab("Object")
    box = tmp_path / "my_box.stl"
    trimesh.creation.box((0.05, 0.04, 0.03)).export(box)
    with app.page.expect_file_chooser() as chooser:
        app.page.get_by_role("button", name="Upload mesh or point cloud", exact=False).click()
    chooser.value.set_files(str(box))
    app.page.get_by_text("uploaded object my_box.stl loaded", exact=False).wait_for()
    app.idle()
    dropdown = app.page.get_by_label("Object", exact=True)
    wait_until(lambda: dropdown.input_value() == "uploaded: my_box.stl", what="the dropdown's entry")
    assert view.session.objects.showing_upload
    app.screenshot("workbench_uploaded_object")
    app.choose("Object", "mug")
    wait_until(lambda: dropdown.input_value() == "mug", what="the demo object's entry")
    app.idle()
    assert view.session.objects.label == "mug" and not view.session.objects.showing_upload
    # The upload stays in the list and can be chosen again.
    app.choose("Object", "uploaded: my_box.stl")
    wait_until(lambda: view.session.objects.showing_upload, what="the uploaded object again")
    app.idle()
    app.choose("Object", "mug")
    wait_until(lambda: view.session.objects.label == "mug", what="the mug again")
    app.idle()


def test_two_tabs_do_not_share_state(app: App) -> None:
    first = app.view
    first_selection = first.session.editor.selection.copy()
    second_page = app.context.new_page()
    second_page.set_default_timeout(120_000)
    try:
        second_page.goto(app.workbench.url)
        wait_until(lambda: len(app.workbench.views) == 2, timeout=120, what="the second tab's session")
        second = app.workbench.views[max(app.workbench.views)]
        assert second.session is not first.session and second.client is not first.client
        second_page.get_by_role("tab", name="Predict").wait_for()
        assert second.worker.wait_idle(120)
        # The tabs work on different objects side by side, each with its own object state.
        second.tab.submit(lambda: second.objects.load_object("box"), "loading box")
        assert second.worker.wait_idle(120)
        assert second.session.planning.object_state is not first.session.planning.object_state
        app.page.bring_to_front()
        before_first, before_second = (
            first.session.planning.prediction.digest,
            second.session.planning.prediction.digest,
        )
        # Both tabs resample at once: the first by a click, the second through its own session
        # (two pages drawing WebGL in software leave Playwright too few frames to click in both).
        app.tab("Predict")
        second.tab.submit(second.planning.resample_z, "Resample z")
        app.button("Resample z")
        wait_until(
            lambda: first.session.planning.prediction.digest != before_first,
            what="the first tab's prediction",
        )
        wait_until(
            lambda: second.session.planning.prediction.digest != before_second,
            what="the second tab's prediction",
        )
        app.idle(120)
        mine, theirs = first.session.planning.prediction.digest, second.session.planning.prediction.digest
        assert mine != theirs
        app.page.get_by_text(f"Prediction {mine}").wait_for()
        assert theirs not in app.page.content()
        np.testing.assert_array_equal(first.session.editor.selection, first_selection)
        assert second.session.editor.taxonomy == Taxonomy.for_gripper(second.session.gripper)
        assert second.session.editor.grasp_type == second.session.editor.taxonomy.grasp_type_names[0]
    finally:
        second_page.close()
    wait_until(lambda: len(app.workbench.views) == 1, what="the closed tab's session to end")
    # The closed tab let go of its object: no per-object state is held for it any more.
    resources = first.session.resources
    assert second.session.planning.object_state is None
    assert all(second.session not in entry.users for entry in resources.object_states())
    assert first.session in first.session.planning.object_state.users


def test_a_chosen_grasp_type_is_planned_and_its_regions_shown(app: App) -> None:
    """Issue 30: the Predict tab's grasp type goes to every planning call of the tab. The Allegro's
    CVAE is untyped here, so the panel shows the planner's refusal; the tiny hand's is typed, so its
    contacts, its highlighted regions and its closing follow the type."""
    from workbench import colors
    from workbench.planning_panel import ANY_GRASP_TYPE

    page = app.context.new_page()
    page.set_default_timeout(120_000)
    try:
        page.goto(app.workbench.url)
        wait_until(lambda: len(app.workbench.views) == 2, timeout=120, what="the second tab's session")
        other = dataclasses.replace(app, page=page, client_id=max(app.workbench.views))
        view = other.view
        page.get_by_role("tab", name="Predict").wait_for()
        other.idle(120)
        page.bring_to_front()
        close = page.locator(".mantine-Notification-closeButton")
        if close.count():
            close.first.click()  # the "software WebGL" notice
        other.tab("Predict")
        dropdown = page.get_by_label("Grasp type to plan", exact=True)
        assert dropdown.input_value() == ANY_GRASP_TYPE

        other.choose("Grasp type to plan", "f34")
        page.get_by_text("trained without grasp types", exact=False).first.wait_for()
        other.idle()
        assert view.session.planning.grasp_type is None
        wait_until(lambda: dropdown.input_value() == ANY_GRASP_TYPE, what="the dropdown back at the mixture")
        assert "trained without grasp types" in view.planning.grasp_type_md.content

        other.tab("Gripper")
        other.choose("Gripper", "tiny_hand")
        page.get_by_text("gripper tiny_hand:", exact=False).wait_for()
        other.idle()
        other.tab("Object")
        other.choose("Object", "small_cube")  # the mug would dwarf the tiny hand
        page.get_by_text("object small_cube loaded", exact=False).wait_for()
        other.idle()
        view.planning.field_threshold.value = 0.62  # the untrained ĉ: its top only, as on the first page
        other.tab("Predict")
        other.choose("Grasp type to plan", "f34")
        wait_until(lambda: view.session.planning.grasp_type == "f34", what="the grasp type")
        other.idle()
        s = view.session
        p = s.planning.prediction
        assert p is not None and p.grasp_type == "f34"
        planner, handprint = s.planning.planner, view.scene.handprint_pc
        assert planner is not None and planner.taxonomy is not None and handprint is not None
        taxonomy = planner.taxonomy
        admitted = taxonomy.admitted_links("f34").cpu().numpy()
        assert len(p.links) > 0 and admitted[p.links].all()
        page.get_by_text(f"Prediction {p.digest} (grasp type f34)").wait_for()
        page.get_by_text("Contacts only on its links", exact=False).wait_for()
        page.get_by_text("f34's admissible regions", exact=False).wait_for()
        np.testing.assert_array_equal(
            handprint.colors,
            colors.taxonomy_colors(taxonomy.type_mask("f34").cpu().numpy(), selected=s.editor.selection),
        )
        other.framed("types")

        other.tab("Optimise")
        other.button("Optimise")
        page.get_by_text("Final grasp", exact=True).wait_for(timeout=180_000)
        other.idle()
        result = s.planning.optimisation
        assert result is not None and result.prediction.grasp_type == "f34"
        page.get_by_text("the fingers of grasp type f34 closed", exact=False).wait_for()
        other.tab("Predict")
        other.framed("types_optimised")
    finally:
        page.close()
    wait_until(lambda: len(app.workbench.views) == 1, what="the closed tab's session to end")


def _rss_mib() -> float:
    """This process's resident memory [MiB] (the workbench runs in it), after a collection."""
    import gc

    gc.collect()
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    pytest.skip("no /proc/self/status")


def test_closed_tabs_give_their_memory_back(app: App) -> None:
    """Issue 28: the server kept 310-340 MiB after all tabs closed (452 MiB before any tab).

    The one-tab level is taken once this tab has done what the others will, on the same objects:
    the process's first optimisation and physics test import and set up what every later one
    reuses, and a demo object, loaded once, stays for every tab with what was computed on it (a
    cache of at most the 14 of them). What a tab holds of its own (its session, the prepared
    objects and physics scenes no other tab uses, its GUI) is what must go."""

    def work(view, name: str) -> None:
        view.tab.submit(lambda: view.objects.load_object(name), f"loading {name}")
        view.tab.submit(view.planning.resample_z, "Resample z")
        view.tab.submit(view.planning.optimise, "Optimise")
        view.tab.submit(view.planning.simulate, "Physics test")
        assert view.worker.wait_idle(180)
        assert (
            view.session.planning.optimisation is not None
            and view.session.planning.optimisation.physics is not None
        )

    first = app.view
    objects = ("banana", "torus", "bottle")
    for name in (*objects, "mug"):
        work(first, name)
    time.sleep(1.0)
    one_tab = _rss_mib()
    pages = []
    try:
        for k, name in enumerate(objects):
            page = app.context.new_page()
            page.set_default_timeout(120_000)
            page.goto(app.workbench.url)
            pages.append(page)
            wait_until(
                lambda k=k: len(app.workbench.views) == 2 + k, timeout=120, what="the new tab's session"
            )
            view = app.workbench.views[max(app.workbench.views)]
            assert view.worker.wait_idle(120)
            work(view, name)
        busy = _rss_mib()
    finally:
        for page in pages:
            page.close()
    wait_until(lambda: len(app.workbench.views) == 1, what="the closed tabs' sessions to end")
    wait_until(
        lambda: not any(t.name == "goag-release" for t in threading.enumerate()), what="the memory given back"
    )
    after = _rss_mib()
    (ARTIFACTS / "workbench_memory.json").write_text(
        json.dumps({"one_tab_mib": one_tab, "four_tabs_mib": busy, "after_close_mib": after}, indent=2)
    )
    assert after - one_tab <= 50, f"one tab {one_tab:.0f} MiB, four {busy:.0f}, closed {after:.0f}"
