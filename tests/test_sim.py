"""The MuJoCo success test (goag.eval.sim): MJCF export, the protocol's verdicts, coupling, caching."""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
import yourdfpy

from goag.eval.sim import (
    GOAG_MJ_CLOSE,
    GOAG_MJ_CLOSE_TYPE,
    GOAG_MJ_REAL,
    GOAG_MJ_REAL_TYPE,
    GOAG_MJ_V1,
    GOAG_MJ_V1_REST,
    PROTOCOLS,
    GraspSimulator,
    HandSpec,
    PhysicsProtocol,
    build_mjcf,
    closing_signs,
    convex_decomposition,
    hand_spec,
    object_spec,
    simulate_grasp,
    simulate_many,
)
from goag.eval.sim.mjcf import compile_mjcf
from goag.hand.topology import default_taxonomy

# A palm plate and two opposing 2-link fingers closing in the xz plane; b1 mimics a1.
# Closed around a sphere of radius 3 cm centred 3.2 cm above the palm, the proximal links touch
# its sides at a1 ≈ 0.125 rad and the distal links its top at a2 ≈ 0.75 rad.
PINCH_URDF = """<?xml version="1.0"?>
<robot name="pinch">
  <link name="palm">
    <collision><origin xyz="0 0 -0.005"/><geometry><box size="0.1 0.04 0.01"/></geometry></collision>
  </link>
  <link name="a_prox"><collision><origin xyz="0 0 0.025"/><geometry><box size="0.012 0.02 0.05"/></geometry></collision></link>
  <link name="a_dist"><collision><origin xyz="0 0 0.0125"/><geometry><box size="0.012 0.02 0.025"/></geometry></collision></link>
  <link name="b_prox"><collision><origin xyz="0 0 0.025"/><geometry><box size="0.012 0.02 0.05"/></geometry></collision></link>
  <link name="b_dist"><collision><origin xyz="0 0 0.0125"/><geometry><box size="0.012 0.02 0.025"/></geometry></collision></link>
  <joint name="a1" type="revolute"><parent link="palm"/><child link="a_prox"/><origin xyz="0.04 0 0"/>
    <axis xyz="0 -1 0"/><limit lower="-0.5" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="a2" type="revolute"><parent link="a_prox"/><child link="a_dist"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 -1 0"/><limit lower="-0.5" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="b1" type="revolute"><parent link="palm"/><child link="b_prox"/><origin xyz="-0.04 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-0.5" upper="1.6" effort="1" velocity="1"/>
    <mimic joint="a1" multiplier="1.0" offset="0.0"/></joint>
  <joint name="b2" type="revolute"><parent link="b_prox"/><child link="b_dist"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/><limit lower="-0.5" upper="1.6" effort="1" velocity="1"/></joint>
</robot>
"""

CLOSED_Q = [0.14, 0.85, 0.85]  # a1, a2, b2: a few mm inside the sphere, so the servos squeeze
OPEN_Q = [-0.3, -0.3, -0.3]
DEEP_Q = [0.14, 1.3, 1.3]  # distal links ~13 mm inside the sphere


class UrdfHand:
    """The attributes of goag.Gripper that goag.eval.sim reads, from an inline URDF."""

    def __init__(
        self,
        urdf_text: str,
        palm_link: str,
        couplings: dict[str, tuple[str, float, float]] | None = None,
        locked: dict[str, float] | None = None,
        urdf_path: Path | None = None,
    ):
        self.name = "test-hand"
        self.urdf = yourdfpy.URDF.load(
            io.BytesIO(urdf_text.encode()), build_scene_graph=False, load_meshes=False
        )
        self.urdf_path = urdf_path
        self.palm_link = palm_link
        joints = self.urdf.robot.joints
        self.movable_joint_names = [j.name for j in joints if j.type != "fixed"]
        self.couplings = {
            j.name: (j.mimic.joint, float(j.mimic.multiplier or 1.0), float(j.mimic.offset or 0.0))
            for j in joints
            if j.mimic is not None
        }
        self.couplings.update(couplings or {})
        self.locked_joints = dict(locked or {})
        self.joint_names = [
            n for n in self.movable_joint_names if n not in self.couplings and n not in self.locked_joints
        ]

    def full_joint_values(self, q: np.ndarray) -> np.ndarray:
        out = []
        for row in np.atleast_2d(q):
            v = dict(zip(self.joint_names, row, strict=True))
            v.update(self.locked_joints)
            for follower, (leader, mult, off) in self.couplings.items():
                v[follower] = off + mult * v[leader]
            out.append([v[n] for n in self.movable_joint_names])
        return np.array(out)


def _sphere_pose(offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """T_object_palm with the sphere's centre 3.2 cm above the palm (plus ``offset`` in the palm frame)."""
    T = np.eye(4)
    T[:3, 3] = -(np.array([0.0, 0.0, 0.032]) + np.asarray(offset))
    return T


def _same(a, b) -> bool:
    """Equal results, wall time aside (NaN equals NaN: directions skipped after an early stop)."""
    fa, fb = dataclasses.asdict(a), dataclasses.asdict(b)
    del fa["wall_time"], fb["wall_time"]
    for key, x in fa.items():
        y = fb[key]
        if x is None or isinstance(x, str | bool):
            if x != y:
                return False
        elif not np.array_equal(np.asarray(x, dtype=float), np.asarray(y, dtype=float), equal_nan=True):
            return False
    return True


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("decomposition-cache")


@pytest.fixture(scope="module")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=0.03)


