import numpy as np
import pytest
import torch

from conftest import SCENES
from gpd_viz import bernstein
from gpd_viz.collision import PIN_FADE, PIN_SLACK, SphereChecker
from gpd_viz.costs import PRESETS, SELF_STRIDE, Guide, guide_costs, guide_costs_and_collisions
from gpd_viz.geometry import signed_distance
from gpd_viz.robot import FINE_SPHERES_FILE, READY, SPHERES_FILE, Robot
from gpd_viz.scene import Box, JointGoal, Scene, load_scene


def test_swept_volume_sees_tunnelling_that_waypoints_miss():
    """Two waypoints either side of a thin wall: both clear, but the motion between them crosses it."""
    robot = Robot()
    a, b = np.array(READY), np.array(READY)
    a[0], b[0] = -0.9, 0.9
    hand_mid = robot.link_pose(torch.tensor(READY))[:3, 3].tolist()
    wall = Box("wall", tuple(hand_mid), (0, 0, 0, 1), (0.3, 0.005, 0.02))
    checker = SphereChecker(Scene("w", (wall,), READY, JointGoal(READY)), robot)
    q = torch.tensor(np.stack([a, b]), dtype=torch.float32)[None, None].expand(2, 1, 2, 7)
    guides = (Guide("v", "intersection", 0.0), Guide("s", "swept", 0.0))
    assert not checker.in_collision(q[0, 0]).any()
    cost = guide_costs(checker, guides, q)["collision"]
    assert cost[0, 0] == 0 and cost[1, 0] > 0


def _dresser_samples(seed: int, samples: int, noise: float, spheres=None):
    """Float64 sphere checker of the dresser scene, and (7, samples, 7, 8) control points scattered about
    the straight start-goal line (leaf tensor with grad), with the generator that made them."""
    scene = load_scene(SCENES / "dresser.json")
    checker = SphereChecker(scene, Robot(dtype=torch.float64, spheres=spheres))
    g = torch.Generator().manual_seed(seed)
    start, goal = torch.tensor(scene.start, dtype=torch.float64), torch.tensor(scene.goal.joints, dtype=torch.float64)
    line = start[:, None] + (goal - start)[:, None] * torch.linspace(0, 1, 8, dtype=torch.float64)
    alpha = line + noise * torch.randn(7, samples, 7, 8, generator=g, dtype=torch.float64)
    return checker, alpha.requires_grad_(True), g


def test_costs_gradients_match_finite_differences():
    checker, alpha, g = _dresser_samples(seed=0, samples=2, noise=0.3)
    guides = PRESETS["7g"]
    basis = bernstein.basis(dtype=torch.float64)

    def total(a):
        return guide_costs(checker, guides, (a @ basis).transpose(-1, -2))["total"].sum()

    assert total(alpha) > 0
    (grad,) = torch.autograd.grad(total(alpha), alpha)
    direction = torch.randn(alpha.shape, generator=g, dtype=torch.float64)
    eps = 1e-6
    numeric = (total(alpha + eps * direction) - total(alpha - eps * direction)) / (2 * eps)
    assert torch.allclose((grad * direction).sum(), numeric, rtol=1e-4, atol=1e-8)


def test_limits_and_self_terms_and_bad_shapes():
    robot = Robot()
    checker = SphereChecker(Scene("e", (), READY, JointGoal(READY)), robot)
    q = torch.tensor(READY).expand(1, 2, 3, 7).clone()
    q[0, 1, :, 3] = 0.3  # joint 4 beyond its upper limit 0
    terms = guide_costs(checker, PRESETS["1g"], q)
    assert terms["limits"][0, 0] == 0 and terms["limits"][0, 1] > 0
    assert terms["collision"].abs().sum() == 0
    folded = torch.tensor([0.0, 1.0, 0.0, -3.0, 0.0, 0.0, 0.0]).expand(1, 1, 2, 7)
    assert guide_costs(checker, PRESETS["1g"], folded)["self"][0, 0] > 0
    with pytest.raises(ValueError, match="expected q of shape \\(7, N, H, 7\\)"):
        guide_costs(checker, PRESETS["7g"], q)
    with pytest.raises(ValueError, match="kind must be"):
        Guide("x", "magic", 0.01)


def _dense_costs(checker, guides, q):
    """The costs without any broad phase: every sphere, pair and obstacle."""
    centers, radii = checker.obstacle_centers(q), checker.radii
    out = []
    for k, guide in enumerate(guides):
        c = centers[k]
        if guide.kind == "intersection":
            d = checker.obstacle_distance(q[k])
        else:
            mid, half = (c[:, 1:] + c[:, :-1]) / 2, (c[:, 1:] - c[:, :-1]).norm(dim=-1) / 2
            d = signed_distance(checker.shapes, mid) - (radii + half)[..., None]
        collision = (guide.clearance - d).clamp_min(0).square().sum((-3, -2, -1))
        gap = checker.self_distance(q[k, :, ::SELF_STRIDE])
        out.append(collision + guide.self_weight * (0.01 - gap).clamp_min(0).square().sum((-2, -1)))
    return torch.stack(out)


