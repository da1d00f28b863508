"""The workbench's state logic (workbench.state, picking, worker, colours), without a browser."""

from __future__ import annotations

import io
import shutil
import threading
from pathlib import Path
from typing import NoReturn

import numpy as np
import pytest
import torch
import trimesh

from goag.errors import GoagError, TaxonomyError
from goag.hand.gripper import GRIPPERS_ROOT, Gripper
from goag.hand.taxonomy import Taxonomy
from workbench import colors
from workbench.picking import CameraView, pick_on_ray, project_to_screen, select_in_rect
from workbench.state import Resources, Session, WorkbenchError, no_weights_message
from workbench.worker import SessionWorker

GRIPPER = "allegro"
OBJECT = "small_cube"


def copy_gripper(name: str, root: Path) -> Path:
    """A copy of a shipped gripper folder without its weights (so edits never touch the repo)."""
    target = root / name
    shutil.copytree(GRIPPERS_ROOT / name, target, ignore=shutil.ignore_patterns("weights", "cache"))
    return target


@pytest.fixture(scope="module")
def grippers_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("grippers")
    copy_gripper(GRIPPER, root)
    return root


@pytest.fixture(scope="module")
def resources(grippers_root: Path) -> Resources:
    """Shared resources without a planner."""
    return Resources(grippers_root, planner_loader=None)


@pytest.fixture
def session(resources: Resources) -> Session:
    return Session(resources, GRIPPER, OBJECT)


def tiny_planner_loader(typed: bool = False, **changes):
    """An untrained planner small enough for tests (tiny networks, coarse object field, few steps),
    with a CVAE conditioned on the taxonomy's grasp types when ``typed``; ``changes`` are further
    ``PlannerConfig`` fields."""
    from goag.models.cvae import CVAEConfig
    from goag.models.links_mapper import LinksMapperConfig
    from goag.plan.object_field import ObjectFieldConfig
    from goag.plan.optimize import OptimizeConfig
    from goag.plan.planner import PlannerConfig
    from workbench.untrained import untrained_planner_loader

    return untrained_planner_loader(
        cvae=CVAEConfig(latent_dim=8, hidden_dim=32),
        links_mapper=LinksMapperConfig(),
        planner=PlannerConfig(
            max_tries=3,
            optimizer=OptimizeConfig(iterations=8),
            object_field=ObjectFieldConfig(fine_spacing=0.01, coarse_spacing=0.05, max_points=256),
            **changes,
        ),
        typed=typed,
    )


# Gripper and planner availability -------------------------------------------------------------


def test_without_weights_the_panel_says_how_to_train(grippers_root: Path) -> None:
    from workbench.state import load_pretrained_planner

    planner, message = Resources(grippers_root, planner_loader=load_pretrained_planner).planner(GRIPPER)
    assert planner is None
    # The planner's own message: which weights are missing, and how to train them.
    assert message.startswith("no trained cvae and links_mapper weights for gripper 'allegro'")
    assert "run `goag train --gripper allegro`" in message
    assert Resources(grippers_root, planner_loader=None).planner(GRIPPER)[1] == no_weights_message(GRIPPER)

    def missing(gripper: Gripper) -> NoReturn:
        raise GoagError("no trained cvae weights")

    _, message = Resources(grippers_root, planner_loader=missing).planner(GRIPPER)
    assert message == "no trained cvae weights"

    def broken(gripper: Gripper) -> NoReturn:
        raise RuntimeError("CUDA error: out of memory")

    _, message = Resources(grippers_root, planner_loader=broken).planner(GRIPPER)
    assert "RuntimeError: CUDA error: out of memory" in message
    assert "no trained" not in message and "goag train" not in message, (
        "another failure is not missing weights"
    )


def test_session_without_planner_refuses_predictions(session: Session) -> None:
    assert not session.planning.has_planner
    with pytest.raises(WorkbenchError, match="no trained weights for allegro"):
        session.planning.predict()
    with pytest.raises(WorkbenchError, match="optimise a grasp first"):
        session.planning.export_grasp()


def test_joint_values_are_clipped_and_the_hand_follows_the_palm(session: Session) -> None:
    lo, hi = session.hand.limits
    session.hand.set_q(hi + 1.0)
    np.testing.assert_allclose(session.hand.q, hi)
    assert session.hand.link_poses().shape == (len(session.gripper.link_names), 4, 4)
    with pytest.raises(WorkbenchError, match="joint values"):
        session.hand.set_q(np.zeros(3))
    points, normals = session.hand.handprint()
    world, world_normals = session.hand.handprint_in_world()
    T = session.hand.T_object_palm
    np.testing.assert_allclose(world, points @ T[:3, :3].T + T[:3, 3], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(world_normals, axis=1), 1.0, atol=1e-4)


