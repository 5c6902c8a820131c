import pytest
import torch

from conftest import SCENES
from gpd_viz.collision import SphereChecker
from gpd_viz.costs import (
    PRESETS,
    Guide,
    guide_costs_and_collisions,
    guide_costs_and_gradient,
    reference_costs_and_gradient,
)
from gpd_viz.diffusion import sampler
from gpd_viz.diffusion.dataset import Normalisation
from gpd_viz.diffusion.denoiser import ModelConfig, TemporalUNet
from gpd_viz.diffusion.sampler import SamplerError, guided_steps
from gpd_viz.diffusion.schedule import cosine_schedule
from gpd_viz.robot import Robot
from gpd_viz.scene import load_scene


@pytest.fixture(scope="module")
def setup():
    scene = load_scene(SCENES / "dresser.json")
    robot = Robot()
    torch.manual_seed(0)
    model = TemporalUNet(ModelConfig(T=8)).eval()  # untrained: the stream's mechanics, not its quality
    return scene, SphereChecker(scene, robot), model, cosine_schedule(8), Normalisation(robot.lower, robot.upper)


def run(setup, guides, guidance=True, seed=0, **levers):
    scene, checker, model, schedule, norm = setup
    return list(
        guided_steps(
            model,
            schedule,
            norm,
            checker,
            guides,
            6,
            scene.start,
            scene.goal.joints,
            torch.Generator().manual_seed(seed),
            guidance=guidance,
            **levers,
        )
    )


def test_stream_has_t_plus_one_records_with_fixed_ends(setup):
    scene = setup[0]
    steps = run(setup, PRESETS["7g"])
    assert [s.t for s in steps] == list(range(8, -1, -1))
    for s in steps:
        assert s.x.shape == (7, 6, 7, 8) and s.q.shape == (7, 6, 50, 7) and s.cost.shape == (7, 6)
        assert torch.equal(s.x[..., 0], torch.tensor(scene.start).expand(7, 6, 7))
        assert torch.equal(s.x[..., -1], torch.tensor(scene.goal.joints).expand(7, 6, 7))
        assert s.update[..., 0].abs().max() == 0 and s.update[..., -1].abs().max() == 0
    assert steps[-1].grad.abs().max() == 0 and steps[0].grad.abs().max() > 0


def test_guidance_lowers_the_cost(setup):
    strong = (Guide("strong", "intersection", 0.03, scale=0.2),)
    guided = run(setup, strong)[-1].cost.mean()
    free = run(setup, strong, guidance=False)[-1].cost.mean()
    assert guided < free


def test_late_updates_and_refinement_lower_the_cost_and_keep_the_stream(setup):
    strong = (Guide("strong", "intersection", 0.03, scale=0.2),)
    plain = run(setup, strong)
    late, refined = run(setup, strong, late_updates=3), run(setup, strong, refine_steps=4)
    for steps in (late, refined):
        assert [s.t for s in steps] == [s.t for s in plain]
        assert steps[-1].cost.mean() < plain[-1].cost.mean()
    # the last quarter (t < 2 of T = 8) is where the extra steps go: the records before it are the same
    assert all(torch.equal(a.x, b.x) for a, b in zip(plain[:7], late[:7]))
    assert not torch.equal(plain[7].update, late[7].update)
    assert all(torch.equal(a.x, b.x) for a, b in zip(plain[:-1], refined[:-1]))
    assert torch.equal(refined[-1].x[..., 0], plain[-1].x[..., 0])  # the ends stay pinned
    with pytest.raises(ValueError, match="late_updates must be >= 1"):
        run(setup, strong, late_updates=0)


def test_non_finite_values_are_caught(setup):
    scene, checker, model, schedule, norm = setup
    broken = TemporalUNet(ModelConfig(T=8)).eval()
    with torch.no_grad():
        next(broken.parameters()).fill_(float("nan"))
    with pytest.raises(SamplerError, match="non-finite values at diffusion step 7"):
        list(guided_steps(broken, schedule, norm, checker, PRESETS["1g"], 2, scene.start, scene.goal.joints))
    with pytest.raises(ValueError, match="at least one guide"):
        next(guided_steps(model, schedule, norm, checker, (), 2, scene.start, scene.goal.joints))


def test_colliding_agrees_with_the_sphere_checker(setup):
    checker = setup[1]
    steps = run(setup, PRESETS["7g"])
    for s in steps:  # the flags come from the cost's forward kinematics, with a broad phase
        assert torch.equal(s.colliding, checker.in_collision(s.q, self_collision=False).any(-1))
        with torch.no_grad():
            assert torch.equal(s.colliding, (checker.obstacle_distance(s.q) < 0).flatten(-2).any(-1).any(-1))


def test_seeded_runs_reproduce(setup):
    """Bitwise, within one process: another CPU's kernels round differently."""
    first, again = run(setup, PRESETS["7g"], seed=3), run(setup, PRESETS["7g"], seed=3)
    assert all(torch.equal(a.x, b.x) and torch.equal(a.cost, b.cost) for a, b in zip(first, again))
    assert not torch.equal(first[-1].x, run(setup, PRESETS["7g"], seed=4)[-1].x)


def test_the_stream_with_the_compiled_costs_follows_the_eager_reference(setup, monkeypatch):
    """Swapping the kernel for the eager costs + autograd changes the samples only by float rounding."""
    fast = run(setup, PRESETS["7g"])
    monkeypatch.setattr(sampler, "guide_costs_and_gradient", reference_costs_and_gradient)
    eager = run(setup, PRESETS["7g"])
    for a, b in zip(fast, eager):
        assert torch.allclose(a.cost, b.cost, rtol=1e-3, atol=1e-6)
        assert torch.equal(a.colliding, b.colliding)
        assert (a.x - b.x).abs().max() < 1e-3
    scale = eager[0].grad.flatten(2).norm(dim=-1)[..., None, None].clamp_min(1e-12)
    assert ((fast[0].grad - eager[0].grad).abs() / scale).max() < 1e-4


def test_unguided_steps_compute_costs_when_read(setup, monkeypatch):
    checker = setup[1]
    calls = []

    def counted(*args, **kwargs):
        calls.append(kwargs)
        return guide_costs_and_gradient(*args, **kwargs)

    monkeypatch.setattr(sampler, "guide_costs_and_gradient", counted)
    steps = run(setup, PRESETS["1g"], guidance=False)
    assert calls == []  # nothing computed for a sink that reads only the samples
    last = steps[-1]
    terms, colliding = guide_costs_and_collisions(checker, PRESETS["1g"], last.q)
    assert torch.allclose(last.cost, terms["total"], rtol=1e-4, atol=1e-7)
    assert torch.equal(last.colliding, colliding)
    assert len(calls) == 1 and all(not c["with_grad"] for c in calls)  # once, and kept
