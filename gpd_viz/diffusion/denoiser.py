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

``forward(x, t)`` is the reference, used for training. Sampling calls ``forward(x, t, fast=True)``
(or ``inference()`` directly): :class:`FastUNet`, the same function for one step shared by the
batch, without autograd; on one CPU thread about 4x faster for the polynomial model at 32 samples
and 3x at 224, 1.2x for the waypoint model, whose longer convs are arithmetic-bound.
"""

from __future__ import annotations

import math
import operator
from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

from ..choices import Choice


class Space(Choice):
    """What the model denoises: Bernstein control points, or waypoints (the MPD-style baseline)."""

    POLYNOMIAL = "polynomial"
    WAYPOINT = "waypoint"


SPACES = {Space.POLYNOMIAL: 8, Space.WAYPOINT: 50}  # space -> default length (control points / waypoints)


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild the denoiser and its schedule; stored in checkpoints."""

    space: Space = Space.POLYNOMIAL  # a plain string is parsed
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
        object.__setattr__(self, "space", Space.parse(self.space, "space"))
        object.__setattr__(self, "mults", tuple(int(m) for m in self.mults))
        if self.length == 0:
            object.__setattr__(self, "length", SPACES[self.space])
        problems = []
        if self.channels < 1:
            problems.append(f"channels must be >= 1, got {self.channels}")
        if self.length < 2:
            problems.append(f"length must be >= 2, got {self.length}")
        if self.base < 1:
            problems.append(f"base must be >= 1, got {self.base}")
        if self.groups < 1:
            problems.append(f"groups must be >= 1, got {self.groups}")
        if not self.mults or min(self.mults) < 1:
            problems.append(f"mults must be positive integers, got {list(self.mults)}")
        # a base or groups below 1 is named above (and groups 0 would raise ZeroDivisionError here)
        elif self.base >= 1 and self.groups >= 1 and any(self.base * m % self.groups for m in self.mults):
            problems.append(
                f"groups={self.groups} must divide base * mult for every mult "
                f"(base={self.base}, mults={list(self.mults)})"
            )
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
        d["space"] = self.space.value  # plain types only in checkpoints
        return d

    @classmethod
    def from_dict(cls, d: object) -> ModelConfig:
        """The config of ``to_dict``'s dict; ValueError naming the field for a key or value of the wrong kind."""
        if not isinstance(d, dict):
            raise ValueError(f"bad model config: must be a dict of fields, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known, key=str)
        if unknown:
            raise ValueError(f"bad model config: unknown keys {unknown}")
        for name, value in d.items():
            kind = _KINDS.get(name, "an int")
            if not _is_kind(value, kind):
                raise ValueError(f"bad model config: {name} must be {kind}, got {value!r}")
        return cls(**d)


_KINDS = {"space": "a string", "schedule": "a string", "mults": "a list of ints"}  # ModelConfig's others: an int


def _is_kind(value: object, kind: str) -> bool:
    if kind == "a string":
        return isinstance(value, str)
    if kind == "a list of ints":
        return isinstance(value, (list, tuple)) and all(_is_kind(m, "an int") for m in value)
    return isinstance(value, int) and not isinstance(value, bool)  # True is an int to Python, not a size


def default_config(space: Space | str) -> ModelConfig:
    """The shipped sizes: small, since the planner runs the network 64 times per plan on CPU.

    8 control points need little: kernel 3 over 8 -> 4 -> 2 already sees the whole
    trajectory at the bottom level, and base 16 keeps a 224-sample step fast on CPU.
    The waypoint baseline has the same widths with MPD's kernel 5 over 50 -> 25 -> 13
    (273 k parameters against 182 k), so that the comparison is of the trajectory
    representation, not of network size (MPD's base 32 is 1.0 M parameters and trains
    2.3x slower here).
    """
    if Space.parse(space, "space") == Space.POLYNOMIAL:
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
        super().__init__(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2), nn.GroupNorm(groups, c_out), Mish()
        )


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
        self.time_mlp = nn.Sequential(
            SinusoidalEmbedding(td), nn.Linear(td, 4 * td), Mish(), nn.Linear(4 * td, td), Mish()
        )
        self.downs = nn.ModuleList()
        c_prev = c
        for i, w in enumerate(widths):
            last = i == levels - 1
            self.downs.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(c_prev, w, td, k, g),
                        ResidualTemporalBlock(w, w, td, k, g),
                        nn.Identity() if last else nn.Conv1d(w, w, 3, stride=2, padding=1),
                    ]
                )
            )
            c_prev = w
        self.mid = nn.ModuleList(
            [ResidualTemporalBlock(c_prev, c_prev, td, k, g), ResidualTemporalBlock(c_prev, c_prev, td, k, g)]
        )
        self.ups = nn.ModuleList()
        for i in reversed(range(levels)):  # level i joins its skip, then goes up to level i - 1
            w_out = widths[max(i - 1, 0)]
            self.ups.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(2 * widths[i], w_out, td, k, g),
                        ResidualTemporalBlock(w_out, w_out, td, k, g),
                        nn.ConvTranspose1d(w_out, w_out, 4, stride=2, padding=1) if i > 0 else nn.Identity(),
                    ]
                )
            )
        self.final = nn.Sequential(Conv1dBlock(widths[0], widths[0], k, g), nn.Conv1d(widths[0], c, 1))
        self._fast: FastUNet | None = None  # inference()'s cache; a plain attribute, so not in state_dict

    def forward(self, x: torch.Tensor, t: torch.Tensor, fast: bool = False) -> torch.Tensor:
        """eps for x (B, C, L) at steps t (B,); fast=True: through inference(), for sampling.

        The fast path needs one step for the whole batch and no autograd; it goes through this
        call rather than inference() directly so that forward hooks (step recorders, timers) still see it.
        """
        _check_input(self.config, x)
        if fast:
            step = int(t[0])
            if not bool((t == step).all()):
                raise ValueError("fast=True needs one integer step shared by the whole batch")
            return self.inference()(x, step)
        length = x.shape[-1]
        if length != self.padded_length:
            x = F.pad(x, (0, self.padded_length - length), mode="replicate")  # (B, C, L_pad)
        emb = self.time_mlp(t)  # (B, time_dim), already through the blocks' Mish
        return self.final(_levels(self.downs, self.mid, self.ups, x, emb))[..., :length]  # (B, C, L)

    def inference(self) -> FastUNet:
        """The fast inference path for the current weights: built on first use, rebuilt once any weight
        changes (optimiser step, load_state_dict, .to()); changes made through ``.data`` go unseen."""
        if self._fast is None or not self._fast.is_current():
            self._fast = FastUNet(self)
        return self._fast