@pytest.fixture(scope="module")
def pinch() -> HandSpec:
    return hand_spec(UrdfHand(PINCH_URDF, "palm"))


@pytest.fixture(scope="module")
def sim(pinch, sphere, cache) -> GraspSimulator:
    return GraspSimulator(pinch, sphere, cache_dir=cache)


# Protocol ---------------------------------------------------------------------------------


def test_protocol_names_itself_and_its_constants():
    p = GOAG_MJ_V1
    text = p.describe()
    assert p.name == "goag-mj-v1" and text.startswith("goag-mj-v1")
    for piece in ("500 kg/m³", "friction 3", "2 cm", "5 mm", "+x, +y, +z, -x, -y, -z", "sequential"):
        assert piece in text
    assert p.settle_steps * p.timestep == pytest.approx(2.0)
    assert p.force_steps * p.timestep == pytest.approx(1.0)
    assert p.gravity == (0.0, 0.0, 0.0)
    for f in dataclasses.fields(PhysicsProtocol):
        assert getattr(p, f.name) is not None


# MJCF export ------------------------------------------------------------------------------


def test_hand_spec_follows_the_urdf(pinch):
    assert pinch.joint_names == ("a1", "a2", "b2")
    joints = pinch.joints
    assert joints["b1"].leader == "a1" and joints["a1"].leader is None
    np.testing.assert_allclose(joints["a1"].axis, [0, -1, 0])
    assert joints["a2"].limits == (-0.5, 1.6)
    bodies = {b.name: b for b in pinch.bodies}
    np.testing.assert_allclose(bodies["a_dist"].T_parent_body[:3, 3], [0, 0, 0.05])
    assert ("a_dist", "a_prox") in pinch.excluded_pairs and ("a_prox", "palm") in pinch.excluded_pairs
    full = pinch.full_values([0.2, 0.3, 0.4])
    assert full == {"a1": 0.2, "a2": 0.3, "b2": 0.4, "b1": 0.2}


def test_mjcf_has_servos_couplings_and_a_free_object(sim):
    m = sim.model
    assert m.nu == 3 and m.neq == 1 and m.nmocap == 1
    assert m.opt.gravity.tolist() == [0.0, 0.0, 0.0]
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert m.jnt_type[m.body_jntadr[obj]] == mujoco.mjtJoint.mjJNT_FREE
    volume = 4 / 3 * math.pi * 0.03**3
    assert m.body_mass[obj] == pytest.approx(500 * volume, rel=0.02)
    assert np.all(m.geom_friction[:, 0] == 3.0)


def test_palm_between_root_and_a_movable_joint_is_refused():
    with pytest.raises(ValueError, match="a1"):
        hand_spec(UrdfHand(PINCH_URDF, "a_prox"))


