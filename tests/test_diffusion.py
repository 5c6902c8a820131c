"""Schedule, denoiser, data set, normalisation, checkpoints and unguided sampling of the prior."""

import numpy as np
import pytest
import torch
from torch import nn

from gpd_viz import bernstein
from gpd_viz.diffusion import (
    ModelConfig,
    Normalisation,
    TemporalUNet,
    cosine_schedule,
    default_config,
    denoise_step,
    load_checkpoint,
    load_dataset,
    load_training_arrays,
    parameter_count,
    prior_steps,
    sample_prior,
    save_checkpoint,
    write_model_card,
)
from gpd_viz.diffusion.checkpoint import FORMAT, TRAIN_STATE_FORMAT
from utils import SMALL, write_lines

pytestmark = pytest.mark.usefixtures("one_thread")


# ----------------------------------------------------------------------------- schedule


def test_cosine_schedule_properties():
    s = cosine_schedule()
    assert s.steps == 64 and s.betas.dtype == torch.float32
    abar = s.alphas_cumprod
    assert bool(((abar > 0) & (abar < 1)).all()) and bool((abar[1:] < abar[:-1]).all())
    assert bool(((s.betas > 0) & (s.betas <= 0.999)).all())
    assert s.posterior_variance[0] == 0 and bool(torch.isfinite(s.posterior_log_variance_clipped).all())
    assert torch.allclose(s.posterior_log_variance_clipped[1:], s.posterior_variance[1:].log())


def test_q_sample_predict_x0_round_trip_at_every_step():
    s = cosine_schedule()
    x0 = torch.rand(64, 7, 8) * 2 - 1
    noise = torch.randn(64, 7, 8)
    t = torch.arange(64)
    back = s.predict_x0(s.q_sample(x0, t, noise), t, noise)
    # Exact up to float32 rounding, which 1 / sqrt(alpha_bar_t) amplifies (about 1300 at t = 63).
    tol = 1e-6 * s.sqrt_recip_alphas_cumprod[:, None, None] * (1 + noise.abs())
    assert bool(((back - x0).abs() <= tol).all())


def test_posterior_mean_matches_the_epsilon_form_and_batches_over_leading_dims():
    s = cosine_schedule()
    x0, eps = torch.rand(3, 5, 7, 8) * 2 - 1, torch.randn(3, 5, 7, 8)
    t = torch.randint(1, 64, (3, 5))
    x_t = s.q_sample(x0, t, eps)
    mean, var = s.posterior(x0, x_t, t)
    # DDPM: mu = (x_t - beta_t / sqrt(1 - alpha_bar_t) eps) / sqrt(alpha_t)
    b = s.betas[t][..., None, None]
    expected = (x_t - b / s.sqrt_one_minus_alphas_cumprod[t][..., None, None] * eps) / (1 - b).sqrt()
    assert torch.allclose(mean, expected, atol=1e-4)
    assert var.shape == (3, 5, 1, 1)
    assert torch.equal(s.q_sample(x0[0, 0], 7, eps[0, 0]), s.q_sample(x0, torch.full((3, 5), 7), eps)[0, 0])


def test_schedule_rejects_zero_steps():
    with pytest.raises(ValueError, match="T must be >= 1"):
        cosine_schedule(0)


# ----------------------------------------------------------------------------- denoiser


@pytest.mark.parametrize(
    "config",
    [
        default_config("polynomial"),
        default_config("waypoint"),
        SMALL,
        ModelConfig(space="waypoint", length=50, base=8, groups=4, mults=(1, 2, 4, 8)),
    ],
)
def test_unet_shapes_and_gradients(config):
    model = TemporalUNet(config)
    x = torch.randn(3, 7, config.length, requires_grad=True)
    out = model(x, torch.tensor([0, 17, 63]))
    assert out.shape == (3, 7, config.length)
    out.square().mean().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())
    assert x.grad.abs().sum() > 0


