"""The compiled guide costs (gpd_viz.kernel) against the eager reference (gpd_viz.costs) on real scenes, and the
robot and checker descriptions the kernel reads."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
import torch

from gpd_viz.collision import SphereChecker
from gpd_viz.costs import PRESETS, Guide, guide_costs_and_collisions, guide_costs_and_gradient
from gpd_viz.kernel import SPHERE, KernelChecker, KernelRobot, guide
from gpd_viz.robot import FINE_SPHERES_FILE, SPHERES_FILE, Robot
from utils import kernel_scene, scattered_trajectories


def _reference(checker, guides, q):
    q = q.clone().requires_grad_(True)
    terms, colliding = guide_costs_and_collisions(checker, guides, q)
    (grad,) = torch.autograd.grad(terms["total"].sum(), q)
    return {k: v.detach() for k, v in terms.items()}, colliding, grad


@pytest.mark.parametrize("spheres", [SPHERES_FILE, FINE_SPHERES_FILE], ids=["coarse", "1cm"])
@pytest.mark.parametrize("name", ["dresser.json", "tabletop.json", "cubby_holding.json"])
@pytest.mark.parametrize("noise", [0.05, 0.5])
def test_kernel_matches_the_reference_in_float64(name, noise, spheres):
    """Same terms, flags and gradients as the eager implementation to rounding, with every guide kind, on both
    sphere models (the 1 cm one has many clusters per link: lead groups, bounds from them, lazy centres),
    with the pinned ends' allowance at one end."""
    scene = kernel_scene(name)
    robot = Robot(dtype=torch.float64, attached=scene.robot.attached, spheres=spheres)
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 12, noise, torch.float64)
    checker = SphereChecker(scene, robot, ends=(q[0, 0, 0].numpy(), np.asarray(scene.start)))
    ref_terms, ref_colliding, ref_grad = _reference(checker, guides, q)
    terms, colliding, grad = guide_costs_and_gradient(checker, guides, q)
    assert ref_terms["collision"].gt(0).float().mean() > 0.3  # the scene is touched, not just cleared
    for key in ("collision", "limits", "self", "total"):
        assert torch.allclose(terms[key], ref_terms[key], rtol=1e-9, atol=1e-12), key
    assert torch.equal(colliding, ref_colliding)
    scale = ref_grad.flatten(2).norm(dim=-1)[..., None, None].clamp_min(1e-12)
    assert ((grad - ref_grad).abs() / scale).max() < 1e-9
    no_grad_terms, no_grad_colliding, none = guide_costs_and_gradient(checker, guides, q, with_grad=False)
    assert none is None and torch.equal(no_grad_colliding, colliding)
    assert torch.equal(no_grad_terms["total"], terms["total"])


def test_kernel_matches_the_reference_with_pinned_ends():
    """The pinned ends' allowance (dresser.json's start overlaps the dresser under the spheres): the same
    terms, flags and gradients as the reference, and never more cost than without the allowance."""
    scene = kernel_scene("dresser.json")
    robot = Robot(dtype=torch.float64)
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 12, 0.05, torch.float64, seed=1)
    pinned = SphereChecker(scene, robot, ends=(q[0, 0, 0].numpy(), q[0, 0, -1].numpy()))
    assert pinned.end_overlap.max() > 0.003
    ref_terms, ref_colliding, ref_grad = _reference(pinned, guides, q)
    terms, colliding, grad = guide_costs_and_gradient(pinned, guides, q)
    for key in ("collision", "total"):
        assert torch.allclose(terms[key], ref_terms[key], rtol=1e-9, atol=1e-12), key
    assert torch.equal(colliding, ref_colliding)
    scale = ref_grad.flatten(2).norm(dim=-1)[..., None, None].clamp_min(1e-12)
    assert ((grad - ref_grad).abs() / scale).max() < 1e-9
    bare_terms, bare_colliding, _ = guide_costs_and_gradient(SphereChecker(scene, robot), guides, q)
    assert (terms["collision"] <= bare_terms["collision"]).all()
    assert (terms["collision"] < bare_terms["collision"]).float().mean() > 0.5  # the allowance is used
    assert (colliding <= bare_colliding).all()


