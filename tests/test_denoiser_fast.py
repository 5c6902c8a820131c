"""The denoiser's fast inference path (TemporalUNet.inference, forward(fast=True)) against the reference forward."""

import copy

import pytest
import torch

from conftest import ROOT
from gpd_viz.diffusion import ModelConfig, TemporalUNet, cosine_schedule, denoise_step, load_checkpoint
from gpd_viz.diffusion.denoiser import FastUNet
from gpd_viz.diffusion.train import _train_step
from utils import SMALL

pytestmark = pytest.mark.usefixtures("one_thread")

CHECKPOINTS = [ROOT / "checkpoints" / name for name in ("gpd_panda.pt", "waypoint_panda.pt", "waypoint256_panda.pt")]
MIXED = ModelConfig(space="waypoint", length=32, base=16, mults=(1, 1, 1))  # lengths 32, 16, 8: convs and matrices


def relative_error(model: TemporalUNet, x: torch.Tensor, step: int) -> float:
    """max |fast - reference| / max |reference| for one step shared by the batch."""
    with torch.no_grad():
        reference = model(x, torch.full((x.shape[0],), step))
        fast = model.inference()(x, step)
    assert fast.shape == reference.shape
    return float((fast - reference).abs().max() / reference.abs().max())


def perturbed(config: ModelConfig, seed: int = 0) -> TemporalUNet:
    """A fresh model with every weight moved off its initial value (GroupNorm's gamma = 1, beta = 0 included)."""
    torch.manual_seed(seed)
    model = TemporalUNet(config).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn_like(p))
    return model


@pytest.mark.parametrize("path", CHECKPOINTS, ids=lambda p: p.stem)
@pytest.mark.parametrize("batch", [1, 32, 224])
def test_fast_path_matches_the_reference_on_the_shipped_checkpoints(path, batch):
    model, config, _, _ = load_checkpoint(path)
    x = torch.randn(batch, config.channels, config.length, generator=torch.Generator().manual_seed(batch))
    for step in (0, 17, config.T - 1):
        assert relative_error(model, x, step) <= 1e-5, (path.stem, batch, step)


@pytest.mark.parametrize(
    "config",
    [SMALL, MIXED, ModelConfig(T=8), ModelConfig(space="waypoint", length=50, base=8, groups=4, mults=(1, 2, 4, 8))],
    ids=["small", "mixed", "T8", "waypoint-4-levels"],
)
def test_fast_path_matches_the_reference_for_other_configs(config):
    model = perturbed(config)
    x = torch.randn(5, config.channels, config.length)
    for step in (0, config.T - 1, 40):  # 40 is past T = 8: the reference takes any step, so does the fast path
        assert relative_error(model, x, step) <= 1e-5, step


def test_mixed_config_has_both_unrolled_and_conv_layers():
    convs = [c for r in TemporalUNet(MIXED).inference().residuals for c in (r.block1.conv, r.block2.conv)]
    assert any(c.matrix is None for c in convs) and any(c.matrix is not None for c in convs)


def test_forward_fast_flag_and_denoise_step_go_through_the_fast_path():
    model = perturbed(SMALL)
    x, t = torch.randn(6, 7, 8), torch.full((6,), 9)
    calls = []
    model.register_forward_pre_hook(lambda m, args, kwargs: calls.append(kwargs.get("fast", False)), with_kwargs=True)
    with torch.no_grad():
        assert torch.equal(model(x, t, fast=True), model.inference()(x, 9))
    schedule = cosine_schedule()
    fast = denoise_step(model, schedule, x, 9, torch.Generator().manual_seed(0))
    assert calls == [True, True]  # forward hooks (step recorders, timers) still see sampling's calls
    with torch.no_grad():  # the same step with the reference eps
        eps = model(x, schedule.model_steps[9].expand(6))
        mean, _ = schedule.posterior(schedule.predict_x0(x, 9, eps).clamp(-1, 1), x, 9)
        noise = torch.randn(x.shape, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(fast, mean + schedule.posterior_std(x, 9) * noise, atol=1e-5)


def test_fast_path_refuses_autograd_mixed_steps_and_wrong_shapes():
    model = TemporalUNet(SMALL)
    x = torch.randn(3, 7, 8)
    with pytest.raises(RuntimeError, match="for inference"):
        model.inference()(x, 3)
    with torch.no_grad():
        with pytest.raises(ValueError, match="one integer step shared by the whole batch"):
            model(x, torch.tensor([1, 2, 2]), fast=True)
        with pytest.raises(ValueError, match=r"expected input \(B, 7, 8\)"):
            model.inference()(torch.randn(3, 7, 50), 3)
    with torch.inference_mode():
        assert model.inference()(x, 3).shape == (3, 7, 8)


def test_inference_is_kept_and_rebuilt_whenever_a_weight_changes():
    model = perturbed(SMALL)
    keys = list(model.state_dict())
    x = torch.randn(4, 7, 8)
    first = model.inference()
    assert model.inference() is first and list(model.state_dict()) == keys  # the cache is not a weight

    def changed() -> FastUNet:
        fast = model.inference()
        assert fast is not first and relative_error(model, x, 5) <= 1e-5
        return fast

    optimiser = torch.optim.SGD(model.parameters(), lr=0.1)
    model(x, torch.full((4,), 5)).square().mean().backward()
    optimiser.step()  # in place
    first = changed()
    model.load_state_dict(perturbed(SMALL, seed=1).state_dict())  # copied in place
    first = changed()
    model.load_state_dict(perturbed(SMALL, seed=2).state_dict(), assign=True)  # new tensors
    first = changed()
    model.double()  # new storage, same Parameter objects
    x = x.double()
    changed()


def test_training_after_fast_inference_is_as_before():
    torch.manual_seed(0)
    model = TemporalUNet(SMALL)
    twin = copy.deepcopy(model)  # never runs the fast path
    schedule = cosine_schedule()
    data = torch.rand(32, 7, 8) * 2 - 1
    with torch.no_grad():
        before = model.inference()(data[:8], 30)
    model.train()
    losses = []
    for net in (model, twin):
        optimiser = torch.optim.Adam(net.parameters(), lr=1e-2)
        losses.append(
            [_train_step(net, schedule, data, 16, torch.Generator().manual_seed(k), optimiser) for k in range(3)]
        )
    assert losses[0] == losses[1]
    assert all(torch.equal(a, b) for a, b in zip(model.parameters(), twin.parameters()))
    after = relative_error(model.eval(), data[:8], 30)  # the fast path follows the trained weights
    assert after <= 1e-5
    with torch.no_grad():
        assert not torch.allclose(model.inference()(data[:8], 30), before)