def test_sampled_palm_poses_face_the_object(session: Session) -> None:
    palm_normal = session.gripper.palm_normal
    for seed in range(3):
        T = session.sample_palm_pose(seed)
        facing = T[:3, :3] @ palm_normal
        palm_centre = T[:3, :3] @ np.asarray(session.gripper.config.palm_center) + T[:3, 3]
        assert facing @ -palm_centre > 0
    wxyz = np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0])
    session.set_palm_pose(wxyz, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(session.hand.T_object_palm[:3, 3], [0.1, 0.0, 0.0])
    np.testing.assert_allclose(np.linalg.det(session.hand.T_object_palm[:3, :3]), 1.0, atol=1e-9)


# Taxonomy -------------------------------------------------------------------------------------


def _points_of_link_outside_region(session: Session, count: int = 5) -> list[int]:
    outside = np.flatnonzero(~session.editor.region_mask())
    return outside[:count].tolist()


def test_point_edit_undo_save_and_reload(session: Session, grippers_root: Path) -> None:
    path = grippers_root / GRIPPER / "taxonomy.json"
    original_text = path.read_text()
    original = session.editor.taxonomy
    session.editor.select_type("f34")
    picked = _points_of_link_outside_region(session)
    assert session.editor.select_points(picked, "add") == len(picked)
    session.editor.add_selection_to_region()
    assert session.editor.region_mask()[picked].all()
    assert session.editor.dirty and len(session.editor.history) == 1
    assert not session.editor.selection.any()

    session.editor.undo()
    assert session.editor.taxonomy == original and not session.editor.dirty
    with pytest.raises(WorkbenchError, match="nothing to undo"):
        session.editor.undo()

    session.editor.select_points(picked, "replace")
    session.editor.add_selection_to_region()
    saved = session.editor.save()
    assert saved == path
    assert (path.parent / "taxonomy.json.bak").read_text() == original_text
    assert Taxonomy.load(path, session.gripper) == session.editor.taxonomy
    assert not session.editor.dirty

    reopened = Session(session.resources, GRIPPER, OBJECT)
    reopened.editor.select_type("f34")
    reopened.editor.select_region(session.editor.region)
    assert reopened.editor.region_mask()[picked].all()

    # Put the file back for the other tests (saving again keeps the edited one as the backup).
    path.write_text(original_text)


def test_two_tabs_saving_one_taxonomy_lose_no_edit_without_warning(resources: Resources) -> None:
    from workbench.state import TaxonomyChangedOnDisk

    a, b = Session(resources, GRIPPER, OBJECT), Session(resources, GRIPPER, OBJECT)
    path = a.editor.path
    original = path.read_text()
    try:
        for s, count in ((a, 3), (b, 7)):
            s.editor.select_type("f34")
            s.editor.select_points(_points_of_link_outside_region(s, count), "replace")
            s.editor.add_selection_to_region()
        a.editor.save()
        assert b.editor.changed_on_disk and not a.editor.changed_on_disk
        written = path.read_text()
        with pytest.raises(TaxonomyChangedOnDisk, match="changed on disk since this tab read it"):
            b.editor.save()
        assert path.read_text() == written and b.editor.dirty  # nothing written, nothing lost
        # Reload takes the file's version; the tab's own edit stays in undo.
        mine = b.editor.taxonomy
        b.editor.reload()
        assert b.editor.taxonomy == a.editor.taxonomy and not b.editor.changed_on_disk
        b.editor.undo()
        assert b.editor.taxonomy == mine
        # Or overwrite on purpose: the other version becomes the backup.
        path.write_text(written + "\n")  # an editor's change (same taxonomy, other bytes)
        assert b.editor.changed_on_disk
        with pytest.raises(TaxonomyChangedOnDisk):
            b.editor.save()
        b.editor.save(overwrite=True)
        assert Taxonomy.load(path, b.gripper) == mine
        assert (path.parent / "taxonomy.json.bak").read_text() == written + "\n"
        assert a.editor.changed_on_disk and not b.editor.changed_on_disk
    finally:
        path.write_text(original)


def test_invalid_edits_are_refused_and_change_nothing(session: Session) -> None:
    before, undo_steps = session.editor.taxonomy, len(session.editor.history)
    with pytest.raises(TaxonomyError, match="exists"):
        session.editor.rename_type(session.editor.taxonomy.grasp_type_names[1])
    with pytest.raises(TaxonomyError):
        session.editor.rename_type("not a name!")
    with pytest.raises(WorkbenchError, match="no handprint points selected"):
        session.editor.new_type("pinch2")
    with pytest.raises(WorkbenchError, match="no handprint points selected"):
        session.editor.add_selection_to_region()
    with pytest.raises(TaxonomyError):
        session.editor.add_link_to_region("no_such_link")
    with pytest.raises(WorkbenchError, match="indices"):
        session.editor.select_points([10**6])
    assert session.editor.taxonomy == before and len(session.editor.history) == undo_steps


def test_link_and_type_edits(session: Session) -> None:
    session.editor.select_type("f34")
    link = next(
        n
        for n in session.gripper.link_names
        if n not in session.editor.taxonomy.grasp_types["f34"].regions[session.editor.region].links
    )
    session.editor.add_link_to_region(link)
    assert link in session.editor.taxonomy.grasp_types["f34"].regions[session.editor.region].links
    session.editor.remove_link_from_region(link)
    assert link not in session.editor.taxonomy.grasp_types["f34"].regions[session.editor.region].links

    session.editor.select_points([1, 2, 3], "replace")
    session.editor.new_type("pinch2")
    assert session.editor.grasp_type == "pinch2" and session.editor.region == "contact"
    assert session.editor.region_mask().sum() == 3
    session.editor.rename_type("pinch3")
    assert (
        "pinch3" in session.editor.taxonomy.grasp_types
        and "pinch2" not in session.editor.taxonomy.grasp_types
    )
    session.editor.delete_type()
    assert "pinch3" not in session.editor.taxonomy.grasp_types
    assert len(session.editor.history) == 5
    session.editor.reload()
    assert not session.editor.dirty


def test_selection_modes(session: Session) -> None:
    assert session.editor.select_points([1, 2], "add") == 2
    assert session.editor.select_points([2, 3], "toggle") == 2
    assert session.editor.select_points([1], "remove") == 1
    assert session.editor.select_points([7, 8, 9], "replace") == 3
    session.editor.clear_selection()
    assert not session.editor.selection.any()


def test_example_contacts_lie_in_the_admissible_regions(session: Session) -> None:
    session.editor.select_type("c6")
    examples = session.editor.resample_examples(session.hand.q)
    assert len(examples) > 0
    assert session.editor.type_mask()[examples].all()


# Objects --------------------------------------------------------------------------------------


def _stl_box() -> bytes:
    buffer = io.BytesIO()
    trimesh.creation.box((0.05, 0.04, 0.03)).export(buffer, file_type="stl")
    return buffer.getvalue()


def test_uploads_load_or_are_refused_with_a_message(session: Session) -> None:
    before = session.obj
    session.objects.max_upload_bytes = 1000
    with pytest.raises(WorkbenchError, match="over the upload limit"):
        session.load_uploaded_object("big.obj", b"v 0 0 0\n" * 200)
    session.objects.max_upload_bytes = 20 * 2**20
    for name, content, match in [
        ("empty.stl", b"", "empty"),
        ("notes.txt", b"hello", "unsupported file extension"),
        ("broken.obj", b"this is not a mesh\x00\xff", "broken.obj"),
        ("tiny.npy", np.zeros(3).tobytes(), "tiny.npy"),
    ]:
        with pytest.raises(WorkbenchError, match=match):
            session.load_uploaded_object(name, content)
        assert session.obj is before

    session.load_uploaded_object("box.stl", _stl_box())
    assert session.obj.mesh is not None and session.objects.label == "box.stl"
    assert (
        session.objects.showing_upload
        and session.objects.uploaded is not None
        and session.objects.uploaded.label == "box.stl"
    )
    np.testing.assert_allclose(sorted(session.obj.extent), [0.03, 0.04, 0.05], atol=1e-6)
    box = session.obj
    session.load_demo_object(OBJECT)
    assert not session.objects.showing_upload
    session.load_uploaded_again()
    assert session.obj is box and session.objects.label == "box.stl"

    buffer = io.BytesIO()
    cloud = np.random.default_rng(0).normal(size=(500, 3))
    np.save(buffer, 0.03 * cloud / np.linalg.norm(cloud, axis=1, keepdims=True))
    session.load_uploaded_object("ball.npy", buffer.getvalue())
    assert session.obj.mesh is None and len(session.obj.points) == 500
    with pytest.raises(WorkbenchError, match="unknown object"):
        session.load_demo_object("no_such_object")
    session.load_demo_object(OBJECT)


def _grid_mesh_ply(faces: int) -> bytes:
    """A binary PLY of a flat grid with about ``faces`` triangles (fast to write and to read)."""
    n = int(np.sqrt(faces / 2)) + 1
    u, v = np.meshgrid(np.linspace(0, 0.1, n), np.linspace(0, 0.1, n), indexing="ij")
    vertices = np.stack([u.ravel(), v.ravel(), np.zeros(n * n)], axis=1)
    i = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None]).ravel()
    tris = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return trimesh.Trimesh(vertices, tris, process=False).export(file_type="ply")