def test_kernel_matches_the_reference_in_float32():
    """The planner's float32: the kernel (float64 inside) is within 1e-5 of the reference computed in float64
    on the same float32 trajectories, where the float32 reference itself is only about 3e-5 close."""
    scene = kernel_scene("dresser.json")
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 16, 0.2, torch.float32, seed=3)
    exact_terms, _, exact_grad = _reference(SphereChecker(scene, Robot(dtype=torch.float64)), guides, q.double())
    terms, colliding, grad = guide_costs_and_gradient(SphereChecker(scene, Robot()), guides, q)
    assert terms["total"].dtype == torch.float32 and grad.dtype == torch.float32
    assert torch.allclose(terms["total"].double(), exact_terms["total"], rtol=1e-5, atol=1e-9)
    scale = exact_grad.flatten(2).norm(dim=-1)[..., None, None]
    assert ((grad.double() - exact_grad).abs() / scale).max() < 1e-5


def test_kernel_gradient_matches_finite_differences():
    scene = kernel_scene("dresser.json")
    checker = SphereChecker(scene, Robot(dtype=torch.float64))
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 3, 0.3, torch.float64, seed=5)
    _, _, grad = guide_costs_and_gradient(checker, guides, q)
    direction = torch.randn(q.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    eps = 1e-6

    def total(x):
        return guide_costs_and_gradient(checker, guides, x, with_grad=False)[0]["total"].sum()

    numeric = (total(q + eps * direction) - total(q - eps * direction)) / (2 * eps)
    assert torch.allclose((grad * direction).sum(), numeric, rtol=1e-5)


def test_empty_scene_and_bad_shapes():
    scene = dataclasses.replace(kernel_scene("tabletop.json"), obstacles=())
    checker = SphereChecker(scene, Robot())
    q = scattered_trajectories(scene, 1, 4, 0.3, torch.float32)
    terms, colliding, grad = guide_costs_and_gradient(checker, PRESETS["1g"], q)
    ref_terms, ref_colliding, ref_grad = _reference(checker, PRESETS["1g"], q)
    assert terms["collision"].abs().sum() == 0 and not colliding.any()
    assert torch.allclose(terms["total"], ref_terms["total"], rtol=1e-4, atol=1e-9)
    assert torch.allclose(grad, ref_grad, rtol=1e-3, atol=1e-6)
    with pytest.raises(ValueError, match="expected q of shape \\(7, N, H, 7\\)"):
        guide_costs_and_gradient(checker, PRESETS["7g"], q)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_tensors_give_the_cpu_values():
    scene = kernel_scene("dresser.json")
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 8, 0.2, torch.float32)
    cpu = guide_costs_and_gradient(SphereChecker(scene, Robot()), guides, q)
    cuda = guide_costs_and_gradient(SphereChecker(scene, Robot(device="cuda")), guides, q.cuda())
    assert torch.allclose(cuda[0]["total"].cpu(), cpu[0]["total"], rtol=1e-4, atol=1e-7)
    assert torch.equal(cuda[1].cpu(), cpu[1])
    assert torch.allclose(cuda[2].cpu(), cpu[2], rtol=1e-3, atol=1e-5)


THREADS_SCRIPT = """
import sys, torch
sys.path.insert(0, {tests!r})
from utils import kernel_scene, scattered_trajectories
from gpd_viz.kernel import guide
from gpd_viz.collision import SphereChecker
from gpd_viz.costs import PRESETS, guide_costs_and_gradient
from gpd_viz.robot import FINE_SPHERES_FILE, SPHERES_FILE, Robot
scene = kernel_scene("dresser.json")
checker = SphereChecker(scene, Robot())
q = scattered_trajectories(scene, 7, 5, 0.3, torch.float32, seed=2)
one = guide_costs_and_gradient(checker, PRESETS["7g"], q)
guide.set_threads(2)
two = guide_costs_and_gradient(checker, PRESETS["7g"], q)
assert torch.equal(one[0]["total"], two[0]["total"]) and torch.equal(one[1], two[1]) and torch.equal(one[2], two[2])
print("same")
"""


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one CPU")
def test_threads_split_the_batch_without_changing_a_value():
    """In its own process: the threading layer's workers stay in the process that starts them. Bitwise, as
    one machine computes it: each trajectory is summed by one thread, so no sum changes order."""
    script = THREADS_SCRIPT.format(tests=str(Path(__file__).parent))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stdout.strip() == "same", done.stderr[-2000:]
    with pytest.raises(ValueError, match="threads must be within"):
        guide.set_threads(0)


