"""Bernstein-polynomial trajectories.

A trajectory of D joints over H waypoints is a degree-c Bernstein polynomial

    q(x) = sum_{j=0}^{c} alpha_j * b_{j,c}(x),    b_{j,c}(x) = C(c,j) x^j (1-x)^(c-j),

sampled at x_k = k / (H-1), k = 0..H-1. With control points alpha (D, c+1) and the
Bernstein transform B (c+1, H), B[j, k] = b_{j,c}(x_k), the waypoints are

    q = alpha @ B                                   # (D, H)

Since b_{j,c}(0) = [j == 0] and b_{j,c}(1) = [j == c], alpha[:, 0] and alpha[:, -1]
are the start and goal configurations exactly.

Bases are cached: the tensors returned by `basis` and `derivative_basis` are shared
between callers and must not be mutated in place.
"""

import functools
import math

import torch

DEGREE = 7
HORIZON = 50


@functools.lru_cache(maxsize=128)
@torch.inference_mode(False)  # A cached inference tensor would break later autograd use.
def basis(
    degree: int = DEGREE,
    horizon: int = HORIZON,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> torch.Tensor:
    """Bernstein transform B (c+1, H) with B[j, k] = C(c,j) x_k^j (1-x_k)^(c-j).

    Each column is a partition of unity: B >= 0 and B.sum(0) == 1.
    Computed in float64, then cast. The result is cached; do not mutate it.
    """
    if degree < 0:
        raise ValueError(f"degree must be >= 0, got {degree}")
    if horizon < 2:
        raise ValueError(f"horizon must be >= 2, got {horizon}")
    x = torch.linspace(0.0, 1.0, horizon, dtype=torch.float64)  # (H,)
    j = torch.arange(degree + 1, dtype=torch.float64)[:, None]  # (c+1, 1)
    binom = torch.tensor([math.comb(degree, i) for i in range(degree + 1)], dtype=torch.float64)
    b = binom[:, None] * x**j * (1.0 - x) ** (degree - j)  # (c+1, H); torch has 0**0 == 1.
    return b.to(dtype=dtype, device=device)


@functools.lru_cache(maxsize=128)
@torch.inference_mode(False)  # Same reason as `basis`.
def derivative_basis(
    order: int,
    degree: int = DEGREE,
    horizon: int = HORIZON,
    duration: float = 1.0,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> torch.Tensor:
    """Matrix D_r (c+1, H) with alpha @ D_r = d^r q / dt^r at the H waypoints.

    Time is t = x * duration, so d/dt = (1/duration) d/dx. The exact Bernstein
    derivative is

        d^r q / dx^r = c! / (c-r)! * sum_{j=0}^{c-r} (Delta^r alpha)_j b_{j,c-r}(x),

    with Delta the forward difference of control points, hence

        D_r = c! / (c-r)! / duration^r * Delta_r @ B_{c-r},   Delta_r (c+1, c+1-r).

    order 0 gives `basis`; order > degree gives zeros. Cached; do not mutate.
    """
    if order < 0:
        raise ValueError(f"order must be >= 0, got {order}")
    if order > degree:
        return torch.zeros(degree + 1, horizon, dtype=dtype, device=device)
    # torch.diff is linear along the last dim, so diffing the identity gives its matrix.
    delta = torch.diff(torch.eye(degree + 1, dtype=torch.float64), n=order, dim=1)  # (c+1, c+1-r)
    scale = math.perm(degree, order) / duration**order
    d = scale * delta @ basis(degree - order, horizon, torch.float64)  # (c+1, H)
    return d.to(dtype=dtype, device=device)


# alpha @ D_r = d^r q / dt^r at the waypoints, for r = 1, 2, 3; same keyword arguments.
velocity_basis = functools.partial(derivative_basis, 1)
acceleration_basis = functools.partial(derivative_basis, 2)
jerk_basis = functools.partial(derivative_basis, 3)


@functools.lru_cache(maxsize=128)
@torch.inference_mode(False)  # Same reason as `basis`.
def _fit_projector(degree: int, horizon: int, pin_ends: bool) -> torch.Tensor:
    """Least-squares projector P (H, k), float64 on CPU, with alpha_free = r @ P.

    For the free rows Bf of B (all rows, or the interior rows 1..c-1 when pinned),
    minimising ||alpha_free @ Bf - r||^2 gives the normal equations
    alpha_free (Bf Bf^T) = r Bf^T, so P = Bf^T (Bf Bf^T)^{-1} = solve(Bf Bf^T, Bf)^T.
    """
    b = basis(degree, horizon, torch.float64)  # (c+1, H)
    free = b[1:-1] if pin_ends else b  # (k, H)
    return torch.linalg.solve(free @ free.T, free).T  # (H, k)


def fit(q: torch.Tensor, degree: int = DEGREE, pin_ends: bool = True) -> torch.Tensor:
    """Least-squares control points alpha (..., D, c+1) for waypoints q (..., D, H).

    With pin_ends, alpha[..., 0] = q[..., 0] and alpha[..., -1] = q[..., -1] exactly,
    and the interior control points solve the constrained problem

        min ||alpha_in @ B[1:-1] - (q - q_0 B[0] - q_{H-1} B[-1])||^2.

    Without it, all c+1 control points solve min ||alpha @ B - q||^2 (residual is
    never larger). Solved in float64, returned in q's dtype; differentiable.
    """
    horizon = q.shape[-1]
    if horizon < degree + 1:
        raise ValueError(f"fit needs at least degree + 1 = {degree + 1} waypoints, got horizon {horizon}")
    if pin_ends and degree < 1:
        raise ValueError("pin_ends needs degree >= 1 (separate start and goal control points)")
    b = basis(degree, horizon, torch.float64, q.device)  # (c+1, H)
    proj = _fit_projector(degree, horizon, pin_ends).to(q.device)  # (H, k)
    q64 = q.to(torch.float64)
    if not pin_ends:
        return (q64 @ proj).to(q.dtype)
    start, goal = q[..., :1], q[..., -1:]  # (..., D, 1)
    residual = q64 - start.to(torch.float64) * b[0] - goal.to(torch.float64) * b[-1]  # (..., D, H)
    interior = (residual @ proj).to(q.dtype)  # (..., D, c-1)
    # Copy the endpoints from q itself (not via float64) so they are bitwise exact.
    return torch.cat([start, interior, goal], dim=-1)


def decode(alpha: torch.Tensor, horizon: int = HORIZON) -> torch.Tensor:
    """Waypoints q = alpha @ B (..., D, H) from control points alpha (..., D, c+1)."""
    return alpha @ basis(alpha.shape[-1] - 1, horizon, alpha.dtype, alpha.device)