def test_locked_joints_are_baked_and_the_tree_rerooted():
    hand = UrdfHand(PINCH_URDF, "a_prox", locked={"a1": 0.3})
    spec = hand_spec(hand)
    assert spec.bodies[0].name == "a_prox" and "a1" not in spec.joints
    palm = next(b for b in spec.bodies if b.name == "palm")
    T_palm_aprox = np.linalg.inv(palm.T_parent_body)
    np.testing.assert_allclose(T_palm_aprox[:3, 3], [0.04, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        T_palm_aprox[:3, :3], trimesh.transformations.rotation_matrix(0.3, [0, -1, 0])[:3, :3]
    )
    compile_mjcf(build_mjcf(spec, None))


def test_meshes_become_convex_hulls_and_capsules_merge(tmp_path):
    mesh_file = tmp_path / "tip.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=0.01).export(mesh_file)
    urdf = f"""<?xml version="1.0"?>
<robot name="meshy">
  <link name="palm">
    <collision><geometry><cylinder radius="0.01" length="0.04"/></geometry></collision>
    <collision><origin xyz="0 0 0.02"/><geometry><sphere radius="0.01"/></geometry></collision>
    <collision><origin xyz="0 0 -0.02"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <link name="tip"><collision><origin xyz="0.05 0 0"/><geometry><mesh filename="{mesh_file.name}" scale="2 1 1"/></geometry></collision></link>
  <joint name="j" type="prismatic"><parent link="palm"/><child link="tip"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.02" effort="1" velocity="1"/></joint>
</robot>"""
    spec = hand_spec(UrdfHand(urdf, "palm", urdf_path=tmp_path / "meshy.urdf"))
    bodies = {b.name: b for b in spec.bodies}
    assert [g.kind for g in bodies["palm"].geoms] == ["capsule"]
    assert bodies["palm"].geoms[0].size == (0.01, 0.02)
    (tip,) = bodies["tip"].geoms
    assert tip.kind == "mesh" and tip.vertices is not None
    assert tip.vertices[:, 0].max() == pytest.approx(0.02, rel=1e-6)
    m = compile_mjcf(build_mjcf(spec, None))
    assert m.nmesh == 1 and spec.joints["j"].kind == "slide"


@pytest.mark.parametrize("name", ["allegro", "barrett", "shadow"])
def test_mjcf_builds_for_shipped_grippers(name, sphere, cache):
    from goag import Gripper

    gripper = Gripper.from_name(name)
    spec = hand_spec(gripper)
    sim = GraspSimulator(spec, sphere, cache_dir=cache)
    m = sim.model
    assert m.nu == len(gripper.joint_names)
    assert m.neq == len(gripper.couplings)
    assert m.njnt == len(gripper.movable_joint_names) - len(gripper.locked_joints) + 1
    open_q = gripper.open_q.numpy()
    far = np.eye(4)
    far[:3, 3] = [1.0, 0.0, 0.0]
    sim.reset(far, open_q)
    mujoco.mj_step(m, sim.data, 200)
    values = sim.joint_values()
    expected = spec.full_values(open_q)
    assert all(abs(values[k] - expected[k]) < 1e-2 for k in values)


# The test's verdicts ----------------------------------------------------------------------


def test_closed_hand_holds_a_sphere(sim):
    r = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    assert r.success and r.strict_success and r.stable
    assert r.max_displacement < 0.005
    assert r.initial_penetration < GOAG_MJ_V1.strict_penetration
    assert r.contacts >= 2
    assert len(r.displacement) == len(r.rotation) == 6
    assert not any(math.isnan(x) for x in r.displacement)


def test_open_hand_fails(sim):
    r = sim.simulate(_sphere_pose(), OPEN_Q)
    assert not r.success and not r.strict_success
    assert r.contacts == 0


def test_object_outside_the_hand_fails(sim):
    r = sim.simulate(_sphere_pose((0.2, 0.0, 0.0)), CLOSED_Q)
    assert not r.success
    assert r.max_displacement > GOAG_MJ_V1.max_displacement
    assert math.isnan(r.displacement[-1])  # stopped early


def test_same_grasp_same_result(sim, pinch, sphere, cache):
    first = sim.simulate(_sphere_pose(), CLOSED_Q)
    sim.simulate(_sphere_pose((0.2, 0.0, 0.0)), OPEN_Q)
    again = sim.simulate(_sphere_pose(), CLOSED_Q)
    fresh = GraspSimulator(pinch, sphere, cache_dir=cache).simulate(_sphere_pose(), CLOSED_Q)
    assert _same(first, again) and _same(first, fresh)


def test_mimic_coupling_holds_under_load(sim):
    sim.reset(_sphere_pose(), CLOSED_Q)
    mujoco.mj_step(sim.model, sim.data, GOAG_MJ_V1.settle_steps)
    q = sim.joint_values()
    assert abs(q["b1"] - q["a1"]) < 5e-3
    assert abs(q["a1"] - CLOSED_Q[0]) > 0.01  # the sphere pushes back, so the coupling is loaded


def test_extra_coupling_holds_in_free_space():
    hand = UrdfHand(PINCH_URDF, "palm", couplings={"b2": ("a2", 0.5, 0.1)})
    spec = hand_spec(hand)
    assert spec.joint_names == ("a1", "a2")
    sim = GraspSimulator(spec, None)
    sim.reset(np.eye(4), {"a1": 0.0, "a2": 0.0, "b1": 0.0, "b2": 0.0})
    for a, joint, _ in sim._actuators:
        sim.data.ctrl[a] = {"a1": 0.2, "a2": 0.8}[joint]
    mujoco.mj_step(sim.model, sim.data, 1000)
    q = sim.joint_values()
    assert q["a2"] == pytest.approx(0.8, abs=2e-3)
    assert q["b2"] == pytest.approx(0.1 + 0.5 * q["a2"], abs=2e-3)
    assert q["b1"] == pytest.approx(q["a1"], abs=2e-3)


def test_deep_penetration_fails_the_strict_test(sim):
    r = sim.simulate(_sphere_pose(), DEEP_Q)
    assert r.initial_penetration > GOAG_MJ_V1.strict_penetration
    assert not r.strict_success


def test_object_sunk_into_the_palm_is_flagged(sim):
    r = sim.simulate(_sphere_pose((0.0, 0.0, -0.012)), OPEN_Q)
    assert r.initial_penetration == pytest.approx(0.010, abs=1e-3)
    assert not r.strict_success


def test_reset_variant_runs(pinch, sphere, cache):
    p = GOAG_MJ_V1.replace(name="goag-mj-v1-reset", reset_between_directions=True)
    r = GraspSimulator(pinch, sphere, p, cache_dir=cache).simulate(_sphere_pose(), CLOSED_Q)
    assert r.success and r.protocol == "goag-mj-v1-reset"


def test_full_schedule_runs_eight_seconds(sim):
    r = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    assert r.simulated_time == pytest.approx(GOAG_MJ_V1.settle_time + 6 * GOAG_MJ_V1.force_time)
    early = sim.simulate(_sphere_pose((0.2, 0.0, 0.0)), CLOSED_Q)
    assert early.simulated_time < 3.0  # stopped in the first force direction


def test_a_recorded_run_has_the_same_verdict_and_replays_it(sim):
    plain = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    recorded = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False, record=True)
    assert plain.trajectory is None and _same(plain, dataclasses.replace(recorded, trajectory=None))
    t = recorded.trajectory
    assert t is not None and t.joint_names == tuple(sim.hand.joints)
    steps = round(recorded.simulated_time / GOAG_MJ_V1.check_interval)
    assert len(t.time) == steps + 1 and t.time[0] == 0.0
    assert t.time[-1] == pytest.approx(recorded.simulated_time)
    assert t.object_position.shape == (steps + 1, 3) and t.object_wxyz.shape == (steps + 1, 4)
    assert t.joint_values.shape == (steps + 1, len(t.joint_names))
    assert (np.diff(t.phase) >= 0).all() and t.phase[0] == -1 and t.phase[-1] == 5
    pushed = t.phase >= 0
    assert t.displacement[pushed].max() == pytest.approx(recorded.max_displacement, rel=1e-6)
    assert "trajectory" not in recorded.to_dict()
    slipped = sim.simulate(_sphere_pose((0.2, 0.0, 0.0)), CLOSED_Q, record=True).trajectory
    assert slipped is not None and slipped.displacement[-1] > GOAG_MJ_V1.max_displacement