def one_joint_robot(**changes) -> KernelRobot:
    """A robot described by hand: one joint about z at the origin turning an arm with one sphere 0.5 m out."""
    fields = dict(
        parent=[-1, 0],
        joint=[-1, 0],
        origin_rotation=np.stack([np.eye(3)] * 2),
        origin_position=np.zeros((2, 3)),
        axis=[[0.0, 0.0, 1.0]] * 2,
        lower=[-3.0],
        upper=[1.5],
        sphere_frame=[1],
        sphere_center=[[0.5, 0.0, 0.0]],
        sphere_radius=[0.1],
        sphere_cluster=[0],
        obstacle_spheres=1,
        self_first=0,
    )
    return KernelRobot(**{**fields, **changes})


def ball_checker(**changes) -> KernelChecker:
    """A ball of radius 0.1 at (0, 0.5, 0), where the one-joint robot's sphere is at q = pi / 2."""
    fields = dict(
        obstacle_kind=[SPHERE],
        obstacle_center=[[0.0, 0.5, 0.0]],
        obstacle_rotation=[np.eye(3)],
        obstacle_size=[[0.1, 0.0, 0.0]],
        pair_i=[],
        pair_j=[],
        link_pair_a=[],
        link_pair_b=[],
        link_pair_start=[],
        link_pair_count=[],
        end_overlap=np.zeros((2, 1, 1)),
    )
    return KernelChecker(**{**fields, **changes})


SETTINGS = guide.GuideSettings(
    with_grad=True, margin=0.0, self_clearance=0.01, self_stride=1, limit_margin=0.0, broad_slack=1e-4
)


