"""Tests of goag.plan.objects: loading, normals, signed distance, caching, set lists, demo objects."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from goag.plan.objects import (
    SUPPORTED_EXTENSIONS,
    GraspObject,
    NonWatertightMeshWarning,
    ObjectLoadError,
    ObjectUnitsWarning,
    check_obj_file,
    estimate_normals,
    load_object,
    load_object_set,
    resolve_object,
)
from goag.plan.sdf import SdfGridConfig

REPO = Path(__file__).resolve().parent.parent
DEMO_SET = REPO / "objects" / "demo.txt"
RADIUS = 0.05
HALF = np.array([0.03, 0.02, 0.04])
GRID_TOLERANCE = 0.002
COARSE = SdfGridConfig(resolution=16)


def sphere_sdf(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x, axis=-1) - RADIUS


def box_sdf(x: np.ndarray) -> np.ndarray:
    q = np.abs(x) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def sphere_mesh() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=RADIUS)


def box_mesh() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=2 * HALF)


def write_cloud(path: Path, mesh: trimesh.Trimesh, count: int = 4096, with_normals: bool = True) -> Path:
    points, face = trimesh.sample.sample_surface(mesh, count, seed=3)
    array = np.hstack([points, mesh.face_normals[face]]) if with_normals else points
    np.save(path, array)
    return path


def quiet_load(path: Path, **kwargs) -> GraspObject:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return load_object(path, **kwargs)


@pytest.fixture(scope="module")
def shape_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("shapes")
    sphere_mesh().export(folder / "sphere.obj")
    box_mesh().export(folder / "box.obj")
    write_cloud(folder / "sphere_cloud.npy", sphere_mesh())
    write_cloud(folder / "box_cloud.npy", box_mesh())
    return {path.stem: path for path in folder.iterdir()}


@pytest.fixture(scope="module")
def objects(shape_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, GraspObject]:
    cache = tmp_path_factory.mktemp("cache")
    return {name: quiet_load(path, cache_dir=cache) for name, path in shape_files.items()}


def probe_points(kind: str) -> np.ndarray:
    """Points inside, near and outside the analytic shape (inside the SDF grid)."""
    rng = np.random.default_rng(0)
    if kind == "sphere":
        directions = rng.normal(size=(400, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        radii = rng.uniform(0.0, RADIUS + 0.008, size=(400, 1))
        return directions * radii
    return rng.uniform(-HALF - 0.008, HALF + 0.008, size=(400, 3))


@pytest.mark.parametrize(("name", "kind"), [("sphere", "sphere"), ("box", "box")])
def test_mesh_sdf_matches_analytic_shape(objects: dict[str, GraspObject], name: str, kind: str) -> None:
    obj = objects[name]
    reference = sphere_sdf if kind == "sphere" else box_sdf
    x = probe_points(kind)
    d = obj.signed_distance(torch.from_numpy(x)).numpy()
    assert d.shape == (len(x),)
    # The icosphere lies inside the true sphere by up to 0.8 mm; the grid adds its own error.
    np.testing.assert_allclose(d, reference(x), atol=GRID_TOLERANCE)
    clear = np.abs(reference(x)) > GRID_TOLERANCE
    assert np.all(np.sign(d[clear]) == np.sign(reference(x)[clear]))
    on_surface = obj.signed_distance(torch.from_numpy(obj.points)).numpy()
    assert np.abs(on_surface).max() < GRID_TOLERANCE


@pytest.mark.parametrize(("name", "kind"), [("sphere_cloud", "sphere"), ("box_cloud", "box")])
def test_point_cloud_sdf_sign_and_value(objects: dict[str, GraspObject], name: str, kind: str) -> None:
    obj = objects[name]
    assert obj.mesh is None and obj.sdf_grid is None
    reference = sphere_sdf if kind == "sphere" else box_sdf
    points, normals = obj.points.astype(np.float64), obj.normals.astype(np.float64)
    for offset in (-0.004, 0.004, 0.01):
        x = points + offset * normals
        d = obj.signed_distance(torch.from_numpy(x)).numpy()
        assert np.all(np.sign(d) == np.sign(offset))
        keep = np.abs(reference(x) - offset) < 1e-9  # away from box edges the offset is the distance
        np.testing.assert_allclose(d[keep], offset, atol=GRID_TOLERANCE)
    fresh = trimesh.sample.sample_surface(sphere_mesh() if kind == "sphere" else box_mesh(), 500, seed=11)[0]
    assert np.abs(obj.signed_distance(torch.from_numpy(fresh)).numpy()).max() < 1.5 * GRID_TOLERANCE
    far = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, -0.2, 0.1]])
    d = obj.signed_distance(torch.from_numpy(far)).numpy()
    assert d[0] < -0.015 and d[1] > 0.2 and d[2] > 0.15
    np.testing.assert_allclose(d[1:], reference(far[1:]), rtol=0.05)


def test_sdf_keeps_batch_shape_and_dtype(objects: dict[str, GraspObject]) -> None:
    for obj in (objects["sphere"], objects["sphere_cloud"]):
        x = torch.zeros(2, 5, 3, dtype=torch.float32)
        d = obj.signed_distance(x)
        assert d.shape == (2, 5) and d.dtype == torch.float32
        with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
            obj.signed_distance(torch.zeros(4, 2))


@pytest.mark.parametrize("name", ["sphere", "box", "sphere_cloud"])
def test_sdf_gradient_matches_finite_differences(objects: dict[str, GraspObject], name: str) -> None:
    obj = objects[name]
    rng = np.random.default_rng(5)
    x = torch.from_numpy(rng.uniform(-0.045, 0.045, size=(64, 3))).requires_grad_(True)
    obj.signed_distance(x).sum().backward()
    assert x.grad is not None
    step = 1e-6
    numeric = torch.zeros_like(x)
    with torch.no_grad():
        for axis in range(3):
            shift = torch.zeros(3, dtype=x.dtype)
            shift[axis] = step
            numeric[:, axis] = (obj.signed_distance(x + shift) - obj.signed_distance(x - shift)) / (2 * step)
    # A few points may straddle a voxel face or a change of nearest sample; the rest must agree.
    agree = (x.grad - numeric).norm(dim=1) < 1e-4
    assert agree.float().mean() > 0.9
    assert torch.all(torch.isfinite(x.grad))


def test_mesh_sdf_gradient_points_outward_inside_and_beyond_the_grid(objects: dict[str, GraspObject]) -> None:
    obj = objects["sphere"]
    direction = torch.tensor([[0.3, -0.5, 0.8]], dtype=torch.float64)
    direction = direction / direction.norm()
    for radius in (0.02, 0.045, 0.055, 0.3):
        x = (radius * direction).requires_grad_(True)
        value = obj.signed_distance(x)
        value.sum().backward()
        assert x.grad is not None
        assert float(torch.nn.functional.cosine_similarity(x.grad, direction)) > 0.95
        if radius > 0.1:
            assert value.item() == pytest.approx(radius - RADIUS, rel=0.05)


@pytest.mark.parametrize("name", ["box", "sphere", "sphere_cloud"])
def test_written_out_sdf_gradient_equals_autograd(objects: dict[str, GraspObject], name: str) -> None:
    # Inside, near the surface and beyond the grid (where the distance to its box takes over); the
    # grid is turned so that its frame differs from the object's.
    obj = objects[name]
    T = trimesh.transformations.random_rotation_matrix(np.random.default_rng(5).random(3))
    obj = obj.transformed(T) if obj.sdf_grid is not None else obj
    x = (torch.rand(3000, 3, generator=torch.Generator().manual_seed(1)) - 0.5) * 0.5
    leaf = x.clone().requires_grad_(True)
    want = obj.signed_distance(leaf)
    (want_gradient,) = torch.autograd.grad(want.sum(), leaf)
    value, gradient = obj.signed_distance_and_gradient(x)
    assert (want < 0).any() and (want > 0.1).any()
    torch.testing.assert_close(value, want.detach(), rtol=0, atol=1e-7)
    torch.testing.assert_close(gradient, want_gradient, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="points"):
        obj.signed_distance_and_gradient(x[:, :2])


@pytest.mark.parametrize("name", ["box", "box_cloud"])
def test_transformed_object_has_the_same_sdf(objects: dict[str, GraspObject], name: str) -> None:
    obj = objects[name]
    T_new_old = trimesh.transformations.random_rotation_matrix(np.random.default_rng(2).random(3))
    T_new_old[:3, 3] = [0.2, -0.1, 0.05]
    moved = obj.transformed(T_new_old)
    x_old = probe_points("box")
    x_new = x_old @ T_new_old[:3, :3].T + T_new_old[:3, 3]
    np.testing.assert_allclose(
        moved.signed_distance(torch.from_numpy(x_new)).numpy(),
        obj.signed_distance(torch.from_numpy(x_old)).numpy(),
        atol=1e-5,
    )
    np.testing.assert_allclose(moved.points, obj.points @ T_new_old[:3, :3].T + T_new_old[:3, 3], atol=1e-6)
    np.testing.assert_allclose(moved.normals, obj.normals @ T_new_old[:3, :3].T, atol=1e-6)
    if obj.mesh is not None:
        assert moved.mesh is not None
        np.testing.assert_allclose(
            moved.mesh.centroid, T_new_old[:3, :3] @ obj.mesh.centroid + T_new_old[:3, 3]
        )
    with pytest.raises(ValueError, match="rigid"):
        obj.transformed(np.diag([2.0, 1.0, 1.0, 1.0]))


def test_point_cloud_sdf_grid_matches_the_shape(objects: dict[str, GraspObject]) -> None:
    cloud = objects["sphere_cloud"]
    gridded = cloud.with_sdf_grid(SdfGridConfig(resolution=40))
    assert gridded.sdf_grid is not None and cloud.sdf_grid is None
    x = probe_points("sphere")
    np.testing.assert_allclose(gridded.signed_distance(torch.from_numpy(x)).numpy(), sphere_sdf(x), atol=3e-3)


def test_mesh_samples_are_area_uniform_and_deterministic(
    shape_files: dict[str, Path], tmp_path: Path
) -> None:
    a = load_object(shape_files["box"], cache_dir=tmp_path, sdf=COARSE, num_points=6000)
    b = load_object(shape_files["box"], cache_dir=tmp_path, sdf=COARSE, num_points=6000)
    c = load_object(shape_files["box"], cache_dir=tmp_path, sdf=COARSE, num_points=6000, seed=1)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    assert a.points.dtype == np.float32 and a.points.shape == (6000, 3)
    np.testing.assert_allclose(np.linalg.norm(a.normals, axis=1), 1.0, atol=1e-5)
    # Each axis' pair of faces gets a share of the samples proportional to its area.
    axis_of_normal = np.argmax(np.abs(a.normals), axis=1)
    sizes = 2 * HALF
    areas = np.array([sizes[1] * sizes[2], sizes[0] * sizes[2], sizes[0] * sizes[1]])
    np.testing.assert_allclose(
        np.bincount(axis_of_normal, minlength=3) / 6000, areas / areas.sum(), atol=0.03
    )
    # Normals are outward: moving along them leaves the box.
    assert np.all(box_sdf(a.points + 1e-3 * a.normals) > 0)


def test_estimated_normals_point_outward(tmp_path: Path) -> None:
    for mesh in (sphere_mesh(), box_mesh(), trimesh.creation.torus(0.04, 0.012)):
        points, face = trimesh.sample.sample_surface(mesh, 3000, seed=4)
        normals = estimate_normals(points)
        agreement = np.einsum("pi,pi->p", normals, mesh.face_normals[face])
        assert np.mean(agreement > 0) > 0.99
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    cloud = load_object(
        write_cloud(tmp_path / "torus.npy", trimesh.creation.torus(0.04, 0.012), with_normals=False)
    )
    sdf = cloud.signed_distance(torch.tensor([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0]], dtype=torch.float64))
    assert sdf[0] > 0 and sdf[1] < 0  # the hole of the torus is outside, its tube inside


def test_point_cloud_formats(tmp_path: Path) -> None:
    mesh = sphere_mesh()
    points, face = trimesh.sample.sample_surface(mesh, 500, seed=0)
    normals = mesh.face_normals[face]
    np.savez(tmp_path / "a.npz", points=points, normals=normals)
    np.savez(tmp_path / "b.npz", points=points)
    np.savetxt(tmp_path / "c.xyz", np.hstack([points, normals]))
    np.savetxt(tmp_path / "d.xyz", points, delimiter=",")
    trimesh.PointCloud(points).export(tmp_path / "e.ply")
    header = (
        "ply\nformat ascii 1.0\nelement vertex 500\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\nend_header\n"
    )
    rows = "\n".join(" ".join(f"{v:.7f}" for v in row) for row in np.hstack([points, normals]))
    (tmp_path / "f.ply").write_text(header + rows + "\n")
    for name in ("a.npz", "b.npz", "c.xyz", "d.xyz", "e.ply", "f.ply"):
        obj = quiet_load(tmp_path / name)
        assert obj.mesh is None and obj.points.shape == (500, 3), name
        np.testing.assert_allclose(obj.points, points, atol=1e-5, err_msg=name)
        assert np.mean(np.einsum("pi,pi->p", obj.normals, normals) > 0.9) > 0.98, name
    assert load_object(tmp_path / "a.npz", num_points=100).points.shape == (100, 3)


def test_mesh_formats(tmp_path: Path) -> None:
    mesh = box_mesh()
    for suffix in (".stl", ".ply", ".off"):
        mesh.export(tmp_path / f"box{suffix}")
        obj = quiet_load(tmp_path / f"box{suffix}", cache_dir=None, sdf=COARSE)
        assert obj.mesh is not None and obj.mesh.is_watertight
        np.testing.assert_allclose(obj.extent, 2 * HALF, atol=1e-6)
    scene = trimesh.Scene()
    scene.add_geometry(box_mesh())
    scene.add_geometry(sphere_mesh(), transform=trimesh.transformations.translation_matrix((0.2, 0, 0)))
    scene.export(tmp_path / "scene.glb")
    obj = quiet_load(tmp_path / "scene.glb", cache_dir=None, sdf=SdfGridConfig(resolution=32))
    assert obj.mesh is not None
    np.testing.assert_allclose(obj.mesh.bounds, [[-0.03, -0.05, -0.05], [0.25, 0.05, 0.05]], atol=1e-3)
    assert obj.signed_distance(torch.tensor([[0.2, 0.0, 0.0]], dtype=torch.float64)) < -0.04


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


BAD_INPUTS = {
    "missing": (lambda d: d / "nothing.obj", "no such file"),
    "extension": (
        lambda d: _write(d / "thing.abc", "x"),
        r"unsupported file extension '\.abc'.*\.obj.*\.npz",
    ),
    "empty_mesh": (lambda d: _write(d / "empty.obj", ""), "empty"),
    "nan_mesh": (
        lambda d: _write(d / "nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        "NaN or infinite",
    ),
    "zero_area": (lambda d: _write(d / "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"), "degenerate"),
    "unreadable_off": (lambda d: _write(d / "bad.off", "hello\n"), "could not be read as OFF"),
    "empty_cloud": (lambda d: _save(d / "empty.npy", np.zeros((0, 3))), "empty"),
    "nan_cloud": (lambda d: _save(d / "nan.npy", _sphere_cloud(nan_row=5)), "NaN or infinite"),
    "inf_xyz": (lambda d: _write(d / "inf.xyz", "0 0 0\ninf 1 2\n" * 20), "NaN or infinite"),
    "collinear": (
        lambda d: _save(d / "line.npy", np.outer(np.arange(50.0), [0.001, 0.002, 0.0])),
        "collinear",
    ),
    "identical": (lambda d: _save(d / "same.npy", np.ones((50, 3)) * 0.01), "identical"),
    "too_few": (
        lambda d: _save(d / "few.npy", np.random.default_rng(0).random((10, 3)) * 0.1),
        "too few points",
    ),
    "bad_columns": (lambda d: _save(d / "four.npy", np.zeros((50, 4))), r"\(P, 3\).*\(P, 6\)"),
    "npz_keys": (lambda d: _savez(d / "keys.npz", xyz=np.zeros((50, 3))), "needs the key 'points'"),
    "zero_normals": (
        lambda d: _savez(d / "zn.npz", points=_sphere_cloud(), normals=np.zeros((64, 3))),
        "zero length",
    ),
    "normals_shape": (
        lambda d: _savez(d / "ns.npz", points=_sphere_cloud(), normals=np.ones((3, 3))),
        "shape of the points",
    ),
    "obj_face_out_of_range": (
        lambda d: _write(d / "far.obj", TRIANGLE + "f 1 2 9\n"),
        "far.obj line 4: face refers to vertex 9, but only 3 vertices are defined",
    ),
    "obj_face_vertex_0": (
        lambda d: _write(d / "zero.obj", TRIANGLE + "f 0 1 2\n"),
        "zero.obj line 4: face refers to vertex 0, but they are numbered from 1",
    ),
    "obj_face_counted_back": (
        lambda d: _write(d / "back.obj", TRIANGLE + "f 1 2 -4\n"),
        r"back.obj line 4: face refers to vertex -4 \(counted back.*only 3 vertices are defined before it",
    ),
    "obj_face_two_corners": (
        lambda d: _write(d / "two.obj", TRIANGLE + "f 1 2\n"),
        "two.obj line 4: expected a face 'f i j k' with at least 3 corners",
    ),
    "obj_face_word": (
        lambda d: _write(d / "word.obj", TRIANGLE + "f 1 2 three\n"),
        "word.obj line 4: face corner 'three' is not a vertex number",
    ),
    "obj_vertex_word": (
        lambda d: _write(d / "vword.obj", "v 0 0 0\nv 1 0 zz\nv 0 1 0\nf 1 2 3\n"),
        "vword.obj line 2: expected 'v x y z' with three numbers, got 'v 1 0 zz'",
    ),
    "obj_garbage_text": (
        lambda d: _write(d / "text.obj", "hello world\nthis is not a mesh\n"),
        "text.obj line 1: expected a Wavefront OBJ statement .*got 'hello world'",
    ),
    "obj_binary": (lambda d: _write_bytes(d / "bin.obj", bytes(range(256)) * 8), "not a text file"),
}

TRIANGLE = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\n"
"""Three OBJ vertex lines (lines 1-3)."""


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _sphere_cloud(nan_row: int | None = None) -> np.ndarray:
    cloud = trimesh.sample.sample_surface(sphere_mesh(), 64, seed=0)[0]
    if nan_row is not None:
        cloud[nan_row, 1] = np.nan
    return cloud


def _save(path: Path, array: np.ndarray) -> Path:
    np.save(path, array)
    return path


def _savez(path: Path, **arrays: np.ndarray) -> Path:
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_raises_a_clear_error(case: str, tmp_path: Path) -> None:
    make, message = BAD_INPUTS[case]
    path = make(tmp_path)
    with pytest.raises(ObjectLoadError, match=message) as error:
        load_object(path, cache_dir=None)
    assert isinstance(error.value, ValueError)
    assert path.name in str(error.value)


def test_obj_check_passes_valid_files(tmp_path: Path) -> None:
    """Face corners with texture coordinates and normals, counted back, forward references,
    comments and indented lines are all valid OBJ."""
    text = (
        "# a tetrahedron\nmtllib x.mtl\no tet\n  v 0 0 0\nv 0.05 0 0 # x\nv 0 0.05 0\nvt 0 0\nvn 0 0 1\n"
        "f 1/1/1 2//1 3/1\nf -3 -1 -2\nf 1 4 2\nv 0 0 0.05\ns off\nf 2 4 3\n"
    )
    check_obj_file(_write(tmp_path / "tet.obj", text))
    for path in sorted((REPO / "objects").glob("*.obj")):
        check_obj_file(path)


def test_resolve_object_names_a_missing_file_or_a_misspelt_demo(tmp_path: Path) -> None:
    assert resolve_object("mug") == REPO / "objects" / "mug.obj"
    mesh = _write(tmp_path / "mine.obj", TRIANGLE + "f 1 2 3\n")
    assert resolve_object(mesh) == mesh
    with pytest.raises(ObjectLoadError, match=r"no/such/file.obj: no such file \(it does not exist\)"):
        resolve_object("/no/such/file.obj")
    with pytest.raises(ObjectLoadError, match=r"is a folder"):
        resolve_object(tmp_path)
    with pytest.raises(
        ObjectLoadError,
        match=r"unknown object 'mugg': no demo object or file .*did you mean 'mug'.*sphere, box",
    ):
        resolve_object("mugg")


def test_scanned_mesh_with_holes_and_slivers_loads_with_a_warning(tmp_path: Path) -> None:
    mesh = sphere_mesh()
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[[3, 40, 41, 300, 777]] = False
    faces = mesh.faces[keep]
    sliver_vertex = len(mesh.vertices)
    vertices = np.vstack([mesh.vertices, mesh.vertices[faces[0, 0]] + [1e-7, 0.0, 0.0]])
    faces = np.vstack(
        [faces, [faces[0, 0], faces[0, 1], sliver_vertex], [faces[1, 0], faces[1, 0], faces[1, 1]]]
    )
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "scan.obj")
    with pytest.warns(NonWatertightMeshWarning, match="not watertight"):
        obj = load_object(tmp_path / "scan.obj", cache_dir=None)
    assert obj.mesh is not None
    probes = torch.tensor([[0.0, 0.0, 0.0], [0.02, 0.01, 0.0], [0.08, 0.0, 0.0], [0.0, -0.07, 0.02]])
    d = obj.signed_distance(probes.double()).numpy()
    assert d[0] < -0.04 and d[1] < -0.02 and d[2] > 0.02 and d[3] > 0.015
    assert np.mean(sphere_sdf(obj.points + 1e-3 * obj.normals) > 0) > 0.99


def test_millimetre_objects_warn_and_scale_fixes_them(tmp_path: Path) -> None:
    trimesh.creation.box(extents=(60.0, 40.0, 120.0)).export(tmp_path / "mm.obj")
    with pytest.warns(ObjectUnitsWarning, match=r"millimetres.*scale=0\.001"):
        load_object(tmp_path / "mm.obj", cache_dir=None, sdf=SdfGridConfig(resolution=8))
    obj = quiet_load(tmp_path / "mm.obj", scale=0.001, cache_dir=None, sdf=SdfGridConfig(resolution=8))
    np.testing.assert_allclose(obj.extent, [0.06, 0.04, 0.12])
    np.save(tmp_path / "mm.npy", obj.points * 1000.0)
    with pytest.warns(ObjectUnitsWarning):
        load_object(tmp_path / "mm.npy")
    with pytest.raises(ValueError, match="scale"):
        load_object(tmp_path / "mm.npy", scale=-1.0)


def test_extent_and_convex_hull(objects: dict[str, GraspObject]) -> None:
    for name in ("box", "box_cloud"):
        obj = objects[name]
        np.testing.assert_allclose(obj.extent, 2 * HALF, atol=2e-3)
        hull = obj.convex_hull
        assert hull.is_watertight and hull.volume > 0
        assert hull.volume == pytest.approx(np.prod(2 * HALF), rel=0.08)


def test_object_set_parsing(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    box_mesh().export(tmp_path / "meshes" / "a.obj")
    np.save(tmp_path / "b.npy", np.zeros((40, 3)))
    listed = _write(
        tmp_path / "set.txt",
        f"# my objects\n\nmeshes/a.obj   # a box\n  b.npy\n{tmp_path / 'meshes' / 'a.obj'}\n",
    )
    assert load_object_set(listed) == [
        tmp_path / "meshes" / "a.obj",
        tmp_path / "b.npy",
        tmp_path / "meshes" / "a.obj",
    ]
    broken = _write(tmp_path / "broken.txt", "meshes/a.obj\n# comment\nmeshes/missing.obj\n")
    with pytest.raises(ObjectLoadError, match=r"broken\.txt:3: 'meshes/missing\.obj' not found"):
        load_object_set(broken)
    with pytest.raises(ObjectLoadError, match=r":1: .*unsupported extension"):
        load_object_set(_write(tmp_path / "ext.txt", "a.doc\n"))
    with pytest.raises(ObjectLoadError, match="lists no objects"):
        load_object_set(_write(tmp_path / "empty.txt", "# nothing\n\n"))
    with pytest.raises(ObjectLoadError, match="no such object-set file"):
        load_object_set(tmp_path / "absent.txt")


def test_supported_extensions_are_listed() -> None:
    assert set(SUPPORTED_EXTENSIONS) == {".obj", ".stl", ".ply", ".off", ".glb", ".npy", ".npz", ".xyz"}


def demo_paths() -> list[Path]:
    return load_object_set(DEMO_SET) if DEMO_SET.is_file() else []


def test_demo_set_has_at_least_twelve_objects() -> None:
    assert len(demo_paths()) >= 12
    assert sum(path.stat().st_size for path in demo_paths()) < 2_000_000


@pytest.mark.parametrize("path", demo_paths(), ids=lambda path: path.stem)
def test_every_demo_object_loads(path: Path) -> None:
    # The default SDF cache (in the cache folder, goag.paths) makes reruns fast.
    obj = quiet_load(path, num_points=1024)
    assert obj.mesh is not None and obj.mesh.is_watertight
    assert len(obj.mesh.faces) <= 5000
    assert 0.02 <= float(obj.extent.max()) <= 0.20
    # Outward normals: a step along them leaves the object, a step against them enters it (except
    # where the object is thinner than the step, as at a cone's tip).
    step = 0.0015
    outside = obj.signed_distance(torch.from_numpy(obj.points + step * obj.normals).double())
    inside = obj.signed_distance(torch.from_numpy(obj.points - step * obj.normals).double())
    assert (outside > 0).double().mean() > 0.99 and (inside < 0).double().mean() > 0.95
    far = torch.tensor([[0.0, 0.0, 0.5]], dtype=torch.float64)
    assert obj.signed_distance(far).item() > 0.3


def test_cdist_nearest_search_matches_the_tree(objects: dict[str, GraspObject]) -> None:
    # The cdist search is what runs on accelerators; check it against the CPU k-d tree here.
    from goag.plan.objects import _nearest_by_cdist

    cloud = objects["sphere_cloud"]
    queries = torch.from_numpy(probe_points("sphere"))
    by_tree = cloud._nearest_sample(queries)
    by_cdist = _nearest_by_cdist(torch.from_numpy(cloud.points).double(), queries)
    picked = torch.from_numpy(cloud.points).double()
    torch.testing.assert_close(
        (queries - picked[by_cdist]).norm(dim=1), (queries - picked[by_tree]).norm(dim=1)
    )
    assert _nearest_by_cdist(picked, torch.zeros(0, 3, dtype=torch.float64)).shape == (0,)