def test_at_rest_shortcut_keeps_the_verdict_and_runs_less(sim, pinch, sphere, cache):
    assert GOAG_MJ_V1.quiescent_checks == 0 and GOAG_MJ_V1_REST.quiescent_checks == 5
    fast = GraspSimulator(pinch, sphere, GOAG_MJ_V1_REST, cache_dir=cache)
    full = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    short = fast.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    assert short.success and short.protocol == "goag-mj-v1-rest"
    assert short.simulated_time < 0.5 * full.simulated_time
    assert short.max_displacement == pytest.approx(full.max_displacement, abs=5e-4)
    assert "rested" in GOAG_MJ_V1_REST.describe() and "rested" not in GOAG_MJ_V1.describe()
    # A grasp that lets go is still followed until it crosses the threshold.
    miss = fast.simulate(_sphere_pose((0.2, 0.0, 0.0)), CLOSED_Q)
    assert not miss.success and miss.max_displacement > GOAG_MJ_V1.max_displacement


def test_hand_self_collision_can_be_switched_off(pinch, sphere, cache):
    p = GOAG_MJ_V1.replace(name="no-self-collision", hand_self_collision=False)
    m = GraspSimulator(pinch, sphere, p, cache_dir=cache).model
    hand = [
        g
        for g in range(m.ngeom)
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("hand/")
    ]
    obj = [g for g in range(m.ngeom) if g not in hand]
    assert hand and obj
    for a in hand:
        assert all(
            not (m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a])
            for b in hand
        )
        assert all(
            m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]
            for b in obj
        )


def test_bad_inputs_are_refused(sim):
    with pytest.raises(ValueError, match="entries"):
        sim.simulate(_sphere_pose(), [0.1, 0.2])
    with pytest.raises(ValueError, match="4, 4"):
        sim.simulate(np.eye(3), CLOSED_Q)


def test_simulate_grasp_reuses_the_scene(pinch, sphere, cache):
    from goag.eval.sim import physics

    a = simulate_grasp(pinch, sphere, _sphere_pose(), CLOSED_Q, cache_dir=cache)
    entries = len(physics._SIMULATORS)
    b = simulate_grasp(pinch, sphere, _sphere_pose(), CLOSED_Q, cache_dir=cache)
    assert len(physics._SIMULATORS) == entries and _same(a, b)


# Batches ----------------------------------------------------------------------------------


def test_simulate_many_in_process_matches_single_runs(sim, pinch, sphere, cache):
    poses = np.stack([_sphere_pose(), _sphere_pose((0.2, 0.0, 0.0))])
    qs = np.array([CLOSED_Q, CLOSED_Q])
    results = simulate_many(pinch, sphere, (poses, qs), workers=1, progress=False, cache_dir=cache)
    assert [r.success for r in results] == [True, False]
    assert _same(results[0], sim.simulate(poses[0], qs[0]))


@pytest.mark.slow
def test_simulate_many_pool_matches_in_process(pinch, sphere, cache):
    grasps = [(_sphere_pose(), CLOSED_Q), (_sphere_pose((0.2, 0.0, 0.0)), CLOSED_Q), (_sphere_pose(), OPEN_Q)]
    pooled = simulate_many(pinch, [sphere] * 3, grasps, workers=2, progress=False, cache_dir=cache)
    local = simulate_many(pinch, sphere, grasps, workers=1, progress=False, cache_dir=cache)
    assert all(_same(a, b) for a, b in zip(pooled, local, strict=True))


def test_ray_missing_says_how_to_install(pinch, sphere, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ImportError, match=r"pip install goag\[ray\]"):
        simulate_many(pinch, sphere, [(_sphere_pose(), CLOSED_Q)], ray_address="auto", progress=False)


# Decomposition ----------------------------------------------------------------------------


