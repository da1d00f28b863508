"""Link-against-link penetration of the hand (crossed fingers): the planner's test
(`Gripper.pair_penetration`) against MuJoCo's on the simulator's collision geometry
(`goag.eval.sim.self_penetration`), and the ranking's measure (`Gripper.crossing_depth`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from goag.eval.sim import hand_spec, self_penetration
from goag.plan.ranking import SELF_PENETRATION_LIMIT

SHIPPED = ("allegro", "barrett", "shadow")


def _crossed_allegro(gripper):
    """Index and middle finger bent half way and spread towards each other: they cross."""
    q = gripper.open_q.clone()
    for joint, value in {"joint_0.0": -0.3, "joint_4.0": 0.3, "joint_1.0": 0.6, "joint_5.0": 0.6}.items():
        q[gripper.joint_names.index(joint)] = value
    return gripper.clamp_q(q[None])


def _planner_pairs(gripper, q: torch.Tensor) -> dict[tuple[str, str], float]:
    depth = gripper.pair_penetration(q, gripper.collision_pairs)[0]
    names = gripper.link_names
    return {
        tuple(sorted((names[i], names[j]))): float(d)
        for (i, j), d in zip(gripper.collision_pairs, depth.tolist(), strict=True)
        if d > SELF_PENETRATION_LIMIT
    }


def test_crossed_fingers_are_seen_by_the_planner_and_the_simulator(load_gripper) -> None:
    gripper = load_gripper("allegro")
    spec = hand_spec(gripper)
    crossed = _crossed_allegro(gripper)
    planner = _planner_pairs(gripper, crossed)
    mujoco = {
        k: v
        for k, v in self_penetration(spec, [spec.full_values(crossed[0].numpy())])[0].items()
        if v > SELF_PENETRATION_LIMIT
    }
    # The distal links of index and middle finger overlap by centimetres in both.
    assert planner.get(("link_3.0", "link_7.0"), 0.0) > 0.005
    assert mujoco.get(("link_3.0", "link_7.0"), 0.0) > 0.005
    assert set(planner) <= set(mujoco)
    # Only index against middle finger.
    assert all(pair[0] in {f"link_{k}.0" for k in (1, 2, 3)} | {"link_3.0_tip"} for pair in mujoco)
    # The open hand touches nowhere, in either.
    assert not _planner_pairs(gripper, gripper.open_q[None])
    assert not self_penetration(spec, [spec.full_values(gripper.open_q.numpy())])[0]


@pytest.mark.parametrize("name", SHIPPED)
def test_planner_and_simulator_agree_on_which_random_hands_cross(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    spec = hand_spec(gripper)
    q = gripper.sample_q(100, torch.Generator().manual_seed(0))
    planner = (
        gripper.pair_penetration(q, gripper.collision_pairs).amax(dim=1).numpy() > SELF_PENETRATION_LIMIT
    )
    depths = self_penetration(spec, [spec.full_values(row.numpy()) for row in q])
    mujoco = np.array([max(d.values(), default=0.0) > SELF_PENETRATION_LIMIT for d in depths])
    assert mujoco.any() and not mujoco.all()  # the sample holds both kinds
    assert (planner == mujoco).mean() >= 0.95


# A Shadow grasp planned on the scanned hammer: the index tip pressed 2.1 mm into the thumb tip.
_SHADOW_TIPS_CROSSED = [
    -0.0656, 0.8659, 0.9580, 0.0476, 0.9400, 1.4933, 0.0, 0.6450, 0.5529,
    0.2390, 0.0, 0.5576, 0.6352, -0.2112, 0.8510, 0.2094, 0.6981, 0.9744,
]  # fmt: skip


def test_the_ranking_reads_the_penetration_depth_of_crossed_fingertips(load_gripper) -> None:
    """Two rounded fingertips cutting a little into each other: the ranking's depth is the hulls'
    penetration depth, bracketed without MuJoCo by the deepest of dense surface samples of one tip
    in the other (a lower bound) and the least overlap along the hulls' face normals (an upper bound).
    """
    gripper = load_gripper("shadow")
    q = torch.tensor([_SHADOW_TIPS_CROSSED])
    assert gripper.simulated_collisions is not None  # MuJoCo's model, not the sample test
    depth = float(gripper.crossing_depth(q)[0])
    assert depth > SELF_PENETRATION_LIMIT
    poses = gripper.link_poses(q)[0].double().numpy()
    tips = []
    for name in ("ffdistal", "thdistal"):
        hull = gripper.link_meshes[name].convex_hull
        hull.apply_transform(poses[gripper.link_index(name)])
        tips.append(hull)

    def sample_depth(src: trimesh.Trimesh, dst: trimesh.Trimesh) -> float:
        points = np.concatenate([trimesh.sample.sample_surface(src, 40000, seed=0)[0], src.vertices])
        offset = np.einsum("fi,fi->f", dst.face_normals, dst.triangles[:, 0])
        return float((offset - points @ dst.face_normals.T).min(axis=1).max())

    lower = max(sample_depth(tips[0], tips[1]), sample_depth(tips[1], tips[0]))
    axes = np.concatenate([tips[0].face_normals, tips[1].face_normals])
    a, b = tips[0].vertices @ axes.T, tips[1].vertices @ axes.T
    upper = float(np.minimum(a.max(0) - b.min(0), b.max(0) - a.min(0)).min())
    assert lower - 1e-5 <= depth <= upper + 1e-5
    assert upper - lower < 0.0005  # the bracket is tight here, so the check means something
    # The open hand: nothing crosses.
    assert gripper.crossing_depth(gripper.open_q[None])[0] == 0.0


@pytest.mark.parametrize("name", ("barrett", "shadow"))
def test_planner_solids_of_mesh_links_are_the_simulator_hulls(name: str, load_gripper) -> None:
    """A link made of one collision mesh is, for the planner, the convex hull MuJoCo collides."""
    import trimesh

    gripper = load_gripper(name)
    checked = 0
    for body in hand_spec(gripper).bodies:
        if len(body.geoms) != 1 or body.geoms[0].kind != "mesh" or body.name not in gripper.link_meshes:
            continue
        geom = body.geoms[0]
        vertices = geom.vertices @ geom.T_body_geom[:3, :3].T + geom.T_body_geom[:3, 3]
        hull = trimesh.convex.convex_hull(vertices)
        solid = gripper.link_meshes[body.name]
        assert solid.volume == pytest.approx(hull.volume, rel=1e-4), body.name
        assert np.abs(solid.bounds - hull.bounds).max() < 1e-6, body.name
        checked += 1
    assert checked >= 3


def test_hull_clearance_is_the_depth_inside_and_a_lower_bound_outside(tiny_hand):
    # For a convex hull, an inside point's depth is its distance to the nearest face plane.
    link = tiny_hand.link_index("finger1_distal")
    hull = tiny_hand.link_meshes["finger1_distal"].convex_hull
    rng = np.random.default_rng(0)
    lo, hi = hull.bounds
    x = rng.uniform(lo - 0.01, hi + 0.01, size=(400, 3))
    truth = -trimesh.proximity.signed_distance(hull, x)  # trimesh: positive inside
    pose = torch.eye(4)
    pose[:3, 3] = torch.tensor([0.1, -0.2, 0.05])
    points = torch.as_tensor(x + pose[:3, 3].numpy(), dtype=torch.float32)
    value = np.array(
        [
            tiny_hand.hull_clearance(
                pose[None], torch.tensor([link]), points[i : i + 1], torch.zeros(1, dtype=torch.long)
            )[0]
            for i in range(len(x))
        ]
    )
    inside = truth < 0
    assert inside.sum() > 20 and (~inside).sum() > 20
    np.testing.assert_allclose(value[inside], truth[inside], atol=1e-5)
    assert (value[~inside] <= truth[~inside] + 1e-5).all() and (value[~inside] > 0).all()
    # Several links at once, points grouped by owner; a link without points is +inf.
    both = tiny_hand.hull_clearance(
        pose[None].expand(3, 4, 4),
        torch.tensor([link, link, 0]),
        points[:10],
        torch.tensor([0] * 5 + [1] * 5),
    )
    assert both[0] == pytest.approx(value[:5].min(), abs=1e-6) and both[1] == pytest.approx(
        value[5:10].min(), abs=1e-6
    )
    assert both[2] == float("inf")


def test_hull_clearance_within_a_bound_is_exact_below_it(load_gripper) -> None:
    # A hull with more planes than the first pass screens with: points that the screen puts
    # beyond ``exact_within`` must truly lie beyond it, and every value at or below it is exact.
    gripper = load_gripper("shadow")
    _, planes = gripper._collision_geometry
    real = (planes[:, :, :3].norm(dim=2) > 0).sum(dim=1)
    link = int(real.argmax())
    name = gripper.link_names[link]
    assert real[link] > 2 * gripper._screening_planes[0].shape[1]
    lo, hi = gripper.link_meshes[name].convex_hull.bounds
    rng = np.random.default_rng(1)
    points = torch.as_tensor(rng.uniform(lo - 0.01, hi + 0.01, size=(3000, 3)), dtype=torch.float32)
    pose = torch.eye(4)[None].expand(len(points), 4, 4)
    links = torch.full((len(points),), link)
    owner = torch.arange(len(points))
    full = gripper.hull_clearance(pose, links, points, owner)
    within = 0.003
    screened = gripper.hull_clearance(pose, links, points, owner, exact_within=within)
    below = full <= within
    assert below.sum() > 100 and (~below).sum() > 100
    assert torch.equal(screened[below], full[below])
    assert (screened[~below] > within).all() and (screened[~below] <= full[~below]).all()


@pytest.mark.parametrize("coarse", [True, False])
def test_pair_witness_positive_only_keeps_every_positive_depth(coarse: bool, load_gripper) -> None:
    # Random Shadow hands, every link pair: where a pair penetrates, the screened search finds
    # the same depth, point and plane; elsewhere it reports a bound that is at most 0.
    gripper = load_gripper("shadow")
    q = gripper.sample_q(200, torch.Generator().manual_seed(3))
    poses = gripper.link_poses(q)
    pairs = torch.tensor(gripper.collision_pairs)
    rows = torch.arange(len(q)).repeat_interleave(len(pairs))
    a, b = pairs[:, 0].repeat(len(q)), pairs[:, 1].repeat(len(q))
    full = gripper.pair_penetration_witness(poses[rows, a], poses[rows, b], a, b, coarse)
    screened = gripper.pair_penetration_witness(
        poses[rows, a], poses[rows, b], a, b, coarse, positive_only=True
    )
    inside = full.depth > 0
    assert 20 < inside.sum() < 0.5 * len(inside)
    assert torch.equal(screened.depth[inside], full.depth[inside])
    assert torch.equal(screened.point[inside], full.point[inside])
    assert torch.equal(screened.plane[inside], full.plane[inside])
    assert (screened.depth[~inside] <= 0).all() and (
        screened.depth[~inside] >= full.depth[~inside] - 1e-6
    ).all()


_WRISTED_URDF = """<?xml version="1.0"?>
<robot name="wristed">
  <link name="forearm"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <link name="palm"><collision><origin xyz="0 0 0.01"/><geometry><box size="0.08 0.02 0.02"/></geometry></collision></link>
  <link name="f1"><collision><origin xyz="0 0 0.025"/><geometry><box size="0.012 0.02 0.05"/></geometry></collision></link>
  <link name="f2"><collision><origin xyz="0 0 0.025"/><geometry><box size="0.012 0.02 0.05"/></geometry></collision></link>
  <joint name="wrist" type="revolute"><parent link="forearm"/><child link="palm"/><origin xyz="0 0 0.02"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="f1"/><origin xyz="0.02 0 0.02"/>
    <axis xyz="0 1 0"/><limit lower="-0.9" upper="0.9" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="palm"/><child link="f2"/><origin xyz="-0.02 0 0.02"/>
    <axis xyz="0 1 0"/><limit lower="-0.9" upper="0.9" effort="1" velocity="1"/></joint>
</robot>
"""


def test_a_hand_mujoco_cannot_build_reads_crossings_with_the_sample_test(tmp_path) -> None:
    # The palm hangs below a movable wrist, which the planner takes but the simulator's model
    # refuses: the ranking still gets a depth, from the sample test, and the user is told why.
    from goag.hand.gripper import Gripper

    path = tmp_path / "wristed.urdf"
    path.write_text(_WRISTED_URDF)
    gripper = Gripper.from_urdf(path, palm_link="palm")
    crossed = {"wrist": 0.0, "j1": -0.9, "j2": 0.9}  # the fingers tilted into each other
    q = torch.tensor([[crossed[n] for n in gripper.joint_names], [0.0] * len(gripper.joint_names)])
    with pytest.warns(UserWarning, match="wrist"):
        depth = gripper.crossing_depth(q)
    samples = gripper.pair_penetration(q, gripper.collision_pairs).amax(dim=1).clamp(min=0.0)
    assert torch.equal(depth, samples)
    assert depth[0] > SELF_PENETRATION_LIMIT and depth[1] == 0.0