def _levels(downs, mid, ups, h: torch.Tensor, time) -> torch.Tensor:
    """The UNet's walk down, through the middle and up, for the plain blocks (time: the embedding) and
    the fast ones (time: the step). Joining a skip is a concatenation along dim 1, which is the channel
    axis of (B, C, L) and, for channel-major flattened (B, C * L) activations, the same join."""
    skips = []
    for block1, block2, down in downs:
        h = block2(block1(h, time), time)
        skips.append(h)
        h = down(h)
    for block in mid:
        h = block(h, time)
    for block1, block2, up in ups:  # deepest skip first, each the same length as h
        h = block2(block1(torch.cat([h, skips.pop()], dim=1), time), time)
        h = up(h)
    return h


def _check_input(config: ModelConfig, x: torch.Tensor) -> None:
    if x.shape[1:] != (config.channels, config.length):
        raise ValueError(f"expected input (B, {config.channels}, {config.length}), got {tuple(x.shape)}")


# ----------------------------------------------------------------------------- fast inference
#
# On one CPU thread at the planner's batch sizes the reference forward is dominated by fixed
# per-call costs, not arithmetic: ~180 nn.Module calls, the oneDNN conv kernel's ~50 us per call
# whatever the size, and a time MLP and 14 projections recomputed for every sample although
# sampling uses one step per batch. FastUNet removes these; the arithmetic is the same up to
# float rounding. Its activations travel flattened, (B, C * L), the form its matrix products take.

UNROLL_MAX = 1 << 16  # most entries of a conv's unrolled matrix (256 KB of float32); larger ones stay convs


def _without_bias(conv: nn.Conv1d | nn.ConvTranspose1d, x: torch.Tensor) -> torch.Tensor:
    if isinstance(conv, nn.ConvTranspose1d):
        return F.conv_transpose1d(
            x, conv.weight, None, conv.stride, conv.padding, conv.output_padding, conv.groups, conv.dilation
        )
    return F.conv1d(x, conv.weight, None, conv.stride, conv.padding, conv.dilation, conv.groups)


