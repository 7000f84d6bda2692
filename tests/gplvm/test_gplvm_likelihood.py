"""The GP negative log-likelihood, its closed-form gradients, kernels and jitter handling."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch
from torch.autograd import gradcheck

from motionlatent.gplvm import (
    NotPositiveDefiniteError,
    gaussian_nll,
    inverse_softplus,
    rbf_gaussian_nll,
    rbf_kernel,
    robust_cholesky,
    softplus,
    softplus_with_slope,
    squared_distances,
)


def numpy_nll(K: np.ndarray, Y: np.ndarray) -> float:
    """METHOD.md's formula, written directly: D/2 log|K| + 1/2 tr(K^-1 Y Y^T) + ND/2 log 2pi."""
    N, D = Y.shape
    sign, logdet = np.linalg.slogdet(K)
    assert sign > 0
    return (
        0.5 * D * logdet
        + 0.5 * np.trace(np.linalg.solve(K, Y @ Y.T))
        + 0.5 * N * D * np.log(2 * np.pi)
    )


def spd(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(n, n, generator=g, dtype=torch.float64)
    return A @ A.T / n + 0.5 * torch.eye(n, dtype=torch.float64)


def test_gaussian_nll_matches_numpy_formula() -> None:
    K = spd(7, 0)
    Y = torch.randn(7, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    expected = numpy_nll(K.numpy(), Y.numpy())
    torch.testing.assert_close(gaussian_nll(K, Y).item(), expected, rtol=1e-12, atol=1e-10)


def test_gaussian_nll_two_points_by_hand() -> None:
    # N = 2, D = 1: K = [[a, c], [c, b]], |K| = ab - c^2,
    # y^T K^-1 y = (b y1^2 - 2c y1 y2 + a y2^2) / |K|.
    a, b, c, y1, y2 = 2.0, 1.5, 0.4, 0.3, -1.1
    det = a * b - c * c
    expected = (
        0.5 * (b * y1**2 - 2 * c * y1 * y2 + a * y2**2) / det
        + 0.5 * math.log(det)
        + (math.log(2 * math.pi))
    )
    K = torch.tensor([[a, c], [c, b]], dtype=torch.float64)
    Y = torch.tensor([[y1], [y2]], dtype=torch.float64)
    assert gaussian_nll(K, Y).item() == pytest.approx(expected, rel=1e-14)


def test_gaussian_nll_gradcheck_through_symmetric_parametrisation() -> None:
    # The backward returns the symmetric dnll/dK; check it through K = A A^T + c I.
    A = torch.randn(5, 5, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    Y = torch.randn(5, 2, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    A.requires_grad_(True)
    Y.requires_grad_(True)
    eye = torch.eye(5, dtype=torch.float64)
    assert gradcheck(lambda A, Y: gaussian_nll(A @ A.T + 0.5 * eye, Y), (A, Y))


def test_rbf_gaussian_nll_equals_composition_and_passes_gradcheck() -> None:
    g = torch.Generator().manual_seed(4)
    Z = torch.randn(9, 2, generator=g, dtype=torch.float64, requires_grad=True)
    Y = torch.randn(9, 3, generator=g, dtype=torch.float64)
    floor = 0.01
    raw = [
        inverse_softplus(torch.tensor(v, dtype=torch.float64)).requires_grad_(True)
        for v in (1.3, 0.7, 0.05 - floor)
    ]

    def composition(Z, r1, r2, r3):
        b1, b2, b3 = softplus(r1), softplus(r2), softplus(r3) + floor
        return gaussian_nll(rbf_kernel(Z, Z, b1, b2) + b3 * torch.eye(9, dtype=Z.dtype), Y)

    fused = rbf_gaussian_nll(Z, *raw, Y, floor)
    torch.testing.assert_close(fused, composition(Z, *raw), rtol=1e-13, atol=1e-12)
    assert gradcheck(lambda Z, r1, r2, r3: rbf_gaussian_nll(Z, r1, r2, r3, Y, floor), (Z, *raw))
    # The chain rule through the softplus: against autograd through the composition.
    fused_grads = torch.autograd.grad(fused, (Z, *raw))
    composed_grads = torch.autograd.grad(composition(Z, *raw), (Z, *raw))
    for a, b in zip(fused_grads, composed_grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)


def test_softplus_with_slope_matches_torch_and_its_gradient() -> None:
    for raw in (-1e3, -60.0, -5.0, 0.0, 3.0, 19.9, 20.5, 300.0):
        x = torch.tensor(raw, dtype=torch.float64, requires_grad=True)
        value = softplus(x)
        (slope,) = torch.autograd.grad(value, x)
        assert softplus_with_slope(raw) == pytest.approx((value.item(), slope.item()), rel=1e-14)


def test_rbf_kernel_golden_values() -> None:
    z = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]], dtype=torch.float64)
    K = rbf_kernel(z, z, 2.0, 0.5)
    sq = torch.tensor([[0, 1, 5], [1, 0, 4], [5, 4, 0]], dtype=torch.float64)
    torch.testing.assert_close(K, 2.0 * torch.exp(-sq / (2 * 0.25)), rtol=1e-14, atol=0.0)
    assert rbf_kernel(z[:1, :1], z[1:2, :1], 1.0, 1.0).item() == pytest.approx(math.exp(-0.5))


def test_squared_distances_match_cdist_and_kernel_is_psd() -> None:
    g = torch.Generator().manual_seed(5)
    A = torch.randn(30, 3, generator=g, dtype=torch.float64)
    B = torch.randn(20, 3, generator=g, dtype=torch.float64)
    torch.testing.assert_close(
        squared_distances(A, B), torch.cdist(A, B) ** 2, rtol=1e-10, atol=1e-12
    )
    K = rbf_kernel(A, A, 1.0, 0.8)
    torch.testing.assert_close(K, K.T)
    assert float(torch.linalg.eigvalsh(K).min()) > -1e-10


def test_softplus_round_trip_and_value_at_zero() -> None:
    assert softplus(torch.tensor(0.0, dtype=torch.float64)).item() == pytest.approx(math.log(2))
    values = torch.tensor([1e-10, 1e-3, 0.5, 3.0, 50.0, 1e3], dtype=torch.float64)
    torch.testing.assert_close(softplus(inverse_softplus(values)), values, rtol=1e-12, atol=0.0)
    with pytest.raises(ValueError, match="positive"):
        inverse_softplus(torch.tensor([-1.0]))


def test_robust_cholesky_escalates_jitter_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    K = torch.ones(4, 4, dtype=torch.float64)  # rank one: singular, positive semi-definite
    with caplog.at_level(logging.WARNING, logger="motionlatent.gplvm.likelihood"):
        L, jitter = robust_cholesky(K)
    assert jitter > 0
    assert "jitter" in caplog.text
    torch.testing.assert_close(L @ L.T, K + jitter * torch.eye(4, dtype=torch.float64))


def test_robust_cholesky_fails_clearly() -> None:
    indefinite = torch.diag(torch.tensor([1.0, -1.0], dtype=torch.float64))
    with pytest.raises(NotPositiveDefiniteError, match="not positive definite"):
        robust_cholesky(indefinite)
    with pytest.raises(ValueError, match="NaN"):
        robust_cholesky(torch.tensor([[1.0, float("nan")], [float("nan"), 1.0]]))
    with pytest.raises(ValueError, match=r"K \(N, N\)"):
        gaussian_nll(torch.eye(3), torch.zeros(4, 1))


def test_nll_reads_only_the_lower_triangle_of_K() -> None:
    """The LAPACK path factorises K's lower triangle; the upper one is never read."""
    K = spd(12, 6)
    Y = torch.randn(12, 2, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    # The upper triangle of another SPD matrix: reading it would factorise that one.
    scrambled = K.tril() + spd(12, 9).triu(1)
    K.requires_grad_(True)
    scrambled.requires_grad_(True)
    expected = numpy_nll(K.detach().numpy(), Y.numpy())
    value = gaussian_nll(scrambled, Y)
    assert value.item() == pytest.approx(expected, rel=1e-12)
    value.backward()
    gaussian_nll(K, Y).backward()
    torch.testing.assert_close(scrambled.grad, K.grad, rtol=1e-12, atol=1e-12)


def test_float32_nll_and_gradient_follow_float64() -> None:
    g = torch.Generator().manual_seed(8)
    Z = torch.randn(40, 2, generator=g, dtype=torch.float64)
    Y = torch.randn(40, 3, generator=g, dtype=torch.float64)
    hyper = (1.0, 0.8, 0.1)
    grads = []
    for dtype in (torch.float64, torch.float32):
        Zd = Z.detach().to(dtype).requires_grad_(True)
        raw = (inverse_softplus(torch.tensor(h, dtype=dtype)) for h in hyper)
        value = rbf_gaussian_nll(Zd, *raw, Y.to(dtype))
        assert value.dtype == dtype
        value.backward()
        grads.append((value.item(), Zd.grad.double()))
    assert grads[1][0] == pytest.approx(grads[0][0], rel=1e-5)
    torch.testing.assert_close(grads[1][1], grads[0][1], rtol=1e-3, atol=1e-3)


def test_nll_of_a_singular_K_takes_the_jitter_path(caplog: pytest.LogCaptureFixture) -> None:
    K = torch.ones(4, 4, dtype=torch.float64)  # LAPACK fails; robust_cholesky adds jitter
    Y = torch.ones(4, 1, dtype=torch.float64)
    with caplog.at_level(logging.WARNING, logger="motionlatent.gplvm.likelihood"):
        value = gaussian_nll(K, Y)
    assert "jitter" in caplog.text
    L, jitter = robust_cholesky(K)
    expected = numpy_nll((L @ L.T).numpy(), Y.numpy())
    assert value.item() == pytest.approx(expected, rel=1e-9)