def test_unet_size_and_config():
    model = TemporalUNet(default_config("polynomial"))
    assert 50_000 < parameter_count(model) < 1_000_000  # < 4 MB of float32, far under 25 MB
    with pytest.raises(ValueError, match=r"expected input \(B, 7, 8\)"):
        model(torch.randn(2, 7, 50), torch.zeros(2, dtype=torch.long))
    config = default_config("waypoint")
    assert config.length == 50 and ModelConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(space="joint"), "space must be one of"),
        (dict(base=12), "groups=8 must divide"),
        (dict(mults=()), "mults must be positive"),
        (dict(kernel_size=4), "kernel_size must be odd"),
        (dict(T=0), "T must be >= 1"),
        (dict(base=0), "base must be >= 1, got 0"),
        (dict(groups=0), "groups must be >= 1, got 0"),
    ],
)
def test_model_config_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ModelConfig(**kwargs)


def test_model_config_from_dict_rejects_unknown_keys():
    with pytest.raises(ValueError, match=r"unknown keys \['depth'\]"):
        ModelConfig.from_dict(dict(ModelConfig().to_dict(), depth=3))


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(base="sixteen"), "base must be an int, got 'sixteen'"),
        (dict(T=64.0), "T must be an int, got 64.0"),
        (dict(channels=True), "channels must be an int, got True"),
        (dict(mults=[1, "2"]), r"mults must be a list of ints, got \[1, '2'\]"),
        (dict(space=3), "space must be a string, got 3"),
    ],
)
def test_model_config_from_dict_names_a_field_of_the_wrong_kind(changes, message):
    with pytest.raises(ValueError, match=message):
        ModelConfig.from_dict(dict(ModelConfig().to_dict(), **changes))


# ----------------------------------------------------------------------------- data and normalisation


def test_load_training_arrays_both_spaces(tmp_path):
    alpha, waypoints = write_lines(tmp_path / "data", n=10, shards=3)
    x = load_training_arrays(tmp_path / "data", "polynomial")
    assert x.shape == (10, 7, 8) and x.dtype == torch.float32 and np.array_equal(x.numpy(), alpha)
    w = load_training_arrays(tmp_path / "data", "waypoint")
    assert w.shape == (10, 7, 50) and np.array_equal(w.numpy(), waypoints.transpose(0, 2, 1))
    data = load_dataset(tmp_path / "data", "polynomial")
    assert data.scenes == 3 and data.families == ["lines"]


def test_a_limit_takes_the_first_trajectories_and_their_scenes(tmp_path):
    alpha, _ = write_lines(tmp_path / "data", n=10, shards=3)
    data = load_dataset(tmp_path / "data", "polynomial", limit=5)  # scenes of 4 trajectories each
    assert np.array_equal(data.x.numpy(), alpha[:5]) and data.scenes == 2
    with pytest.raises(ValueError, match="holds 10 trajectories, fewer than the 11 asked for"):
        load_dataset(tmp_path / "data", "polynomial", limit=11)
    with pytest.raises(ValueError, match="limit must be >= 1"):
        load_dataset(tmp_path / "data", "polynomial", limit=0)


