"""Diffuser-style temporal UNet that predicts the DDPM noise epsilon.

Input x (B, C, L): C = 7 joints along channels, L positions along time, either the
8 Bernstein control points ("polynomial" space) or the 50 waypoints ("waypoint"
space, the MPD-style baseline). Output: epsilon, same shape.

    down, per level i:  h = Res(Res(h)); skip_i = h; h = Down(h)   (no Down at the last level)
    mid:                h = Res(Res(h))
    up, i = last .. 0:  h = Res(Res(cat(h, skip_i))); h = Up(h)    (no Up at level 0)
    out:                eps = Conv1d_1x1(Conv1dBlock(h))

Each Res is two Conv1d -> GroupNorm -> Mish blocks with the time embedding added
after the first, as in Diffuser (Janner et al. 2022). One change: Diffuser never
uses the level-0 skip, so full-resolution input reaches the output only through
a stride-2 conv; here the up path ends at level 0 with that skip. On 8-point
straight-line data Diffuser's layout (base 8) stalled at loss 0.58 after 1500
steps, this one reached 0.27 after 600.

Level i has ``base * mults[i]`` channels and each Down halves the length, so the
length must be divisible by 2^(levels-1): 8 -> 4 -> 2 works as is for mults of
length 3; 50 is padded to 52 internally (edge replication, so the padded end
continues the goal rather than jumping to 0) and the output is cropped back to 50.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

SPACES = {"polynomial": 8, "waypoint": 50}  # space -> default length (control points / waypoints)


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild the denoiser and its schedule; stored in checkpoints."""

    space: str = "polynomial"  # "polynomial" (control points) or "waypoint" (baseline)
    channels: int = 7  # joints
    length: int = 0  # positions along time; 0 means the space's default (8 or 50)
    base: int = 16  # channels of the first level
    mults: tuple[int, ...] = (1, 2, 4)  # channel multiplier per level; len - 1 downsamplings
    time_dim: int = 32  # size of the timestep embedding
    kernel_size: int = 3
    groups: int = 8  # GroupNorm groups; must divide every level's channels
    T: int = 64  # diffusion steps
    schedule: str = "cosine"

    def __post_init__(self):
        if self.space not in SPACES:
            raise ValueError(f"space must be one of {', '.join(SPACES)}, got {self.space!r}")
        object.__setattr__(self, "mults", tuple(int(m) for m in self.mults))
        if self.length == 0:
            object.__setattr__(self, "length", SPACES[self.space])
        problems = []
        if self.channels < 1:
            problems.append(f"channels must be >= 1, got {self.channels}")
        if self.length < 2:
            problems.append(f"length must be >= 2, got {self.length}")
        if not self.mults or min(self.mults) < 1:
            problems.append(f"mults must be positive integers, got {list(self.mults)}")
        elif any(self.base * m % self.groups for m in self.mults):
            problems.append(f"groups={self.groups} must divide base * mult for every mult "
                            f"(base={self.base}, mults={list(self.mults)})")
        if self.time_dim < 2 or self.time_dim % 2:
            problems.append(f"time_dim must be even and >= 2, got {self.time_dim}")
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            problems.append(f"kernel_size must be odd, got {self.kernel_size}")
        if self.T < 1:
            problems.append(f"T must be >= 1, got {self.T}")
        if self.schedule != "cosine":
            problems.append(f"schedule must be 'cosine', got {self.schedule!r}")
        if problems:
            raise ValueError("bad model config: " + "; ".join(problems))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["mults"] = list(self.mults)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"bad model config: unknown keys {unknown}")
        return cls(**d)


def default_config(space: str) -> ModelConfig:
    """The shipped sizes: small, since the planner runs the network 64 times per plan on CPU.

    8 control points need little: kernel 3 over 8 -> 4 -> 2 already sees the whole
    trajectory at the bottom level, and base 16 keeps a 224-sample step fast on CPU.
    The waypoint baseline has the same widths with MPD's kernel 5 over 50 -> 25 -> 13
    (273 k parameters against 182 k), so that the comparison is of the trajectory
    representation, not of network size (MPD's base 32 is 1.0 M parameters and trains
    2.3x slower here).
    """
    if space == "polynomial":
        return ModelConfig(space, base=16, kernel_size=3)
    return ModelConfig(space, base=16, kernel_size=5)