def test_convex_object_is_its_own_part_and_cached(sphere, tmp_path):
    dec = convex_decomposition(sphere, cache_dir=tmp_path)
    assert dec.method == "convex" and len(dec) == 1
    assert (tmp_path / f"{dec.key}.npz").is_file()
    again = convex_decomposition(sphere, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.parts[0][0], dec.parts[0][0])


def test_demo_objects_decompositions_are_shipped(tmp_path, monkeypatch):
    """Issue 28: the first physics test of the mug spent 12.6 s in CoACD, on every machine."""
    import goag.eval.sim.decomposition as decomposition
    from goag.paths import OBJECTS_ROOT
    from goag.plan.objects import load_object, load_object_set

    def no_coacd(*args, **kwargs):
        raise AssertionError("CoACD ran for a demo object")

    monkeypatch.setattr(decomposition, "_run_coacd", no_coacd)
    monkeypatch.setattr(decomposition, "_coacd_version", lambda: "another version")
    p = GOAG_MJ_V1
    for path in load_object_set(OBJECTS_ROOT / "demo.txt"):
        mesh = load_object(path).mesh
        dec = convex_decomposition(
            mesh, threshold=p.coacd_threshold, max_parts=p.coacd_max_parts, cache_dir=tmp_path
        )
        assert dec.method in ("convex", "coacd"), path.name
    assert len(list(decomposition.SHIPPED_DIR.glob("*.npz"))) == 6


def _ring() -> trimesh.Trimesh:
    return trimesh.creation.annulus(r_min=0.02, r_max=0.035, height=0.03, sections=24)


def test_coacd_timeout_falls_back_to_the_hull_says_so_and_is_not_cached(tmp_path):
    from goag.eval.sim.decomposition import DecompositionWarning

    ring = _ring()
    assert not ring.is_convex
    with pytest.warns(DecompositionWarning, match="convex hull: CoACD ran over"):
        dec = convex_decomposition(ring, timeout=0.001, cache_dir=tmp_path)
    assert dec.method == "convex_hull" and len(dec) == 1 and "CoACD" in dec.note
    # A time-out depends on the machine's load: the next call must try CoACD again.
    assert not list(tmp_path.glob("*.npz"))
    spec = object_spec(ring, decomposition=dec)
    assert spec.mass == pytest.approx(500 * ring.volume)


def test_a_cached_time_out_is_computed_again(tmp_path, monkeypatch):
    import goag.eval.sim.decomposition as decomposition

    ring = _ring()
    key, _ = decomposition._keys(ring, 0.05, 16, 0)
    stale = decomposition.ConvexDecomposition(
        (decomposition._hull_part(ring),), "convex_hull", key, "CoACD ran over 120 s"
    )
    decomposition._save(tmp_path / f"{key}.npz", stale)
    parts = ((np.asarray(ring.vertices[:8]), np.asarray(ring.faces[:4])),) * 2
    monkeypatch.setattr(decomposition, "_run_coacd", lambda *args, **kwargs: parts)
    dec = convex_decomposition(ring, cache_dir=tmp_path)
    assert dec.method == "coacd" and len(dec) == 2
    assert convex_decomposition(ring, cache_dir=tmp_path).method == "coacd"  # cached this time


@pytest.mark.slow
def test_coacd_splits_a_ring(tmp_path):
    dec = convex_decomposition(_ring(), timeout=60, cache_dir=tmp_path)
    assert dec.method == "coacd" and 2 <= len(dec) <= GOAG_MJ_V1.coacd_max_parts


@pytest.mark.slow
def test_simulate_many_from_an_unguarded_script_says_what_to_fix(tmp_path, cache):
    # Spawned workers re-import the main module: a script without a __main__ guard starts
    # simulate_many again inside each worker. That must end in an error that names the fix.
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(
        "import numpy as np, trimesh\n"
        "from goag.eval.sim import simulate_many\n"
        "sphere = trimesh.creation.icosphere(radius=0.03)\n"
        "grasps = [(np.eye(4), np.zeros(4))] * 4\n"
        f"simulate_many('barrett', sphere, grasps, workers=2, progress=False, cache_dir={str(cache)!r})\n"
    )
    run = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).parents[1],
    )
    assert run.returncode != 0
    assert 'if __name__ == "__main__":' in run.stderr
    assert "GoagError" in run.stderr


# goag-mj-close: boxes between the straight fingers' proximal links (inner faces at x ±34 mm, box z
# 20-50 mm). The planner stops a finger on the surface to within a millimetre: 0.5 mm off each side
# stands for that (at exactly zero distance MuJoCo's soft contacts already press a little); the
# other box is 2 cm short of each finger. In PINCH_URDF b1 mimics a1, which turns both fingers: the
# closing rule holds such a joint, so these tests use the pinch with four independent joints.
SPLIT_PINCH_URDF = PINCH_URDF.replace('<mimic joint="a1" multiplier="1.0" offset="0.0"/>', "")


@pytest.fixture(scope="module")
def pinch_closing() -> HandSpec:
    return hand_spec(UrdfHand(SPLIT_PINCH_URDF, "palm"))


def _box(half_width: float, x: float = 0.0) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(2 * half_width, 0.02, 0.03))
    box.apply_translation((x, 0.0, 0.035))
    return box