@pytest.mark.parametrize("spheres", [SPHERES_FILE, FINE_SPHERES_FILE], ids=["coarse", "1cm"])
def test_broad_phases_change_no_cost_nor_gradient(spheres):
    """The broad phases skip only terms that are exactly 0: costs and gradients equal the dense ones."""
    checker, alpha, _ = _dresser_samples(seed=1, samples=16, noise=0.5, spheres=spheres)
    guides = PRESETS["7g"]
    q = (alpha @ bernstein.basis(dtype=torch.float64)).transpose(-1, -2)
    terms, colliding = guide_costs_and_collisions(checker, guides, q)
    fast = terms["collision"] + terms["self"]
    dense = _dense_costs(checker, guides, q)
    assert (dense > 0).float().mean() > 0.5 and (terms["self"] > 0).any()  # the test exercises both terms
    assert torch.allclose(fast, dense, rtol=1e-10, atol=1e-12)
    (grad_fast,) = torch.autograd.grad(fast.sum(), alpha, retain_graph=True)  # q is shared
    (grad_dense,) = torch.autograd.grad(dense.sum(), alpha)
    assert torch.allclose(grad_fast, grad_dense, rtol=1e-9, atol=1e-12)
    with torch.no_grad():
        hits = (checker.obstacle_distance(q) < 0).flatten(-2).any(-1).any(-1)
        assert torch.equal(colliding, hits) and 0 < colliding.float().mean() < 1
        dense = (checker.obstacle_distance(q) < 0).flatten(-2).any(-1) | (checker.self_distance(q) < 0).any(-1)
        assert torch.equal(checker.in_collision(q), dense)


def test_pinned_ends_allow_the_overlap_already_there_and_nothing_beyond():
    """dresser.json's start is valid under pybullet, yet a hand sphere reaches 3.5 mm into the dresser. With
    the start and goal as the checker's pinned ends that overlap is allowed at the ends, fading to none
    within PIN_FADE of the path; a path that stays at the start is still flagged in between."""
    scene = load_scene(SCENES / "dresser.json")
    robot = Robot()
    start = torch.tensor(scene.start, dtype=robot.dtype)
    bare = SphereChecker(scene, robot)
    pinned = SphereChecker(scene, robot, ends=(scene.start, scene.start))
    assert bare.end_overlap.abs().max() == 0
    overlap = pinned.end_overlap[0]  # (S, O)
    s, o = divmod(int(overlap.argmax()), overlap.shape[1])
    depth = -float(bare.obstacle_distance(start)[s, o])
    assert 0.003 < depth < 0.004 and overlap[s, o] == pytest.approx(depth + PIN_SLACK, abs=1e-7)
    assert robot.link_names[int(robot.sphere_link[s])] == "panda_hand"
    assert (overlap > 0).sum() == (bare.obstacle_distance(start) < 0).sum()  # only where there is overlap

    h = 50
    weights = pinned.pin_weights(h)
    assert weights[0, 0] == 1 and weights[1, -1] == 1 and weights[0, -1] == 0 and weights[1, 0] == 0
    fading = int(PIN_FADE * (h - 1))
    assert weights[0, 1] < 1 and weights[0, fading + 1 :].max() == 0 and weights[1, : h - 1 - fading].max() == 0
    allowance = pinned.path_allowance(h)  # (H, S, O)
    assert torch.equal(allowance[0], overlap) and allowance[fading + 1 : h - 1 - fading].max() == 0

    ends = start.expand(1, 1, 2, 7)  # only the two ends: no overlap beyond the allowance
    still = start.expand(1, 1, h, 7)  # the same configuration all along: the interior overlaps
    touch = (Guide("touch", "intersection", 0.0),)
    for checker, flagged_ends in ((bare, True), (pinned, False)):
        terms, colliding = guide_costs_and_collisions(checker, touch, ends)
        assert bool(colliding) == flagged_ends and (terms["collision"] > 0).item() == flagged_ends
        terms, colliding = guide_costs_and_collisions(checker, touch, still)
        assert bool(colliding) and terms["collision"].item() > 0
    # every waypoint of ``still`` has the bare term bare / h; only the 2 * (fading + 1) near the ends have less
    bare_term = guide_costs_and_collisions(bare, touch, still)[0]["collision"].item()
    pinned_term = guide_costs_and_collisions(pinned, touch, still)[0]["collision"].item()
    assert bare_term * (h - 2 * fading - 2) / h <= pinned_term * (1 + 1e-5) and pinned_term < bare_term