def test_bad_uploads_are_refused_and_other_tabs_keep_working(resources: Resources) -> None:
    """Issue 17's uploads: over the size limit, empty, NaN vertices, 2 million faces."""
    mine, other = Session(resources, GRIPPER, OBJECT), Session(resources, GRIPPER, "box")
    before = mine.obj
    nan_box = trimesh.creation.box((0.05, 0.04, 0.03))
    nan_box.vertices[2] = np.nan
    cloud = np.random.default_rng(0).normal(size=(100, 3))
    cloud[5] = np.nan
    buffer = io.BytesIO()
    np.save(buffer, cloud)
    huge = _grid_mesh_ply(2_000_000)
    mine.objects.max_upload_bytes = 1000
    with pytest.raises(WorkbenchError, match=r"huge.ply: .* MB is over the upload limit of 0 MB"):
        mine.load_uploaded_object("huge.ply", huge)
    mine.objects.max_upload_bytes = 2 * len(huge)
    cases = [
        ("empty.obj", b"", "the file is empty"),
        ("nan.stl", nan_box.export(file_type="stl"), "nan.stl: .* vertices have NaN or infinite coordinates"),
        ("nan.obj", nan_box.export(file_type="obj").encode(), "nan.obj: 1 of 8 vertices have NaN"),
        ("nan.npy", buffer.getvalue(), "nan.npy: .*NaN"),
        ("huge.ply", huge, r"huge.ply: 2,00\d,\d{3} faces is over the upload limit of 500,000"),
    ]
    for name, content, match in cases:
        with pytest.raises(WorkbenchError, match=match):
            mine.load_uploaded_object(name, content)
        assert mine.obj is before and mine.objects.uploaded is None
    other.sample_palm_pose(1)
    assert other.obj.name == "box" and other.hand.palm_clearance() > 0
    mine.load_uploaded_object("box.stl", _stl_box())
    assert mine.objects.showing_upload


