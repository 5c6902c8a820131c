"""DDPM noise schedule (Ho et al. 2020) with the cosine betas of Nichol & Dhariwal 2021.

Indices run t = 0 .. T-1 as in Diffuser / MPD: x_t is the sample after t + 1
noising steps, so t = 0 is the least noisy level and t = T-1 is (almost) pure noise.

    alpha_bar(t) = f(t + 1) / f(0),   f(u) = cos((u / T + s) / (1 + s) * pi / 2)^2,  s = 0.008
    beta_t       = clip(1 - alpha_bar_t / alpha_bar_{t-1}, 0, 0.999)
    q(x_t | x_0) = N(sqrt(alpha_bar_t) x_0, (1 - alpha_bar_t) I)

The reverse step uses the true posterior q(x_{t-1} | x_t, x_0) = N(mean, var) with

    mean = c0_t x_0 + ct_t x_t,   c0_t = beta_t sqrt(alpha_bar_{t-1}) / (1 - alpha_bar_t),
                                  ct_t = (1 - alpha_bar_{t-1}) sqrt(alpha_t) / (1 - alpha_bar_t),
    var  = beta_t (1 - alpha_bar_{t-1}) / (1 - alpha_bar_t),       alpha_bar_{-1} = 1.

var is 0 at t = 0, so its log is clipped at log(1e-20) as in Diffuser; the sampler
adds no noise at t = 0 anyway.

Respacing (Nichol & Dhariwal 2021, section 4): sampling with K < T steps keeps the
alpha_bar of K of the trained timesteps tau_0 < ... < tau_{K-1} and recomputes
beta_k = 1 - alpha_bar(tau_k) / alpha_bar(tau_{k-1}); the network is still called with
the trained index tau_k (``model_steps``), so the same model samples in fewer steps.

Coefficients are computed in float64 and stored as float32 tensors of shape (T,).
Every function here is pure and batched: ``t`` is an int or an integer tensor whose
shape is the leading shape of ``x`` (e.g. (B,) for x (B, C, L)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

DEFAULT_STEPS = 64
MAX_BETA = 0.999  # beta_{T-1} would be exactly 1 (alpha_bar_T = 0); keep the chain invertible.


@dataclass(frozen=True)
class Schedule:
    """All per-step coefficients, each a float32 tensor (T,) on one device."""

    betas: torch.Tensor
    alphas_cumprod: torch.Tensor  # alpha_bar_t
    alphas_cumprod_prev: torch.Tensor  # alpha_bar_{t-1}, with alpha_bar_{-1} = 1
    sqrt_alphas_cumprod: torch.Tensor
    sqrt_one_minus_alphas_cumprod: torch.Tensor
    sqrt_recip_alphas_cumprod: torch.Tensor  # 1 / sqrt(alpha_bar_t)
    sqrt_recipm1_alphas_cumprod: torch.Tensor  # sqrt(1 / alpha_bar_t - 1)
    posterior_mean_coef_x0: torch.Tensor  # c0_t
    posterior_mean_coef_xt: torch.Tensor  # ct_t
    posterior_variance: torch.Tensor
    posterior_log_variance_clipped: torch.Tensor
    model_steps: torch.Tensor  # (T,) long: the trained timestep each step calls the network with

    @property
    def steps(self) -> int:
        return self.betas.shape[0]

    def to(self, device: torch.device | str) -> Schedule:
        return Schedule(**{name: value.to(device) for name, value in vars(self).items()})

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor | int, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(alpha_bar_t) x_0 + sqrt(1 - alpha_bar_t) noise."""
        return _at(self.sqrt_alphas_cumprod, t, x0) * x0 + _at(self.sqrt_one_minus_alphas_cumprod, t, x0) * noise

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor | int, eps: torch.Tensor) -> torch.Tensor:
        """Invert q_sample for x_0: x_0 = x_t / sqrt(alpha_bar_t) - sqrt(1 / alpha_bar_t - 1) eps."""
        return _at(self.sqrt_recip_alphas_cumprod, t, x_t) * x_t - _at(self.sqrt_recipm1_alphas_cumprod, t, x_t) * eps

    def posterior(
        self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor | int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean (like x_t) and variance (broadcastable to x_t) of q(x_{t-1} | x_t, x_0)."""
        mean = _at(self.posterior_mean_coef_x0, t, x_t) * x0 + _at(self.posterior_mean_coef_xt, t, x_t) * x_t
        return mean, _at(self.posterior_variance, t, x_t)

    def posterior_std(self, x_t: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        """exp(log_var_clipped / 2), the noise scale of the reverse step (broadcastable to x_t)."""
        return torch.exp(0.5 * _at(self.posterior_log_variance_clipped, t, x_t))


def cosine_schedule(steps: int = DEFAULT_STEPS, s: float = 0.008, device: torch.device | str | None = None) -> Schedule:
    """The cosine schedule of Nichol & Dhariwal (Diffuser's ``cosine_beta_schedule``)."""
    if steps < 1:
        raise ValueError(f"diffusion steps T must be >= 1, got {steps}")
    u = torch.arange(steps + 1, dtype=torch.float64) / steps  # (T+1,)
    f = torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2
    betas = (1 - f[1:] / f[:-1]).clamp(0, MAX_BETA)  # (T,)
    return from_betas(betas, device)


def respaced(schedule: Schedule, steps: int) -> Schedule:
    """The schedule sampled at ``steps`` of its trained timesteps, evenly spread, first and last kept."""
    if not 1 <= steps <= schedule.steps:
        raise ValueError(f"diffusion steps must be within 1..{schedule.steps}, got {steps}")
    if steps == schedule.steps:
        return schedule
    keep = torch.linspace(0, schedule.steps - 1, steps, dtype=torch.float64).round().long()
    abar = schedule.alphas_cumprod.to(torch.float64).cpu()[keep]
    betas = 1 - abar / torch.cat([abar.new_ones(1), abar[:-1]])
    return from_betas(betas, schedule.betas.device, schedule.model_steps.cpu()[keep])


def from_betas(
    betas: torch.Tensor, device: torch.device | str | None = None, model_steps: torch.Tensor | None = None
) -> Schedule:
    """Derive every coefficient from betas (T,), in float64, returned as float32."""
    betas = betas.to(torch.float64)
    alphas = 1 - betas
    abar = torch.cumprod(alphas, 0)
    abar_prev = torch.cat([abar.new_ones(1), abar[:-1]])
    var = betas * (1 - abar_prev) / (1 - abar)
    values = dict(
        betas=betas,
        alphas_cumprod=abar,
        alphas_cumprod_prev=abar_prev,
        sqrt_alphas_cumprod=abar.sqrt(),
        sqrt_one_minus_alphas_cumprod=(1 - abar).sqrt(),
        sqrt_recip_alphas_cumprod=abar.rsqrt(),
        sqrt_recipm1_alphas_cumprod=(1 / abar - 1).sqrt(),
        posterior_mean_coef_x0=betas * abar_prev.sqrt() / (1 - abar),
        posterior_mean_coef_xt=(1 - abar_prev) * alphas.sqrt() / (1 - abar),
        posterior_variance=var,
        posterior_log_variance_clipped=var.clamp_min(1e-20).log(),  # var[0] = 0
    )
    steps = torch.arange(len(betas)) if model_steps is None else model_steps.long()
    return Schedule(
        **{name: v.to(dtype=torch.float32, device=device) for name, v in values.items()}, model_steps=steps.to(device)
    )


def _at(coef: torch.Tensor, t: torch.Tensor | int, x: torch.Tensor) -> torch.Tensor:
    """coef[t] on x's device, shaped t.shape + (1,) * k so it broadcasts over x's trailing dims."""
    coef = coef.to(x.device)
    if isinstance(t, int):
        return coef[t]
    return coef[t].reshape(t.shape + (1,) * (x.ndim - t.ndim))