STRAIGHT_Q = [0.0, 0.0, 0.0, 0.0]  # a1, a2, b1, b2


def test_closing_protocol_opens_then_aims_past_the_plan(pinch_closing, cache):
    sim = GraspSimulator(pinch_closing, _box(0.034), GOAG_MJ_CLOSE, cache_dir=cache)
    targets = sim.close_start(np.eye(4), [0.2, 0.4, 0.2, 0.4])
    # Every link moves towards the box by going up: outer = Q* + 0.25 (lower - Q*), inner = Q* +
    # 0.15 (upper - Q*).
    assert set(targets) == {"a1", "a2", "b1", "b2"}
    assert targets["a1"] == pytest.approx((0.2 + 0.25 * (-0.5 - 0.2), 0.2 + 0.15 * (1.6 - 0.2)))
    assert targets["b2"] == pytest.approx((0.4 + 0.25 * (-0.5 - 0.4), 0.4 + 0.15 * (1.6 - 0.4)))


def test_closing_signs_follow_the_object(pinch_closing, cache):
    """The sign is chosen per grasp: with the box outside finger a, finger a closes outwards onto it."""
    sim = GraspSimulator(pinch_closing, _box(0.01, x=0.07), GOAG_MJ_CLOSE, cache_dir=cache)
    q = [0.2, 0.4, 0.2, 0.4]
    targets = sim.close_start(np.eye(4), q)
    assert targets["a1"][1] < 0.2 < targets["a1"][0]  # towards the lower limit, opened upwards
    assert targets["a2"][1] < 0.4 and targets["b1"][1] > 0.2
    # The same box seen from a palm turned half a turn about z lies outside finger b instead.
    turned = np.diag([-1.0, -1.0, 1.0, 1.0])
    flipped = sim.close_start(turned, q)
    assert flipped["b1"][1] < 0.2 and flipped["a1"][1] > 0.2


def test_a_revolute_joint_turning_two_fingers_is_held(pinch, cache):
    """a1 turns both fingers (b1 mimics it), like the Barrett's spread: it stays at Q*."""
    sim = GraspSimulator(pinch, _box(0.034), GOAG_MJ_CLOSE, cache_dir=cache)
    assert set(sim.close_start(np.eye(4), [0.2, 0.4, 0.4])) == {"a2", "b2"}


def test_a_twist_joint_is_held_and_a_slide_closes_its_jaws():
    """A link along its joint's axis only spins (held); two mimicking jaws that slide towards the
    object close together."""
    urdf = """<?xml version="1.0"?>
<robot name="jaws">
  <link name="palm"><collision><geometry><box size="0.1 0.02 0.01"/></geometry></collision></link>
  <link name="roll"><collision><origin xyz="0 0 0.01"/><geometry><box size="0.01 0.01 0.02"/></geometry></collision></link>
  <link name="left"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.02 0.04"/></geometry></collision></link>
  <link name="right"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.02 0.04"/></geometry></collision></link>
  <joint name="twist" type="revolute"><parent link="palm"/><child link="roll"/><origin xyz="0 0.03 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="l" type="prismatic"><parent link="palm"/><child link="left"/><origin xyz="0.04 0 0"/>
    <axis xyz="-1 0 0"/><limit lower="0" upper="0.03" effort="1" velocity="1"/></joint>
  <joint name="r" type="prismatic"><parent link="palm"/><child link="right"/><origin xyz="-0.04 0 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.03" effort="1" velocity="1"/><mimic joint="l"/></joint>
</robot>"""
    spec = hand_spec(UrdfHand(urdf, "palm"))
    values = spec.full_values({"twist": 0.2, "l": 0.01})
    assert closing_signs(spec, values, np.array([0.0, 0.0, 0.04])) == {"twist": 0, "l": 1}
    # With the object beyond the left jaw the two jaws would go different ways: held.
    assert closing_signs(spec, values, np.array([0.08, 0.0, 0.04]))["l"] == 0


@pytest.mark.parametrize(
    ("name", "held", "closing"),
    [
        ("allegro", {"joint_0.0", "joint_4.0", "joint_8.0", "joint_13.0"}, {"joint_12.0"}),
        ("barrett", {"bh_j11_joint"}, {"bh_j12_joint", "bh_j22_joint", "bh_j32_joint"}),
        ("shadow", set(), {"FFJ4", "MFJ4", "RFJ4", "LFJ4", "LFJ5", "THJ5"}),
    ],
)
def test_closing_rule_holds_the_joints_dro_grasp_holds(name, held, closing):
    """On the shipped hands the derived rule holds what DRO-Grasp's controller lists per hand (the
    Allegro's first joints and joint_13.0, the Barrett's spread; the Shadow's wrist is locked) and
    closes the rest, the Shadow's spreads included, with the object in front of the palm."""
    from goag import Gripper

    gripper = Gripper.from_name(name)
    spec = hand_spec(gripper)
    q = gripper.lower + 0.3 * (gripper.upper - gripper.lower)
    centre = np.asarray(gripper.config.palm_center) + 0.06 * gripper.palm_normal
    signs = closing_signs(spec, spec.full_values(q.numpy()), centre)
    assert {j for j, s in signs.items() if s == 0} == held
    assert closing <= {j for j, s in signs.items() if s != 0}