def _centred(m: torch.Tensor, groups: int) -> torch.Tensor:
    """m (..., O * L) less its mean over each group's run of (O / groups) * L entries."""
    runs = m.unflatten(-1, (groups, -1))
    return (runs - runs.mean(-1, keepdim=True)).flatten(-2)


def _mish_add(z: torch.Tensor, addend: torch.Tensor | None, two: torch.Tensor) -> torch.Tensor:
    """mish(z) + addend by Mish's formula, in place on its own temporaries.

    ``two`` is 2 as a 0-dim tensor: a Python 2 would be wrapped and cast on every call (~3 us each).
    """
    e = z.clamp(max=20.0).exp_()
    n = (e + two).mul_(e)
    ratio = n.div_(n + two)
    return ratio.mul_(z) if addend is None else torch.addcmul(addend, z, ratio)


class _FastConv:
    """A Conv1d or ConvTranspose1d of the UNet at its fixed input length, on flattened activations.

    Where the unrolled matrix is small (the polynomial model's lengths 8, 4, 2), the conv is one
    matrix product, conv(x).flatten(1) = x.flatten(1) @ matrix + bias, row i of the matrix being
    the conv of the i-th unit input: a few us, where the conv kernel costs ~50 us. Otherwise
    (waypoints) it is the conv module itself.
    """

    def __init__(self, conv: nn.Conv1d | nn.ConvTranspose1d, length: int):
        w, self.conv, self.matrix, self.bias = conv.weight, conv, None, None
        self.in_shape = (conv.in_channels, length)
        probe = torch.zeros(1, *self.in_shape, dtype=w.dtype, device=w.device)
        self.shape = tuple(_without_bias(conv, probe).shape[1:])  # (O, L_out)
        inputs = math.prod(self.in_shape)
        if inputs * math.prod(self.shape) <= UNROLL_MAX:
            unit = torch.eye(inputs, dtype=w.dtype, device=w.device).view(inputs, *self.in_shape)
            self.matrix = _without_bias(conv, unit).flatten(1)  # (C * L, O * L_out)
            self.bias = conv.bias.repeat_interleave(self.shape[1])

    def unflattened(self, x: torch.Tensor) -> torch.Tensor:
        """The conv module's output (B, O, L_out) for flattened x; for convs not unrolled."""
        return self.conv(x.view(-1, *self.in_shape))

    def __call__(self, x: torch.Tensor) -> torch.Tensor:  # (B, C * L) -> (B, O * L_out)
        if self.matrix is None:
            return self.unflattened(x).flatten(1)
        return torch.addmm(self.bias, x, self.matrix)


