import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from gpd_viz import bernstein as bz


def _random_alpha(*shape, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g, dtype=torch.float64).to(dtype)


def test_defaults_and_shapes():
    assert bz.DEGREE == 7 and bz.HORIZON == 50
    b = bz.basis()
    assert b.shape == (8, 50) and b.dtype == torch.float32
    assert bz.basis(dtype=torch.float64).dtype == torch.float64
    assert bz.derivative_basis(2).shape == (8, 50)
    alpha = _random_alpha(3, 7, 8)
    assert bz.decode(alpha).shape == (3, 7, 50)
    assert bz.fit(bz.decode(alpha)).shape == (3, 7, 8)


def test_basis_matches_direct_formula():
    c, h = 7, 50
    x = np.linspace(0.0, 1.0, h)
    ref = np.stack([math.comb(c, j) * x**j * (1 - x) ** (c - j) for j in range(c + 1)])
    np.testing.assert_allclose(bz.basis(c, h, torch.float64).numpy(), ref, rtol=0, atol=1e-14)


def test_basis_is_cached():
    assert bz.basis(5, 20) is bz.basis(5, 20)
    assert bz.derivative_basis(2, 5, 20) is bz.derivative_basis(2, 5, 20)


def test_exact_fit_recovers_control_points_batched():
    alpha = _random_alpha(4, 7, 8, seed=1)
    q = bz.decode(alpha)  # (4, 7, 50)
    for pin_ends in (True, False):
        fitted = bz.fit(q, pin_ends=pin_ends)
        assert fitted.shape == alpha.shape and fitted.dtype == torch.float32
        assert (fitted - alpha).abs().max() < 1e-5
        assert (bz.decode(fitted) - q).abs().max() < 1e-5


def test_pinned_endpoints_exact_for_noisy_waypoints():
    g = torch.Generator().manual_seed(2)
    q = torch.randn(5, 7, 50, generator=g)  # Not a polynomial at all.
    alpha = bz.fit(q)
    assert torch.equal(alpha[..., 0], q[..., 0])
    assert torch.equal(alpha[..., -1], q[..., -1])
    # Decoding must reproduce the endpoints too (B[:, 0] and B[:, -1] are one-hot).
    q_hat = bz.decode(alpha)
    assert (q_hat[..., 0] - q[..., 0]).abs().max() < 1e-7
    assert (q_hat[..., -1] - q[..., -1]).abs().max() < 1e-7


def test_pinned_fit_is_least_squares_optimal():
    g = torch.Generator().manual_seed(3)
    q = torch.randn(7, 50, generator=g, dtype=torch.float64)
    alpha = bz.fit(q)
    loss = ((bz.decode(alpha) - q) ** 2).sum()
    # Perturbing any interior control point must not lower the residual.
    for _ in range(20):
        delta = torch.zeros_like(alpha)
        delta[:, 1:-1] = 1e-3 * torch.randn(7, 6, generator=g, dtype=torch.float64)
        assert ((bz.decode(alpha + delta) - q) ** 2).sum() >= loss


def test_unpinned_residual_not_larger_than_pinned():
    g = torch.Generator().manual_seed(4)
    q = torch.randn(6, 7, 50, generator=g)
    res_pin = (bz.decode(bz.fit(q)) - q).pow(2).sum(dim=(-2, -1))
    res_free = (bz.decode(bz.fit(q, pin_ends=False)) - q).pow(2).sum(dim=(-2, -1))
    assert torch.all(res_free <= res_pin + 1e-5)
    assert torch.all(res_free < res_pin)  # Strict for generic noise: the free fit moves the ends.


@settings(max_examples=50, deadline=None)
@given(degree=st.integers(0, 12), horizon=st.integers(2, 80))
def test_basis_partition_of_unity(degree, horizon):
    b = bz.basis(degree, horizon, torch.float64)
    assert b.shape == (degree + 1, horizon)
    assert torch.all(b >= 0)
    assert torch.allclose(b.sum(0), torch.ones(horizon, dtype=torch.float64), atol=1e-12)
    assert torch.all(b[:, 0] == torch.eye(degree + 1, dtype=torch.float64)[0])
    assert torch.all(b[:, -1] == torch.eye(degree + 1, dtype=torch.float64)[-1])


@settings(max_examples=100, deadline=None)
@given(
    alpha=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=2, max_side=10),
        elements=st.floats(-10.0, 10.0),
    ),
    horizon=st.integers(10, 60),
)
def test_convex_hull_property(alpha, horizon):
    a = torch.from_numpy(alpha)  # (D, c+1)
    q = bz.decode(a, horizon)  # (D, H)
    lo = a.min(dim=-1, keepdim=True).values
    hi = a.max(dim=-1, keepdim=True).values
    assert torch.all(q >= lo - 1e-9)
    assert torch.all(q <= hi + 1e-9)