def test_a_new_object_starts_from_the_open_hand(session: Session) -> None:
    open_q = session.gripper.open_q.numpy()
    lo, hi = session.hand.limits
    session.hand.set_q(lo + 0.6 * (hi - lo))
    session.load_demo_object("box")
    np.testing.assert_allclose(session.hand.q, open_q, atol=1e-6)
    session.hand.set_q(hi)
    session.load_uploaded_object("box.stl", _stl_box())
    np.testing.assert_allclose(session.hand.q, open_q, atol=1e-6)
    session.load_demo_object(OBJECT)


def test_a_palm_inside_the_object_is_measured_and_backed_out(session: Session) -> None:
    from workbench.state import PALM_CLEARANCE

    session.sample_palm_pose(0)
    gap = session.hand.palm_clearance()
    assert 0 < gap < 0.05 and session.hand.palm_penetration() == 0.0
    # Drag the palm 3.9 mm into the object, along its normal (the case).
    normal = session.hand.T_object_palm[:3, :3] @ session.gripper.palm_normal
    session.hand.T_object_palm[:3, 3] += (gap + 0.0039) * normal
    before = session.hand.T_object_palm.copy()
    assert session.hand.palm_penetration() == pytest.approx(0.0039, abs=5e-4)
    moved = session.back_palm_out()
    assert session.hand.palm_clearance() >= PALM_CLEARANCE and session.hand.palm_penetration() == 0.0
    assert moved == pytest.approx(0.0039 + PALM_CLEARANCE, abs=5e-4)
    np.testing.assert_allclose(session.hand.T_object_palm[:3, 3], before[:3, 3] - moved * normal, atol=1e-9)
    np.testing.assert_allclose(session.hand.T_object_palm[:3, :3], before[:3, :3])
    assert session.back_palm_out() == 0.0


# Picking --------------------------------------------------------------------------------------

# A camera 1 m above the origin looking down (OpenCV axes: x right = world x, y down = world -y).
TOP_CAMERA = CameraView(np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), fov=np.pi / 2, aspect=2.0)


def test_projection_follows_viser_camera_convention() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 2.0]])
    uv, depth = project_to_screen(points, TOP_CAMERA)
    np.testing.assert_allclose(uv[0], [0.5, 0.5])
    np.testing.assert_allclose(uv[1], [0.5 + 0.25 / 2.0, 0.5])  # right of centre, aspect-scaled
    np.testing.assert_allclose(uv[2], [0.5, 0.25])  # world +y is up on the screen
    np.testing.assert_allclose(depth, [1.0, 1.0, 1.0, -1.0])


def test_rectangle_selects_points_in_front_and_facing_the_camera() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 2.0]])
    up = np.tile([0.0, 0.0, 1.0], (4, 1))
    picked = select_in_rect(points, TOP_CAMERA, (0.45, 0.45), (0.55, 0.55))
    assert picked.tolist() == [0, 1]
    assert select_in_rect(points, TOP_CAMERA, (0.55, 0.55), (0.45, 0.45), normals=up).tolist() == [0, 1]
    assert select_in_rect(points, TOP_CAMERA, (0.45, 0.45), (0.55, 0.55), normals=-up).tolist() == []


def test_click_ray_picks_the_nearest_point_facing_it() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.2, 0.0, 0.0]])
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    origin, down = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -2.0])
    assert pick_on_ray(points, origin, down, radius=0.01) == 1
    assert pick_on_ray(points, origin, down, radius=0.01, normals=normals) == 0
    assert pick_on_ray(points, origin, -down, radius=0.01) is None
    assert pick_on_ray(points, np.array([0.1, 0.0, 1.0]), down, radius=0.01) is None


# Worker and colours ---------------------------------------------------------------------------


def test_worker_runs_in_order_coalesces_and_reports() -> None:
    events: list[tuple[bool, str]] = []
    errors: list[str] = []
    worker = SessionWorker(
        "test", lambda busy, label: events.append((busy, label)), lambda label, exc, tb: errors.append(label)
    )
    gate = threading.Event()
    done: list[int] = []
    worker.submit(gate.wait, label="block")
    for i in range(5):
        worker.submit_latest("pose", lambda i=i: done.append(i))
    worker.submit(lambda: 1 / 0, label="divide")
    later = worker.submit(lambda: done.append(99), label="later", busy=False)
    assert worker.busy
    gate.set()
    later.result(timeout=10)
    assert worker.wait_idle(timeout=10)
    assert done == [4, 99]  # the queued pose updates collapsed into the last one
    assert errors == ["divide"]
    assert events[0] == (True, "block") and events[-1][0] is False and not worker.busy
    worker.close()
    assert worker.submit(lambda: None).cancelled()