class _FastConvBlock:
    """Conv1dBlock (conv -> GroupNorm -> Mish) at a fixed input length, plus an optional addend.

    With an unrolled conv, GroupNorm is matrix products too (native GroupNorm is slow on short
    rows): each group is a contiguous run of the flattened output, so the conv's matrix and bias
    centred per run give zero group means, ``mean_square`` (eps as its bias) averages squares per
    group, and ``spread`` takes the (B, groups) reciprocal std back to every entry, times gamma.
    """

    def __init__(self, block: Conv1dBlock, length: int):
        conv, self.norm = block[0], block[1]
        w, groups = conv.weight, self.norm.num_groups
        self.conv = _FastConv(conv, length)
        self.two = torch.tensor(2.0, dtype=w.dtype, device=w.device)
        if self.conv.matrix is not None:
            (channels, positions), run = self.conv.shape, math.prod(self.conv.shape) // groups
            self.matrix, self.bias = _centred(self.conv.matrix, groups), _centred(self.conv.bias, groups)
            member = F.one_hot(torch.arange(channels * positions, device=w.device) // run, groups).to(w.dtype)
            self.mean_square = member / run  # (O * L, groups)
            self.eps = torch.full((groups,), self.norm.eps, dtype=w.dtype, device=w.device)
            self.spread = member.T * self.norm.weight.repeat_interleave(positions)  # (groups, O * L)
            self.shift = self.norm.bias.repeat_interleave(positions)

    def __call__(self, x: torch.Tensor, addend: torch.Tensor | None = None) -> torch.Tensor:
        if self.conv.matrix is None:
            return _mish_add(self.norm(self.conv.unflattened(x)).flatten(1), addend, self.two)
        h = torch.addmm(self.bias, x, self.matrix)  # (B, O * L), zero group means
        rstd = torch.addmm(self.eps, h * h, self.mean_square).rsqrt_()  # (B, groups)
        return _mish_add(torch.addcmul(self.shift, h, rstd @ self.spread), addend, self.two)


class _FastResidual:
    """ResidualTemporalBlock at a fixed input length, with its time term kept per step (``add_step``)."""

    def __init__(self, block: ResidualTemporalBlock, length: int):
        self.block1 = _FastConvBlock(block.block1, length)
        self.block2 = _FastConvBlock(block.block2, length)
        self.skip = block.skip if isinstance(block.skip, nn.Identity) else _FastConv(block.skip, length)
        self.time, self.length = block.time, length
        self.rows: dict[int, torch.Tensor] = {}

    def add_step(self, step: int, emb: torch.Tensor) -> None:
        # (1, O * L): repeated along positions, so that adding it broadcasts over the batch only.
        self.rows[step] = self.time(emb).repeat_interleave(self.length, dim=1)

    def __call__(self, x: torch.Tensor, step: int) -> torch.Tensor:
        return self.block2(self.block1(x, self.rows[step]), self.skip(x))


def _fast_resample(module: nn.Module, length: int) -> tuple[nn.Module | _FastConv, int]:
    """A Down / Up conv (nn.Identity at the ends, kept as is) and its output length."""
    if isinstance(module, nn.Identity):
        return module, length
    conv = _FastConv(module, length)
    return conv, conv.shape[1]


class FastUNet:
    """TemporalUNet's forward for sampling: eps for x (B, C, L) at one step shared by the batch.

    Built for the weights as they are at construction, so a changed net needs a new one
    (``TemporalUNet.inference()`` keeps one and rebuilds it when the weights change): convs on
    short lengths as matrix products (_FastConv), GroupNorm there as matrix products
    (_FastConvBlock), no module calls, and the time embedding with every block's projection of it
    computed once per distinct step and kept. Inference only: it refuses
    to run with autograd enabled, where it would silently cut the graph.
    """

    def __init__(self, net: TemporalUNet):
        self.config, self.padded_length, self.time_mlp = net.config, net.padded_length, net.time_mlp
        # Where each weight lives, read directly on every is_current(): net.parameters() walks the
        # module tree (~250 us), a tenth of a forward pass.
        self._slots = [(m._parameters, name) for m in net.modules() for name in m._parameters]
        self._params = [slots[name] for slots, name in self._slots]
        self._weights = self._versions(self._params)
        with torch.no_grad():
            self._build(net)

    def _build(self, net: TemporalUNet) -> None:
        length, self.downs, self.ups = net.padded_length, [], []
        for block1, block2, down in net.downs:
            down, out = _fast_resample(down, length)
            self.downs.append((_FastResidual(block1, length), _FastResidual(block2, length), down))
            length = out
        self.mid = [_FastResidual(block, length) for block in net.mid]
        for block1, block2, up in net.ups:
            up, out = _fast_resample(up, length)
            self.ups.append((_FastResidual(block1, length), _FastResidual(block2, length), up))
            length = out
        self.final = _FastConvBlock(net.final[0], length)
        self.out = _FastConv(net.final[1], length)
        self.residuals = [r for level in self.downs + self.ups for r in level[:2]] + self.mid
        self.steps: set[int] = set()  # the steps whose time terms the residual blocks hold

    @staticmethod
    def _versions(params: list[torch.Tensor]) -> list[tuple[int, int]]:
        return [(p.data_ptr(), p._version) for p in params]

    def is_current(self) -> bool:
        """Whether the net's weights are still the tensors it was built from, unchanged in place."""
        params = [slots[name] for slots, name in self._slots]
        return all(map(operator.is_, params, self._params)) and self._versions(params) == self._weights

    def _add_step(self, step: int) -> None:
        emb = self.time_mlp(torch.full((1,), step, device=self._params[0].device))
        for block in self.residuals:
            block.add_step(step, emb)
        self.steps.add(step)

    def __call__(self, x: torch.Tensor, step: int) -> torch.Tensor:
        if torch.is_grad_enabled():
            raise RuntimeError("FastUNet is for inference: call it under torch.no_grad() or torch.inference_mode()")
        _check_input(self.config, x)
        if step not in self.steps:
            self._add_step(step)
        length = x.shape[-1]
        if length != self.padded_length:
            x = F.pad(x, (0, self.padded_length - length), mode="replicate")  # (B, C, L_pad)
        h = _levels(self.downs, self.mid, self.ups, x.flatten(1), step)
        return self.out(self.final(h)).view(-1, *self.out.shape)[..., :length]  # (B, C, L)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
