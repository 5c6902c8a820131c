"""The compiled guide costs (gpd_viz.cost_kernel) against the eager reference (gpd_viz.costs) on real scenes."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numba
import pytest
import torch

from gpd_viz import cost_kernel
from gpd_viz.collision import SphereChecker
from gpd_viz.costs import PRESETS, guide_costs_and_collisions, guide_costs_and_gradient
from gpd_viz.robot import Robot
from utils import kernel_scene, scattered_trajectories


def _reference(checker, guides, q):
    q = q.clone().requires_grad_(True)
    terms, colliding = guide_costs_and_collisions(checker, guides, q)
    (grad,) = torch.autograd.grad(terms["total"].sum(), q)
    return {k: v.detach() for k, v in terms.items()}, colliding, grad


@pytest.mark.parametrize("name", ["dresser.json", "tabletop.json", "cubby_holding.json"])
@pytest.mark.parametrize("noise", [0.05, 0.5])
def test_kernel_matches_the_reference_in_float64(name, noise):
    """Same terms, flags and gradients as the eager implementation to rounding, with every guide kind."""
    scene = kernel_scene(name)
    checker = SphereChecker(scene, Robot(dtype=torch.float64, attached=scene.robot.attached))
    guides = PRESETS["7g"]
    q = scattered_trajectories(scene, len(guides), 12, noise, torch.float64)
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
from gpd_viz import cost_kernel
from gpd_viz.collision import SphereChecker
from gpd_viz.costs import PRESETS, guide_costs_and_gradient
from gpd_viz.robot import Robot
scene = kernel_scene("dresser.json")
checker = SphereChecker(scene, Robot())
q = scattered_trajectories(scene, 7, 5, 0.3, torch.float32, seed=2)
one = guide_costs_and_gradient(checker, PRESETS["7g"], q)
cost_kernel.set_threads(2)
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
        cost_kernel.set_threads(0)