def test_every_job_shows_working_until_it_ends() -> None:
    """Issue 28: 34 actions finished without the busy line ever showing "working" (quick jobs,
    and the coalescing ones behind a drag, never reported any)."""
    import time

    shown: list[tuple[str | None, float]] = []
    worker = SessionWorker(
        "test", on_activity=lambda label: shown.append((label, time.monotonic())), min_shown=0.2
    )
    worker.submit_latest("pose", lambda: None, label="pose")
    assert worker.wait_idle(timeout=10)
    deadline = time.monotonic() + 5
    while len(shown) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    (label, start), (end_label, end) = shown
    assert label == "pose" and end_label is None and end - start >= 0.2
    shown.clear()
    gate = threading.Event()
    worker.submit(gate.wait, label="first")
    worker.submit(lambda: None, label="second", busy=False)
    gate.set()
    assert worker.wait_idle(timeout=10)
    deadline = time.monotonic() + 5
    while (not shown or shown[-1][0] is not None) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert [label for label, _ in shown] == ["first", "second", None]  # "ready" only at the end
    worker.close()


def test_link_palette_reads_on_white_and_keeps_the_highlights_apart() -> None:
    """Issue 28: pastel legend entries were barely readable on white; the selection's amber was
    close to the contact field's orange."""
    palette = colors.link_colors(16)
    assert len({tuple(c) for c in palette}) == 16
    assert min(colors.contrast_on_white(c) for c in palette) >= 3.0
    field = colors.field_colors(np.linspace(0.0, 1.0, 101)).astype(int)
    used = np.concatenate(
        [palette.astype(int), field, [colors.ADMISSIBLE, colors.NON_CONTACT, colors.EXAMPLE]]
    )
    for highlight in (colors.REGION, colors.SELECTED):
        assert np.abs(used - np.array(highlight)).sum(axis=1).min() >= 90, highlight


def test_framing_fits_the_points_left_of_the_panel() -> None:
    import viser.transforms as vtf

    from workbench.framing import Viewport, fit_view
    from workbench.picking import CameraView, project_to_screen

    rng = np.random.default_rng(0)
    points = rng.normal(size=(500, 3)) * [0.05, 0.02, 0.08] + [0.1, -0.2, 0.3]
    viewport = Viewport(1120, 720, np.radians(45.0))
    for direction in ([1.0, 0.0, 0.3], [-0.3, 0.8, -0.2], [0.0, -1.0, 0.0]):
        pose = fit_view(points, np.array(direction), viewport)
        forward = pose.look_at - pose.position
        forward /= np.linalg.norm(forward)
        np.testing.assert_allclose(forward, -np.array(direction) / np.linalg.norm(direction), atol=1e-9)
        # viser's camera orientation for this position and look-at, +z up.
        z = forward
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z], axis=1)
        camera = CameraView(vtf.SO3.from_matrix(R).wxyz, pose.position, viewport.fov, 1120 / 720)
        uv, depth = project_to_screen(points, camera)
        px = uv * [1120, 720]
        assert (depth > 0).all()
        free = 1120 - viewport.panel - viewport.margin
        assert px[:, 0].min() >= viewport.margin - 1 and px[:, 0].max() <= free + 1
        assert px[:, 1].min() >= viewport.margin - 1 and px[:, 1].max() <= 720 - viewport.margin + 1
        # The nearest such camera: the points touch the free region's sides on one axis.
        touches_x = px[:, 0].min() < viewport.margin + 1 and px[:, 0].max() > free - 1
        touches_y = px[:, 1].min() < viewport.margin + 1 and px[:, 1].max() > 720 - viewport.margin - 1
        assert touches_x or touches_y


def test_the_view_direction_avoids_an_object_in_front_of_the_hand() -> None:
    from workbench.framing import grasp_view_direction

    # A hand plate facing +x, and a ball in front of it that hides it from straight ahead.
    yz = np.stack(np.meshgrid(np.linspace(-0.04, 0.04, 9), np.linspace(-0.04, 0.04, 9)), -1).reshape(-1, 2)
    hand = np.column_stack([np.zeros(len(yz)), yz])
    normals = np.tile([1.0, 0.0, 0.0], (len(hand), 1))
    ball = trimesh.creation.icosphere(radius=0.05).vertices + [0.06, 0.0, 0.0]
    v = grasp_view_direction(np.array([1.0, 0.0, 0.0]), hand, normals, ball)
    assert v @ [1.0, 0.0, 0.0] > 0.2, "not from the grasping side"
    assert v[2] > -0.1, "from below"
    from workbench.framing import _visible_share

    straight = _visible_share(np.array([1.0, 0.0, 0.0]), hand, normals, ball, 0.004)
    assert _visible_share(v, hand, normals, ball, 0.004) > straight + 0.2


def test_contacts_slide_in_front_of_the_scene() -> None:
    from workbench.framing import in_front

    camera = np.array([0.5, 0.0, 0.0])
    points = np.array([[0.0, 0.01, 0.0], [-0.05, 0.0, 0.02]])
    moved, factor = in_front(points, camera, np.zeros(3), 0.1)
    assert (np.linalg.norm(moved - camera, axis=1) <= 0.4 + 1e-9).all() and 0 < factor < 1
    # Same line of sight: the same place on the screen.
    rays, moved_rays = points - camera, moved - camera
    np.testing.assert_allclose(
        rays / np.linalg.norm(rays, axis=1)[:, None], moved_rays / np.linalg.norm(moved_rays, axis=1)[:, None]
    )


