import pytest
import torch

from conftest import SCENES
from gpd_viz.collision import SphereChecker
from gpd_viz.costs import Guide, PRESETS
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


def run(setup, guides, guidance=True, seed=0):
    scene, checker, model, schedule, norm = setup
    return list(guided_steps(model, schedule, norm, checker, guides, 6, scene.start, scene.goal.joints,
                             torch.Generator().manual_seed(seed), guidance=guidance))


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