def test_fingers_stopping_on_the_surface_hold_only_when_the_hand_closes(pinch_closing, cache):
    box = _box(0.0335)
    held = GraspSimulator(pinch_closing, box, GOAG_MJ_V1, cache_dir=cache).simulate(np.eye(4), STRAIGHT_Q)
    closed = GraspSimulator(pinch_closing, box, GOAG_MJ_CLOSE, cache_dir=cache).simulate(
        np.eye(4), STRAIGHT_Q
    )
    assert not held.success
    assert closed.strict_success, closed
    assert closed.protocol == "goag-mj-close"


def test_fingers_short_of_the_object_fail_both_protocols(pinch_closing, cache):
    box = _box(0.014)
    for protocol in (GOAG_MJ_V1, GOAG_MJ_CLOSE):
        result = GraspSimulator(pinch_closing, box, protocol, cache_dir=cache).simulate(np.eye(4), STRAIGHT_Q)
        assert not result.success, protocol.name


def test_strict_closing_judges_the_planned_penetration(pinch_closing, sphere, cache):
    result = GraspSimulator(pinch_closing, sphere, GOAG_MJ_CLOSE, cache_dir=cache).simulate(
        _sphere_pose(), [0.14, 1.3, 0.14, 1.3]
    )
    assert result.initial_penetration > GOAG_MJ_CLOSE.strict_penetration
    assert not result.strict_success


# goag-mj-close-type: only the grasp type's fingers close ------------------------------------


def test_type_closings_are_the_closing_protocols_with_only_the_types_joints_closing():
    assert (GOAG_MJ_CLOSE_TYPE.name, GOAG_MJ_REAL_TYPE.name) == ("goag-mj-close-type", "goag-mj-real-type")
    for base, typed in [(GOAG_MJ_CLOSE, GOAG_MJ_CLOSE_TYPE), (GOAG_MJ_REAL, GOAG_MJ_REAL_TYPE)]:
        assert typed == base.replace(name=typed.name, close_type_only=True) and not base.close_type_only
        assert PROTOCOLS[typed.name] is typed and typed.type_closing() is typed
        assert "Only the joints that the grasp's type closes close" in typed.describe()
        assert "type closes" not in base.describe()
    with pytest.raises(ValueError, match="does not close the hand"):
        GOAG_MJ_V1.type_closing()
    with pytest.raises(ValueError, match="needs a closing controller"):
        GOAG_MJ_V1.replace(name="x", close_type_only=True)


def test_a_joint_outside_the_type_is_held_while_the_types_joints_close(tiny_hand, cache):
    """The tiny hand around a bead in front of finger1, asked for f34 (finger1 and the thumb): under
    goag-mj-close-type finger2's joint stays at Q* through the grasp phase while finger1's closes;
    goag-mj-close, and a grasp with no type, open and close finger2 as before."""
    hand = hand_spec(tiny_hand)
    pinch = default_taxonomy(tiny_hand).closing_joints("f34").numpy()
    held, closing = hand.joint_names.index("finger2_j1"), hand.joint_names.index("finger1_j1")
    assert not pinch[held] and pinch[closing]
    bead = trimesh.creation.icosphere(subdivisions=2, radius=0.015)  # y from -5 to 25 mm: clear of finger2
    T = np.eye(4)
    T[:3, 3] = (-0.045, -0.01, -0.08)  # the bead 2 mm from finger1 at Q*, 19 mm from finger2
    q = np.full(len(hand.joint_names), 0.3)
    typed = GraspSimulator(hand, bead, GOAG_MJ_CLOSE_TYPE, cache_dir=cache)
    whole = GraspSimulator(hand, bead, GOAG_MJ_CLOSE, cache_dir=cache)
    every = set(whole.close_start(T, q))
    assert {"finger1_j1", "finger2_j1"} <= every
    assert set(whole.close_start(T, q, pinch)) == every == set(typed.close_start(T, q))
    assert set(typed.close_start(T, q, pinch)) == every - {"finger2_j1"}

    run = typed.simulate(T, q, record=True, closing_joints=pinch)
    assert run.trajectory is not None
    grasping = run.trajectory.phase == -1
    values = run.trajectory.joint_values[grasping]
    names = run.trajectory.joint_names
    finger2, finger1 = values[:, names.index("finger2_j1")], values[:, names.index("finger1_j1")]
    assert np.abs(finger2 - 0.3).max() < 1e-3
    assert finger1[0] == pytest.approx(0.3 - 0.25 * 0.3) and finger1.max() - finger1[0] > 0.05
    wrapped = whole.simulate(T, q, record=True, closing_joints=pinch).trajectory
    untyped = typed.simulate(T, q, record=True).trajectory
    for trajectory in (wrapped, untyped):
        assert trajectory is not None
        assert trajectory.joint_values[0, names.index("finger2_j1")] == pytest.approx(0.3 - 0.25 * 0.3)
    with pytest.raises(ValueError, match="closing_joints must be"):
        typed.simulate(T, q, closing_joints=pinch[:2])