def test_taxonomy_colours() -> None:
    mask = np.array([True, True, False, False])
    rgb = colors.taxonomy_colors(
        mask, np.array([True, False, False, False]), np.array([1]), np.array([0, 0, 0, 1], bool)
    )
    assert tuple(rgb[0]) == colors.REGION
    assert tuple(rgb[1]) == colors.EXAMPLE
    assert tuple(rgb[2]) == colors.NON_CONTACT
    assert tuple(rgb[3]) == colors.SELECTED
    field = colors.field_colors(np.array([0.0, 0.5, 1.0, 2.0]))
    assert field.dtype == np.uint8 and (field[3] == field[2]).all() and field[0].sum() < field[2].sum()
    assert tuple(colors.labels_to_colors(np.array([-1]), 3)[0]) == colors.BASIS


# Planner stages (an untrained planner: shapes and plumbing, not quality) ----------------------


@pytest.fixture(scope="module")
def planner_session(grippers_root: Path) -> Session:
    pytest.importorskip("goag.plan.planner")
    return Session(Resources(grippers_root, planner_loader=tiny_planner_loader()), GRIPPER, OBJECT)


def test_pretrained_loader_takes_planner_settings() -> None:
    from goag.plan.planner import PlannerConfig
    from workbench.state import pretrained_planner_loader

    planner = pretrained_planner_loader(PlannerConfig(tau=0.7))(Gripper.from_name(GRIPPER))
    assert planner.cfg.tau == 0.7


def test_prediction_keeps_its_latent_until_resampled(planner_session: Session) -> None:
    s = planner_session
    assert s.planning.has_planner and s.planning.planner_message == ""
    s.sample_palm_pose(3)
    first = s.planning.predict()
    # Without a latent to keep, the prediction is the planner's proposal: force-closure checked.
    assert first.force_closure is not None and 1 <= first.tries <= s.planning.planner.cfg.max_tries
    assert first.tries == s.planning.planner.cfg.max_tries or first.force_closure
    M = len(s.basis())
    assert first.contact.shape == (M,) and ((first.contact >= 0) & (first.contact <= 1)).all()
    assert len(first.index) == len(first.points) == len(first.links) > 0
    np.testing.assert_allclose(first.points, s.basis()[first.index], atol=1e-6)
    assert s.planning.predict().digest == first.digest
    resampled = s.planning.resample_latent()
    assert 1 <= resampled.tries <= s.planning.planner.cfg.max_tries
    assert resampled.force_closure is not None and resampled.digest != first.digest
    checked = s.planning.check_force_closure()
    assert checked.force_closure is not None and checked.tries >= 1