class SinusoidalEmbedding(nn.Module):
    """e(t)_i = sin(t w_i) for i < d/2, cos(t w_{i-d/2}) otherwise, w_i = 10000^(-i / (d/2 - 1))."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half) / max(half - 1, 1))
        self.register_buffer("freqs", freqs, persistent=False)  # derived, so not in checkpoints

    def forward(self, t: torch.Tensor) -> torch.Tensor:  # (B,) -> (B, dim)
        angles = t.to(self.freqs.dtype)[:, None] * self.freqs[None]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class Mish(nn.Module):
    """mish(x) = x tanh(softplus(x)) = x n / (n + 2) with n = e^x (e^x + 2).

    Same function as nn.Mish, written with exp and arithmetic because torch's CPU
    mish kernel is about 3x slower, and the planner runs this on CPU. x is clamped
    at 20 before exp (n / (n + 2) is already 1 in float32 there) so e^x cannot overflow.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e = torch.exp(x.clamp(max=20.0))
        n = e * (e + 2)
        return x * n / (n + 2)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length preserved."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, groups: int):
        super().__init__(nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(groups, c_out), Mish())


class ResidualTemporalBlock(nn.Module):
    """out = block2(block1(x) + W mish(e(t)) + b) + skip(x); skip is a 1x1 conv when channels change.

    Diffuser applies Mish to the embedding inside every block; here the caller passes
    mish(e(t)) computed once, which is the same function with fewer kernel launches.
    """

    def __init__(self, c_in: int, c_out: int, time_dim: int, kernel_size: int, groups: int):
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel_size, groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel_size, groups)
        self.time = nn.Linear(time_dim, c_out)
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:  # (B, c_in, L), (B, time_dim)
        h = self.block1(x) + self.time(emb)[:, :, None]
        return self.block2(h) + self.skip(x)  # (B, c_out, L)


class TemporalUNet(nn.Module):
    """epsilon_theta(x_t, t): (B, channels, length), (B,) integer steps -> (B, channels, length)."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        c, k, g, td = config.channels, config.kernel_size, config.groups, config.time_dim
        widths = [config.base * m for m in config.mults]  # channels per level
        levels = len(widths)
        multiple = 2 ** (levels - 1)  # every Down halves the length
        self.padded_length = -(-config.length // multiple) * multiple

        # e(t) -> Linear -> Mish -> Linear -> Mish; the final Mish is the per-block one, hoisted.
        self.time_mlp = nn.Sequential(SinusoidalEmbedding(td), nn.Linear(td, 4 * td), Mish(),
                                      nn.Linear(4 * td, td), Mish())
        self.downs = nn.ModuleList()
        c_prev = c
        for i, w in enumerate(widths):
            last = i == levels - 1
            self.downs.append(nn.ModuleList([
                ResidualTemporalBlock(c_prev, w, td, k, g),
                ResidualTemporalBlock(w, w, td, k, g),
                nn.Identity() if last else nn.Conv1d(w, w, 3, stride=2, padding=1),
            ]))
            c_prev = w
        self.mid = nn.ModuleList([ResidualTemporalBlock(c_prev, c_prev, td, k, g),
                                  ResidualTemporalBlock(c_prev, c_prev, td, k, g)])
        self.ups = nn.ModuleList()
        for i in reversed(range(levels)):  # level i joins its skip, then goes up to level i - 1
            w_out = widths[max(i - 1, 0)]
            self.ups.append(nn.ModuleList([
                ResidualTemporalBlock(2 * widths[i], w_out, td, k, g),
                ResidualTemporalBlock(w_out, w_out, td, k, g),
                nn.ConvTranspose1d(w_out, w_out, 4, stride=2, padding=1) if i > 0 else nn.Identity(),
            ]))
        self.final = nn.Sequential(Conv1dBlock(widths[0], widths[0], k, g), nn.Conv1d(widths[0], c, 1))

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        length = x.shape[-1]
        if x.shape[1:] != (self.config.channels, self.config.length):
            raise ValueError(f"expected input (B, {self.config.channels}, {self.config.length}), "
                             f"got {tuple(x.shape)}")
        if length != self.padded_length:
            x = F.pad(x, (0, self.padded_length - length), mode="replicate")  # (B, C, L_pad)
        emb = self.time_mlp(t)  # (B, time_dim), already through the blocks' Mish
        h, skips = x, []
        for block1, block2, down in self.downs:
            h = block2(block1(h, emb), emb)
            skips.append(h)
            h = down(h)
        for block in self.mid:
            h = block(h, emb)
        for block1, block2, up in self.ups:  # deepest skip first, each the same length as h
            h = block2(block1(torch.cat([h, skips.pop()], dim=1), emb), emb)
            h = up(h)
        return self.final(h)[..., :length]  # (B, C, L)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