def test_simulate_many_hands_each_grasp_its_types_joints(tiny_hand, cache, monkeypatch):
    hand = hand_spec(tiny_hand)
    pinch = default_taxonomy(tiny_hand).closing_joints("f34").numpy()
    seen: list[object] = []
    original = GraspSimulator.simulate

    def spy(self, T, q, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(kwargs.get("closing_joints"))
        return original(self, T, q, **kwargs)

    monkeypatch.setattr(GraspSimulator, "simulate", spy)
    bead = trimesh.creation.icosphere(subdivisions=2, radius=0.015)
    T = np.eye(4)
    T[:3, 3] = (-0.045, -0.01, -0.08)
    grasps = [(T, np.full(len(hand.joint_names), 0.3))] * 3
    kwargs = dict(workers=1, progress=False, cache_dir=cache)
    simulate_many(hand, bead, grasps, GOAG_MJ_CLOSE_TYPE, closing_joints=[pinch, None, ~pinch], **kwargs)
    assert [None if m is None else m.tolist() for m in seen] == [pinch.tolist(), None, (~pinch).tolist()]
    with pytest.raises(ValueError, match="2 closing_joints rows for 3 grasps"):
        simulate_many(hand, bead, grasps, GOAG_MJ_CLOSE_TYPE, closing_joints=[pinch, None], **kwargs)


# goag-mj-real and the rotation ------------------------------------------------------------


def test_real_protocol_is_the_closing_one_at_low_friction_with_a_rotation_limit():
    assert (GOAG_MJ_REAL.friction, GOAG_MJ_REAL.max_rotation) == (0.6, pytest.approx(math.radians(15)))
    assert (GOAG_MJ_REAL.close_outer, GOAG_MJ_REAL.close_inner) == (0.25, 0.15)
    assert math.isinf(GOAG_MJ_V1.max_rotation) and math.isinf(GOAG_MJ_CLOSE.max_rotation)
    unchanged = {"name", "friction", "torsional_friction", "max_rotation"}
    for f in dataclasses.fields(PhysicsProtocol):
        if f.name not in unchanged:
            assert getattr(GOAG_MJ_REAL, f.name) == getattr(GOAG_MJ_CLOSE, f.name), f.name
    text = GOAG_MJ_REAL.describe()
    assert "friction 0.6" in text and "rotation from the settled orientation ≤ 15°" in text
    assert "rotation" not in GOAG_MJ_V1.describe().split("Success:")[1].split(";")[0]
    assert PROTOCOLS["goag-mj-real"] is GOAG_MJ_REAL


def test_rotation_is_recorded_and_a_rotation_limit_can_fail_a_grasp(sim, pinch, sphere, cache):
    r = sim.simulate(_sphere_pose(), CLOSED_Q, early_stop=False)
    assert 0.0 < r.max_rotation == max(r.rotation) and math.isfinite(r.settle_rotation)
    assert r.max_rotation < math.radians(15)
    stiff = GOAG_MJ_V1.replace(name="no-turning", max_rotation=r.max_rotation / 2)
    turned = GraspSimulator(pinch, sphere, stiff, cache_dir=cache).simulate(_sphere_pose(), CLOSED_Q)
    assert r.success and not turned.success and turned.max_displacement < GOAG_MJ_V1.max_displacement


# Simulator errors -------------------------------------------------------------------------


def test_a_mujoco_fatal_error_fails_that_grasp_only(sim, monkeypatch):
    """MuJoCo's FatalError inside one grasp (here raised by a patched step for the grasp whose
    palm sits 0.5 m out) is that grasp's error; the grasps around it are unaffected."""
    from goag.eval.sim import physics

    real_step = mujoco.mj_step

    def step(m, d, nstep=1):
        if d.mocap_pos[0, 0] > 0.4:
            raise mujoco.FatalError("mj_makeFrame: xaxis of contact frame undefined")
        real_step(m, d, nstep)

    before = sim.simulate(_sphere_pose(), CLOSED_Q)
    monkeypatch.setattr(physics.mujoco, "mj_step", step)
    far = np.eye(4)
    far[0, 3] = 0.5
    results = sim.simulate_batch(np.stack([_sphere_pose(), far, _sphere_pose()]), np.array([CLOSED_Q] * 3))
    assert results[1].error == "FatalError: mj_makeFrame: xaxis of contact frame undefined"
    assert not results[1].success and not results[1].strict_success and not results[1].stable
    assert all(_same(before, r) and r.error is None for r in (results[0], results[2]))
    many = simulate_many(sim.hand, sim.object, [(far, CLOSED_Q)], workers=1, progress=False)
    assert many[0].error is not None and "FatalError" in many[0].error


def test_a_diverging_scene_is_an_error_not_a_verdict(pinch, sphere, cache):
    broken = GraspSimulator(pinch, sphere, cache_dir=cache)
    broken.model.body_inertia[broken._obj_body] = math.nan
    r = broken.simulate(_sphere_pose(), CLOSED_Q)
    assert not r.success and not r.stable
    assert r.error is not None and r.error.startswith("diverged at t = "), r.error
    assert r.to_dict()["error"] == r.error