def test_kernel_costs_a_robot_it_is_given():
    """The one-joint robot: the collision and limit terms are the analytic ones and the gradient their
    derivative, with the joint count taken from the description."""
    angle = torch.linspace(1.2, 1.9, 8, dtype=torch.float64, requires_grad=True)
    pin = torch.zeros(2, 8, dtype=torch.float64)
    guides = (Guide("ball", "intersection", 0.02),)
    terms, colliding, grad = guide.run(
        one_joint_robot(), ball_checker(), guides, angle.reshape(1, 1, 8, 1), pin, SETTINGS
    )
    center = 0.5 * torch.stack([angle.cos(), angle.sin(), torch.zeros_like(angle)], -1)
    gap = (center - torch.tensor([0.0, 0.5, 0.0], dtype=torch.float64)).norm(dim=-1) - 0.2
    collision = (0.02 - gap).clamp_min(0).square().sum()
    limits = (angle - 1.5).clamp_min(0).square().sum()
    assert gap.lt(0.02).sum() >= 2 and limits > 0
    assert torch.allclose(terms["collision"], collision.detach().reshape(1, 1), rtol=1e-12)
    assert torch.allclose(terms["limits"], limits.detach().reshape(1, 1), rtol=1e-12)
    assert colliding.item() and terms["self"].item() == 0
    (expected,) = torch.autograd.grad(collision + limits, angle)
    assert torch.allclose(grad.flatten(), expected, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match=r"expected q \(G, N, H, 1\)"):
        guide.run(
            one_joint_robot(), ball_checker(), guides, torch.zeros(1, 1, 8, 7, dtype=torch.float64), pin, SETTINGS
        )
    with pytest.raises(ValueError, match="built for 2 obstacle spheres, the robot has 1"):
        guide.run(
            one_joint_robot(),
            ball_checker(end_overlap=np.zeros((2, 2, 1))),
            guides,
            angle.reshape(1, 1, 8, 1),
            pin,
            SETTINGS,
        )
    pairs = dict(pair_i=[0], pair_j=[1], link_pair_a=[0], link_pair_b=[0], link_pair_start=[0], link_pair_count=[1])
    with pytest.raises(ValueError, match="self pairs name spheres beyond the robot's 1"):
        guide.run(one_joint_robot(), ball_checker(**pairs), guides, angle.reshape(1, 1, 8, 1), pin, SETTINGS)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(parent=[0, 0]), r"KernelRobot.parent: frame 0 must be the root"),
        (dict(parent=[-1, 1]), r"KernelRobot.parent: frame 1's parent 1 does not come before it"),
        (dict(joint=[-1, 1]), r"KernelRobot.joint: must name each of the 1 joints once"),
        (dict(joint=[-1.0, 0.5]), r"KernelRobot.joint: must hold integers"),
        (dict(origin_rotation=np.stack([np.eye(3), 2 * np.eye(3)])), r"KernelRobot.origin_rotation: not every"),
        (dict(axis=[[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]]), r"KernelRobot.axis: a joint axis is not a unit vector"),
        (dict(origin_position=np.zeros((3, 3))), r"KernelRobot.origin_position: expected shape \(F, 3\) with F = 2"),
        (dict(upper=[-4.0]), r"KernelRobot.lower: above upper for joint\(s\) \[0\]"),
        (dict(sphere_center=[[0.5, 0.0]]), r"KernelRobot.sphere_center: expected shape \(S, 3\) with .*, got \(1, 2\)"),
        (dict(sphere_frame=[2]), r"KernelRobot.sphere_frame: needs at least one sphere, each on a frame 0..1"),
        (dict(sphere_radius=[np.nan]), r"KernelRobot.sphere_radius: has a non-finite value"),
        (dict(sphere_radius=[0.0]), r"KernelRobot.sphere_radius: radii must be positive"),
        (dict(obstacle_spheres=0), r"KernelRobot.obstacle_spheres: must be within 1..1, got 0"),
        (
            dict(sphere_frame=[1, 0], sphere_center=[[0.5, 0, 0]] * 2, sphere_radius=[0.1] * 2, sphere_cluster=[0, 0]),
            r"KernelRobot.sphere_cluster: cluster 0 spans more than one frame",
        ),
        (
            dict(sphere_frame=[1, 1], sphere_center=[[0.5, 0, 0]] * 2, sphere_radius=[0.1] * 2, sphere_cluster=[1, 0]),
            r"KernelRobot.sphere_cluster: the obstacle spheres' labels must be below the others'",
        ),
    ],
)
def test_bad_robot_descriptions_name_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        one_joint_robot(**changes)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(obstacle_kind=[7]), r"KernelChecker.obstacle_kind: must be BOX, CYLINDER or SPHERE"),
        (dict(obstacle_size=[[0.1, 0.0]]), r"KernelChecker.obstacle_size: expected shape \(O, 3\)"),
        (dict(pair_i=[-1], pair_j=[0]), r"KernelChecker.pair_i: sphere indices must not be negative"),
        (
            dict(link_pair_a=[0], link_pair_b=[0], link_pair_start=[0], link_pair_count=[1]),
            r"KernelChecker.link_pair_start: the runs must cover the pairs in order",
        ),
    ],
)
def test_bad_checker_descriptions_name_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        ball_checker(**changes)


def test_the_sphere_checker_describes_its_scene():
    """Every obstacle kind, in Shapes order, and the self pairs in runs of one link pair each."""
    scene = kernel_scene("dresser.json")
    checker = SphereChecker(scene, Robot())
    kernel = checker.kernel_checker
    assert kernel.obstacle_kind.tolist() == sorted(kernel.obstacle_kind.tolist()) and set(kernel.obstacle_kind) == {
        0,
        1,
        2,
    }
    assert len(kernel.obstacle_kind) == checker.shapes.count == len(scene.obstacles)
    group = checker.robot.kernel_robot.sphere_group
    for k, (a, b) in enumerate(zip(kernel.link_pair_a, kernel.link_pair_b)):
        run = slice(kernel.link_pair_start[k], kernel.link_pair_start[k] + kernel.link_pair_count[k])
        assert (group[kernel.pair_i[run]] == a).all() and (group[kernel.pair_j[run]] == b).all()
    assert sorted(zip(kernel.pair_i, kernel.pair_j)) == sorted(zip(*(p.numpy() for p in checker.self_pairs)))


def test_the_descriptions_load_without_numba():
    """Robot and SphereChecker build their descriptions without importing Numba: only the kernel needs it."""
    script = "import sys, gpd_viz.collision; print('numba' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr[-2000:]