@pytest.mark.parametrize("duration", [1.0, 2.5])
@pytest.mark.parametrize("order", [1, 2, 3])
def test_derivative_basis_vs_finite_differences(order, duration):
    c, h, sub = 7, 50, 40
    alpha = _random_alpha(7, c + 1, seed=5, dtype=torch.float64)
    # Dense grid aligned with the waypoints: waypoint k sits at dense index sub * k.
    dense = bz.decode(alpha, (h - 1) * sub + 1).numpy()  # (D, Hd)
    dt = duration / ((h - 1) * sub)
    k = sub * np.arange(1, h - 1)  # Interior waypoints, so the stencil stays on the grid.
    if order == 1:
        fd = (dense[:, k + 1] - dense[:, k - 1]) / (2 * dt)
    elif order == 2:
        fd = (dense[:, k + 1] - 2 * dense[:, k] + dense[:, k - 1]) / dt**2
    else:
        fd = (dense[:, k + 2] - 2 * dense[:, k + 1] + 2 * dense[:, k - 1] - dense[:, k - 2]) / (2 * dt**3)
    exact = (alpha @ bz.derivative_basis(order, c, h, duration, torch.float64)).numpy()
    err = np.abs(exact[:, 1:-1] - fd).max() / np.abs(fd).max()
    assert err < 1e-4


@pytest.mark.parametrize("duration", [1.0, 2.5])
def test_derivative_basis_endpoints_and_scaling(duration):
    c = 7
    alpha = _random_alpha(7, c + 1, seed=6, dtype=torch.float64)
    vel = alpha @ bz.velocity_basis(duration=duration, dtype=torch.float64)
    acc = alpha @ bz.acceleration_basis(duration=duration, dtype=torch.float64)
    # Closed forms at x = 0 and x = 1 of the Bernstein derivative.
    torch.testing.assert_close(vel[:, 0], c * (alpha[:, 1] - alpha[:, 0]) / duration)
    torch.testing.assert_close(vel[:, -1], c * (alpha[:, -1] - alpha[:, -2]) / duration)
    torch.testing.assert_close(acc[:, 0], c * (c - 1) * (alpha[:, 2] - 2 * alpha[:, 1] + alpha[:, 0]) / duration**2)
    for order, helper in [(1, bz.velocity_basis), (2, bz.acceleration_basis), (3, bz.jerk_basis)]:
        unit = bz.derivative_basis(order, dtype=torch.float64)
        scaled = helper(duration=duration, dtype=torch.float64)
        torch.testing.assert_close(scaled, unit / duration**order)


def test_derivative_basis_order_zero_and_above_degree():
    assert torch.equal(bz.derivative_basis(0), bz.basis())
    for order in (8, 9):
        d = bz.derivative_basis(order)
        assert d.shape == (8, 50) and torch.all(d == 0)
    # Degree-c derivative is constant: c! * Delta^c alpha.
    d7 = bz.derivative_basis(7, dtype=torch.float64)
    alpha = _random_alpha(3, 8, seed=7, dtype=torch.float64)
    expected = math.factorial(7) * torch.diff(alpha, n=7, dim=-1)
    torch.testing.assert_close(alpha @ d7, expected.expand(3, 50))


@pytest.mark.parametrize("degree, horizon", [(3, 10), (9, 64), (7, 8), (1, 5)])
def test_other_degrees_and_horizons(degree, horizon):
    alpha = _random_alpha(2, 7, degree + 1, seed=8)
    q = bz.decode(alpha, horizon)
    assert q.shape == (2, 7, horizon)
    fitted = bz.fit(q, degree=degree)
    assert fitted.shape == (2, 7, degree + 1)
    assert (fitted - alpha).abs().max() < 1e-4
    assert bz.derivative_basis(1, degree, horizon).shape == (degree + 1, horizon)


def test_fit_rejects_too_few_waypoints():
    with pytest.raises(ValueError, match="waypoints"):
        bz.fit(torch.zeros(7, 7), degree=7)
    with pytest.raises(ValueError):
        bz.fit(torch.zeros(2, 7, 3), degree=3)


def test_gradients_flow_through_decode():
    alpha = _random_alpha(2, 7, 8, seed=9, dtype=torch.float64).requires_grad_()
    bz.decode(alpha).sum().backward()
    expected = bz.basis(dtype=torch.float64).sum(dim=1).expand(2, 7, 8)
    torch.testing.assert_close(alpha.grad, expected)
    assert torch.autograd.gradcheck(lambda a: bz.decode(a, 20), (alpha.detach().requires_grad_(),))


def test_gradients_flow_through_fit():
    q = _random_alpha(7, 50, seed=10, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(bz.fit, (q,))


def test_cache_built_in_inference_mode_still_supports_autograd():
    with torch.inference_mode():
        bz.decode(torch.zeros(7, 6), 33)  # First use of this basis, inside inference mode.
    alpha = torch.ones(7, 6, requires_grad=True)
    bz.decode(alpha, 33).sum().backward()
    assert alpha.grad is not None