def test_dataset_ignores_a_shard_being_written(tmp_path):
    write_lines(tmp_path / "data", n=8, shards=1)
    (tmp_path / "data" / "shard_00001.tmp.npz").write_bytes(b"half written")
    assert load_training_arrays(tmp_path / "data", "polynomial").shape == (8, 7, 8)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_damaged_shard_is_named(tmp_path, damage):
    write_lines(tmp_path / "data", n=8, shards=2)
    shard = tmp_path / "data" / "shard_00001.npz"
    content = shard.read_bytes()
    shard.write_bytes(b"\x00garbage" * 100 if damage == "garbage" else content[: len(content) // 2])
    with pytest.raises(ValueError, match=r"shard_00001\.npz: not a readable \.npz shard"):
        load_training_arrays(tmp_path / "data", "polynomial")


def test_bad_data_folders(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_training_arrays(tmp_path / "nothing", "polynomial")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="dataset.json not found"):
        load_training_arrays(tmp_path / "empty", "polynomial")
    (tmp_path / "empty" / "dataset.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match="no shard_"):
        load_training_arrays(tmp_path / "empty", "polynomial")
    np.savez(tmp_path / "empty" / "shard_00000.npz", alpha=np.zeros((2, 7, 8), np.float32))
    with pytest.raises(ValueError, match=r"shard_00000\.npz: missing arrays \['waypoints', 'scene_id'\]"):
        load_training_arrays(tmp_path / "empty", "polynomial")
    np.savez(
        tmp_path / "empty" / "shard_00000.npz",
        alpha=np.zeros((2, 7, 8), np.float32),
        waypoints=np.zeros((3, 50, 7), np.float32),
        scene_id=np.zeros(2, np.int64),
    )
    with pytest.raises(ValueError, match="expected alpha"):
        load_training_arrays(tmp_path / "empty", "polynomial")
    with pytest.raises(ValueError, match="space must be one of"):
        load_training_arrays(tmp_path / "empty", "joint")


def test_normalise_round_trip_and_range():
    x = torch.randn(100, 7, 8) * torch.linspace(0.1, 2, 7)[:, None]
    x[:, 3] = 0.5  # a joint that never moves
    norm = Normalisation.fit(x)
    n = norm.normalise(x)
    assert torch.allclose(n.amin(dim=(0, 2))[[0, 1, 2, 4, 5, 6]], torch.tensor(-1.0))
    assert torch.allclose(n.amax(dim=(0, 2))[[0, 1, 2, 4, 5, 6]], torch.tensor(1.0))
    assert torch.allclose(n[:, 3], torch.tensor(0.0), atol=1e-4)
    assert torch.allclose(norm.denormalise(n), x, atol=1e-6)
    # Per joint, so it commutes with the Bernstein decode (columns of B sum to 1); the
    # still joint's 1e-3 rad range would amplify float32 rounding, so it is left out.
    moving = [0, 1, 2, 4, 5, 6]
    assert torch.allclose(bernstein.decode(n)[:, moving], norm.normalise(bernstein.decode(x))[:, moving], atol=1e-5)
    again = Normalisation.from_dict(norm.to_dict())
    assert torch.equal(again.low, norm.low) and torch.equal(again.high, norm.high)
    with pytest.raises(ValueError, match="bad normalisation"):
        Normalisation.from_dict({"kind": "meanstd"})


# ----------------------------------------------------------------------------- sampling


class LineOracle(nn.Module):
    """The exact epsilon for data that are straight lines: x_0 follows from x_t's (clean) ends."""

    def __init__(self, schedule):
        super().__init__()
        self.config, self.schedule = ModelConfig(), schedule
        self.unused = nn.Parameter(torch.zeros(()))  # the sampler finds the device through it

    def forward(self, x, t, fast=False):  # TemporalUNet's signature; exact either way
        x0 = x[..., :1] + (x[..., -1:] - x[..., :1]) * torch.linspace(0, 1, x.shape[-1])
        s = self.schedule
        return (x - s.sqrt_alphas_cumprod[t][:, None, None] * x0) / s.sqrt_one_minus_alphas_cumprod[t][:, None, None]


def test_sampler_with_the_exact_epsilon_returns_the_line():
    schedule = cosine_schedule()
    norm = Normalisation(torch.full((7,), -2.0), torch.linspace(1.0, 2.0, 7))
    start, goal = torch.linspace(-1, 0.5, 7), torch.linspace(0.9, -1.5, 7)
    x = sample_prior(LineOracle(schedule), schedule, norm, 5, start, goal, torch.Generator().manual_seed(0))
    line = start[:, None] + (goal - start)[:, None] * torch.linspace(0, 1, 8)
    assert x.shape == (5, 7, 8) and torch.allclose(x, line.expand(5, 7, 8), atol=1e-5)


def test_every_step_keeps_start_and_goal_exactly():
    model = TemporalUNet(SMALL).eval()
    schedule = cosine_schedule()
    norm = Normalisation(torch.full((7,), -2.9), torch.full((7,), 2.9))
    start, goal = torch.rand(6, 7) - 0.5, torch.rand(6, 7) + 0.3  # one start and goal per sample
    steps = list(prior_steps(model, schedule, norm, 6, start, goal, torch.Generator().manual_seed(1)))
    assert [s.t for s in steps] == list(range(63, -1, -1))
    for s in steps:
        assert s.x.shape == (6, 7, 8)
        assert torch.equal(s.x[..., 0], start) and torch.equal(s.x[..., -1], goal)
    again = sample_prior(model, schedule, norm, 6, start, goal, torch.Generator().manual_seed(1))
    assert torch.equal(again, steps[-1].x)
    with pytest.raises(ValueError, match=r"start must have shape \(7,\) or \(6, 7\), got \(6,\)"):
        sample_prior(model, schedule, norm, 6, start[0, :6], goal)
    with pytest.raises(ValueError, match="schedule has 32 steps but the model was trained with T = 64"):
        sample_prior(model, cosine_schedule(32), norm, 6, start, goal)


def test_denoise_step_adds_guidance_to_the_mean_and_keeps_leading_dims():
    model = TemporalUNet(SMALL).eval()
    schedule = cosine_schedule()
    x_t = torch.randn(2, 3, 7, 8)  # (guides, samples, joints, control points)
    guidance = torch.randn(2, 3, 7, 8)
    plain = denoise_step(model, schedule, x_t, 0)
    assert plain.shape == (2, 3, 7, 8)
    assert torch.allclose(denoise_step(model, schedule, x_t, 0, guidance=guidance), plain + guidance)
    a = denoise_step(model, schedule, x_t, 10, torch.Generator().manual_seed(3), guidance)
    b = denoise_step(model, schedule, x_t, 10, torch.Generator().manual_seed(3))
    assert torch.allclose(a - b, guidance, atol=1e-6)


# ----------------------------------------------------------------------------- checkpoints


def saved(tmp_path, config=SMALL, name="prior.pt", families=("lines",)):
    model = TemporalUNet(config)
    norm = Normalisation(torch.full((7,), -1.0), torch.full((7,), 1.0))
    card = {
        "data": {"trajectories": 10, "scenes": 3, "families": list(families), "path": "data"},
        "steps": 5,
        "final_loss": 0.25,
        "date": "2025-01-01",
        "space": config.space,
        "parameters": parameter_count(model),
        "command": "python -m gpd_viz train data",
    }
    return save_checkpoint(tmp_path / name, model.state_dict(), config, norm, card), model


def test_a_card_gives_a_weighted_mix_of_families_as_shares(tmp_path):
    path, _ = saved(tmp_path, families=("box", "cubby_hard", "box", "box"))
    assert "- families: box 3/4, cubby_hard 1/4 (shares of the scenes)\n" in write_model_card(path).read_text()


def test_checkpoint_round_trip_with_weights_only(tmp_path):
    path, model = saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == FORMAT and raw["config"] == SMALL.to_dict()
    loaded, config, norm, card = load_checkpoint(path, expected_space="polynomial")
    assert config == SMALL and not loaded.training and card["steps"] == 5
    assert all(torch.equal(a, b) for a, b in zip(loaded.state_dict().values(), model.state_dict().values()))
    assert torch.equal(norm.high, torch.ones(7))
    assert saved(tmp_path, default_config("waypoint"), "w.pt")[0].stat().st_size < 25e6  # the larger default
    text = write_model_card(path).read_text()
    assert path.with_suffix(".md").exists()
    for needle in (
        "trajectories: 10",
        "families: lines",
        "steps: 5",
        "0.25",
        "2025-01-01",
        "base 8",
        f"parameters: {parameter_count(model)}",
        "python -m gpd_viz train data",
    ):
        assert needle in text


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt not found"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match="junk.pt: not a readable torch checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    path, model = saved(tmp_path)
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match="cut.pt: not a readable torch checkpoint"):
        load_checkpoint(tmp_path / "cut.pt")
    raw = torch.load(path, weights_only=True)
    torch.save(dict(raw, format="other/2"), tmp_path / "tag.pt")
    with pytest.raises(ValueError, match="wrong format tag 'other/2'"):
        load_checkpoint(tmp_path / "tag.pt")
    torch.save(dict(raw, format=TRAIN_STATE_FORMAT), tmp_path / "state.pt")
    with pytest.raises(ValueError, match="training state"):
        load_checkpoint(tmp_path / "state.pt")
    torch.save(dict(raw, config=dict(raw["config"], base=16)), tmp_path / "shape.pt")
    with pytest.raises(
        ValueError,
        match=r"does not match the weights: .*weight has shape \(8, 7, 3\) in the file, "
        r"\(16, 7, 3\) for the config",
    ):
        load_checkpoint(tmp_path / "shape.pt")
    with pytest.raises(ValueError, match="'polynomial' space, expected 'waypoint'"):
        load_checkpoint(path, expected_space="waypoint")
    # The card's robot: none named is the Panda; a record that does not fit the channels is refused.
    assert load_checkpoint(path)[3]["robot"]["joints"] == [f"panda_joint{i}" for i in range(1, 8)]
    six = {"urdf": "xarm6.urdf", "joints": [f"joint{i}" for i in range(1, 7)]}
    torch.save(dict(raw, card=dict(raw["card"], robot=six)), tmp_path / "six.pt")
    with pytest.raises(ValueError, match="six.pt: card.robot has 6 joints, the model has 7 channels"):
        load_checkpoint(tmp_path / "six.pt")
    torch.save(dict(raw, card=dict(raw["card"], robot="panda")), tmp_path / "named.pt")
    with pytest.raises(ValueError, match="named.pt: card.robot must be"):
        load_checkpoint(tmp_path / "named.pt")
    torch.save([1, 2], tmp_path / "list.pt")
    with pytest.raises(ValueError, match="holds a list"):
        load_checkpoint(tmp_path / "list.pt")


@pytest.mark.parametrize(
    "damage, message",
    [
        (dict(ema_state_dict=5), "ema_state_dict must map weight names to tensors, got int"),
        (
            dict(ema_state_dict={"time_mlp.1.weight": 3}),
            r"ema_state_dict must map weight names to tensors; not tensors: time_mlp.1.weight \(int\)",
        ),
        (dict(config=5), "bad model config: must be a dict of fields, got int"),
        (dict(config={"base": "sixteen"}), "bad model config: base must be an int, got 'sixteen'"),
    ],
)
def test_checkpoint_with_values_of_the_wrong_kind_is_named(tmp_path, damage, message):
    path, _ = saved(tmp_path)
    torch.save(dict(torch.load(path, weights_only=True), **damage), tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=f"bad.pt: {message}"):
        load_checkpoint(tmp_path / "bad.pt")


def test_respaced_schedule_keeps_alpha_bar_at_kept_steps_and_samples_in_fewer_steps():
    from gpd_viz.diffusion.schedule import respaced

    full = cosine_schedule(64)
    short = respaced(full, 16)
    assert short.steps == 16 and short.model_steps[0] == 0 and short.model_steps[-1] == 63
    assert torch.allclose(short.alphas_cumprod, full.alphas_cumprod[short.model_steps])
    assert respaced(full, 64) is full
    with pytest.raises(ValueError, match="within 1..64"):
        respaced(full, 65)
    model = TemporalUNet(ModelConfig(T=64)).eval()
    seen = []
    model.register_forward_hook(lambda m, args, out: seen.append(int(args[1][0])))
    norm = Normalisation(-torch.ones(7), torch.ones(7))
    x = sample_prior(model, short, norm, 3, torch.zeros(7), torch.ones(7) * 0.5, torch.Generator().manual_seed(0))
    assert seen == short.model_steps.flip(0).tolist() and torch.isfinite(x).all()