def test_tabs_on_different_objects_keep_their_own_object_state(
    grippers_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 17: the shared planner kept the field of one object, so tabs on two objects rebuilt
    each other's at every step (Resample z 0.32 s -> 2.55 s median)."""
    import goag.plan.planner

    builds: list[str] = []

    class CountingField(goag.plan.planner.ObjectField):
        def __init__(self, obj, *args, **kwargs) -> None:
            builds.append(obj.name)
            super().__init__(obj, *args, **kwargs)

    monkeypatch.setattr(goag.plan.planner, "ObjectField", CountingField)
    resources = Resources(grippers_root, planner_loader=tiny_planner_loader(), idle_objects=1)
    a, b = Session(resources, GRIPPER, OBJECT), Session(resources, GRIPPER, "box")
    for _ in range(3):
        a.planning.resample_latent(), b.planning.resample_latent(), a.planning.predict(), b.planning.predict()
    assert sorted(builds) == sorted([OBJECT, "box"]), "a field was rebuilt"
    c = Session(resources, GRIPPER, OBJECT)  # a third tab on the first tab's object shares its state
    c.planning.predict()
    assert len(builds) == 2 and c.planning.object_state is a.planning.object_state
    # One planner serves every object: the per-object state is the prepared object alone.
    assert (
        a.planning.object_state is not None
        and a.planning.object_state.planner is a.planning.planner is b.planning.planner
    )

    b.load_uploaded_object("box.stl", _stl_box())
    b.planning.predict()
    upload = b.obj
    assert builds[-1] == "box" and len(builds) == 3
    b.close()  # the tab's upload is its own: its state goes with it
    assert all(entry.obj is not upload for entry in resources.object_states())
    a.close()
    assert [entry.obj.name for entry in resources.object_states()] == [OBJECT]  # c shows it
    c.close()  # a closed tab gives back what no other tab uses, demo objects' states too
    assert resources.object_states() == []


def test_tabs_preparing_one_object_at_once_build_it_once(
    grippers_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first tab builds the prepared object, outside the resources' lock; one that asks
    meanwhile waits for it, and a failed build is tried again by the next tab."""
    import time

    import goag.plan.planner

    builds: list[str] = []
    fail = [True]

    class SlowField(goag.plan.planner.ObjectField):
        def __init__(self, obj, *args, **kwargs) -> None:
            builds.append(obj.name)
            time.sleep(0.2)  # long enough for the second tab to ask while it builds
            if fail[0]:
                fail[0] = False
                raise RuntimeError("field build failed")
            super().__init__(obj, *args, **kwargs)

    monkeypatch.setattr(goag.plan.planner, "ObjectField", SlowField)
    resources = Resources(grippers_root, planner_loader=tiny_planner_loader())
    a, b = Session(resources, GRIPPER, OBJECT), Session(resources, GRIPPER, OBJECT)
    entry = a.planning.object_state
    assert entry is not None and b.planning.object_state is entry
    with pytest.raises(RuntimeError, match="field build failed"):
        resources.prepared(entry)
    got: list[object] = []
    threads = [threading.Thread(target=lambda: got.append(resources.prepared(entry))) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(builds) == 2 and len(got) == 2 and got[0] is got[1] is resources.prepared(entry)


def test_the_first_prediction_is_the_planners_proposal() -> None:
    """Issue 17: the first prediction of a tab listed 8 contacts, all on ``base_link``: a single raw
    latent, shown without the force-closure resampling the planner always does."""
    from workbench.state import load_pretrained_planner

    resources = Resources(GRIPPERS_ROOT, planner_loader=load_pretrained_planner)  # read only
    if resources.planner(GRIPPER)[0] is None:
        pytest.skip("no trained Allegro weights")
    s = Session(resources, GRIPPER, "mug")
    first = s.planning.predict()
    assert first.force_closure and first.tries >= 1
    assert len(set(first.links.tolist())) >= 2
    assert s.planning.predict().digest == first.digest  # the accepted latent is kept


def test_optimise_reports_every_step_and_exports(planner_session: Session, tmp_path: Path) -> None:
    from goag.plan.grasps import Grasps

    s = planner_session
    steps: list[int] = []
    result = s.planning.optimise(lambda step, q, energies: steps.append(step))
    iterations = s.planning.planner.cfg.optimizer.iterations
    assert steps == list(range(iterations + 1)) and result.steps == iterations
    lo, hi = s.hand.limits
    assert ((result.q >= lo - 1e-6) & (result.q <= hi + 1e-6)).all()
    np.testing.assert_allclose(s.hand.q, result.q)
    assert set(result.energies) == {"total", "dist", "pen", "spen", "joints", "cross"}
    # The readout's weighted terms, the optimiser's weights times the terms, add up to E.
    optimizer = s.planning.planner.cfg.optimizer
    assert result.weights == {
        "dist": optimizer.weight_dist,
        "pen": optimizer.weight_pen,
        "spen": optimizer.weight_spen,
        "joints": optimizer.weight_joints,
        "cross": optimizer.weight_cross,
    }
    assert sum(result.weighted.values()) == pytest.approx(result.energies["total"], rel=1e-5, abs=1e-9)
    assert 0 <= result.best_step <= iterations
    assert result.history["total"].shape == (iterations + 1,)
    # The readout's penetration is the planner's measure of the grasp the hand shows.
    from goag.plan.closing import link_distances

    depth = link_distances(
        s.gripper,
        s.obj,
        torch.as_tensor(s.hand.T_object_palm, dtype=torch.float32)[None],
        torch.as_tensor(s.hand.q, dtype=torch.float32)[None],
    )
    assert result.penetration == pytest.approx(float(torch.relu(-depth).max()), abs=1e-6)

    files = s.planning.export_grasp()
    assert sorted(Path(n).suffix for n in files) == [".json", ".npz"]
    for name, content in files.items():
        (tmp_path / name).write_bytes(content)
    grasps = Grasps.load(tmp_path / next(n for n in files if n.endswith(".npz")))
    assert len(grasps) == 1 and grasps.gripper == GRIPPER
    np.testing.assert_allclose(grasps.q[0], result.q, atol=1e-6)
    phases: list[str] = []
    physics = s.planning.simulate(on_phase=phases.append)
    assert physics.result.protocol == "goag-mj-v1" and s.planning.optimisation.physics is physics
    # The run is kept for the replay: the hand's joint values at each sample, in goag's order.
    trajectory = physics.trajectory
    assert trajectory.time[-1] == pytest.approx(physics.result.simulated_time)
    q0 = s.planning.replay_q(0)
    assert q0.shape == result.q.shape
    np.testing.assert_allclose(q0, np.clip(result.q, *s.hand.limits), atol=1e-6)
    assert (physics.slip_index is None) == physics.result.success
    assert phases == ["decomposing", "simulating"]
    assert physics.seconds >= physics.preparation_seconds + physics.result.wall_time
    assert physics.decomposition.method == "convex"  # the cube: no CoACD
    closing = s.planning.simulate("goag-mj-close")
    assert closing.result.protocol == closing.protocol.name == "goag-mj-close"
    with pytest.raises(WorkbenchError, match="unknown physics protocol 'nosuch'.*goag-mj-v1"):
        s.planning.simulate("nosuch")
    torch.testing.assert_close(
        torch.as_tensor(grasps.T_object_palm[0]), torch.as_tensor(result.T_object_palm, dtype=torch.float32)
    )


# Grasp types (the tiny hand, untrained networks: the plumbing of the type, not grasp quality) -------


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory: pytest.TempPathFactory, add_tiny_hand) -> Path:
    root = tmp_path_factory.mktemp("tiny_grippers")
    add_tiny_hand(root)
    return root


def _closing_joints_told(monkeypatch: pytest.MonkeyPatch, planning, protocols: list[str]) -> list:
    """The ``closing_joints`` the workbench's physics test passes the simulator, per protocol."""
    from goag.eval.sim.physics import GraspSimulator

    told = []
    simulate = GraspSimulator.simulate

    def spy(self, *args, closing_joints=None, **kwargs):
        told.append(closing_joints)
        return simulate(self, *args, closing_joints=closing_joints, **kwargs)

    monkeypatch.setattr(GraspSimulator, "simulate", spy)
    for name in protocols:
        planning.simulate(name)
    return told


def test_the_chosen_grasp_type_reaches_every_planning_call(
    tiny_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    s = Session(Resources(tiny_root, planner_loader=tiny_planner_loader(typed=True)), "tiny_hand", OBJECT)
    planning = s.planning
    planner = planning.planner
    assert planner is not None and planner.taxonomy is not None
    assert planning.grasp_types == planner.taxonomy.grasp_type_names and planning.grasp_type is None
    mixture = planning.predict()
    assert mixture.grasp_type is None and mixture.encoding.grasp_type is None
    assert planning.type_mask() is None

    chosen = planning.set_grasp_type("f34")
    assert planning.grasp_type == chosen.grasp_type == "f34"
    assert chosen.encoding.grasp_type is not None
    assert (chosen.encoding.grasp_type == planner.grasp_types.index("f34")).all()
    np.testing.assert_array_equal(planning.type_mask(), planner.taxonomy.type_mask("f34").cpu().numpy())
    admitted = planner.taxonomy.admitted_links("f34").cpu().numpy()
    assert not admitted.all(), "f34 leaves links out: the test would prove nothing"
    assert len(chosen.links) > 0 and admitted[chosen.links].all()
    # A new palm pose keeps the type: the live prediction asks for it again.
    s.sample_palm_pose(4)
    moved = planning.predict()
    assert moved.grasp_type == "f34" and admitted[moved.links].all()

    # The optimiser goes for the type's contacts and the closing moves only its fingers: the
    # others keep the optimiser's values or back out of the object, never close further.
    result = planning.optimise()
    held = ~planner.taxonomy.closing_joints("f34").cpu().numpy()
    sign = np.array([s.gripper.closing_directions[n] for n in s.gripper.joint_names])
    q_star = result.result.optimisation.q[0].detach().cpu().numpy()
    assert ((result.q - q_star)[held] * sign[held] <= 1e-6).all()
    grasps = planning.grasps()
    assert grasps.grasp_type == "f34"
    assert admitted[grasps.contact_links[grasps.contact_valid]].all()
    # The physics test of a protocol that closes the type's fingers only is told which they are
    # (as `goag benchmark` tells it); the whole-hand protocols are not.
    told = _closing_joints_told(monkeypatch, planning, ["goag-mj-close-type", "goag-mj-close"])
    np.testing.assert_array_equal(told[0], planner.taxonomy.closing_joints("f34").cpu().numpy())
    assert told[1] is None

    # Back to the mixture: the grasp of the type is gone, and nothing is asked of the planner.
    back = planning.set_grasp_type(None)
    assert back.grasp_type is None and back.encoding.grasp_type is None
    assert planning.optimisation is None and planning.type_mask() is None


def test_a_grasp_type_the_planner_cannot_plan_is_refused_with_its_message(tiny_root: Path) -> None:
    """The shipped CVAEs were trained without grasp types: the workbench offers the types (the
    planner's, from the taxonomy) and passes on the planner's refusal, keeping what it showed."""
    s = Session(Resources(tiny_root, planner_loader=tiny_planner_loader()), "tiny_hand", OBJECT)
    planning = s.planning
    assert "f34" in planning.grasp_types
    shown = planning.predict()
    with pytest.raises(WorkbenchError, match="grasp type 'f34'.*trained without grasp types.*retrain"):
        planning.set_grasp_type("f34")
    assert planning.grasp_type is None and planning.prediction is shown and planning.type_mask() is None
    assert planning.predict().digest == shown.digest, "the refused type changed the latent"
    typed = Session(Resources(tiny_root, planner_loader=tiny_planner_loader(typed=True)), "tiny_hand", OBJECT)
    with pytest.raises(WorkbenchError, match=r"unknown grasp type 'f99'.*c1, c6"):
        typed.planning.set_grasp_type("f99")
    assert typed.planning.grasp_type is None


def test_a_simulator_error_is_shown_as_the_grasps_result() -> None:
    from types import SimpleNamespace

    from goag.eval.sim import GOAG_MJ_CLOSE, PhysicsResult
    from workbench.planning_panel import physics_table

    nan = (float("nan"),) * len(GOAG_MJ_CLOSE.directions)
    result = PhysicsResult(
        success=False,
        strict_success=False,
        displacement=nan,
        rotation=nan,
        max_displacement=float("inf"),
        max_rotation=float("inf"),
        settle_displacement=float("inf"),
        settle_rotation=float("inf"),
        initial_penetration=0.001,
        contacts=0,
        stable=False,
        wall_time=0.1,
        simulated_time=0.4,
        protocol=GOAG_MJ_CLOSE.name,
        error="FatalError: makeFrameError: xaxis of contact frame undefined",
    )

    class Parts(list):
        method = "coacd"

    run = SimpleNamespace(
        result=result,
        protocol=GOAG_MJ_CLOSE,
        decomposition=Parts([0, 1, 2]),
        seconds=0.2,
        preparation_seconds=0.05,
    )
    table = physics_table(run)  # type: ignore[arg-type]
    assert "could not be tested" in table
    assert "makeFrameError" in table
