"""Pure cores: forcing targets, their regression, integrator discretisation, frequency estimate."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.dmp import (
    discretise,
    estimate_frequency,
    forcing_regression,
    forcing_targets,
    propagate,
)
from motionlatent.dmp.functional import settling_steps

A_V, B_V = 25.0, 6.25  # critically damped: double root at -A_V / 2
OMEGA = A_V / 2


def test_forcing_targets_are_exact_for_a_quadratic():
    # Central differences are exact for quadratics: F = e'' + a_v e' + a_v b_v e.
    h = 0.01
    u = h * torch.arange(50, dtype=torch.float64)
    e = (0.3 - 1.2 * u + 2.5 * u**2)[None, :, None]
    expected = 5.0 + A_V * (-1.2 + 5.0 * u) + A_V * B_V * (0.3 - 1.2 * u + 2.5 * u**2)
    torch.testing.assert_close(forcing_targets(e, h, A_V, B_V)[0, :, 0], expected[1:-1])


def test_forcing_targets_converge_at_second_order():
    def error(h):
        u = h * torch.arange(round(1 / h) + 1, dtype=torch.float64)
        e = torch.sin(3 * u)[:, None]
        exact = -9 * torch.sin(3 * u) + A_V * 3 * torch.cos(3 * u) + A_V * B_V * torch.sin(3 * u)
        return (forcing_targets(e, h, A_V, B_V)[:, 0] - exact[1:-1]).abs().max().item()

    assert error(0.01) / error(0.005) == pytest.approx(4.0, rel=0.05)


def test_forcing_regression_equals_ridge_on_explicit_targets():
    generator = torch.Generator().manual_seed(0)
    Y = torch.randn(3, 40, 2, generator=generator, dtype=torch.float64).cumsum(1)
    anchor = Y[:, -1]
    scale = Y[:, -1] - Y[:, 0]
    features = torch.rand(40, 6, generator=generator, dtype=torch.float64)
    h, ridge = 1 / 39, 1e-3
    weights = forcing_regression(Y, anchor, scale, features, h, A_V, B_V, ridge)
    # Independent: ridge as an augmented least-squares problem on the explicit targets.
    X = features[1:-1]
    lam = ridge * (X.T @ X).diagonal().mean()
    targets = forcing_targets((Y - anchor[:, None]) / scale[:, None], h, A_V, B_V)
    augmented = torch.cat((X, lam.sqrt() * torch.eye(6, dtype=torch.float64)))
    for b in range(3):
        rhs = torch.cat((targets[b], torch.zeros(6, 2, dtype=torch.float64)))
        expected = torch.linalg.lstsq(augmented, rhs).solution.T
        torch.testing.assert_close(weights[b], expected, rtol=1e-9, atol=1e-9)


def _free_response(u, e0, v0):
    # Critically damped: e = (e0 + (v0 + w e0) u) exp(-w u).
    c2 = v0 + OMEGA * e0
    decay = math.exp(-OMEGA * u)
    return (e0 + c2 * u) * decay, (v0 - OMEGA * c2 * u) * decay


def _sine_response(u, w):
    # e'' + a_v e' + a_v b_v e = sin(w u) from rest, solved by hand.
    k = A_V * B_V
    den = (k - w**2) ** 2 + (A_V * w) ** 2
    p, q = (k - w**2) / den, -A_V * w / den
    c1 = -q
    c2 = OMEGA * c1 - w * p
    return p * math.sin(w * u) + q * math.cos(w * u) + (c1 + c2 * u) * math.exp(-OMEGA * u)


def _integrate(integrator, num_steps, substeps, x0, forcing):
    h = 1.0 / num_steps
    phi, gamma, offsets = discretise(A_V, B_V, h, integrator, substeps)
    u = h * (torch.arange(num_steps, dtype=torch.float64)[:, None] + offsets)
    increments = (forcing(u)[..., None] * gamma).sum(1)  # (S, 2)
    return propagate(phi, x0, increments)[-1]


@pytest.mark.parametrize(("integrator", "order"), [("euler", 1), ("central", 2), ("rk4", 4)])
@pytest.mark.parametrize("substeps", [1, 3])
def test_integrators_converge_at_their_order(integrator, order, substeps):
    x0 = torch.tensor([1.0, -2.0], dtype=torch.float64)
    exact_free = torch.tensor(_free_response(1.0, 1.0, -2.0), dtype=torch.float64)
    exact_forced = _sine_response(1.0, 7.0)

    def errors(num_steps):
        free = _integrate(integrator, num_steps, substeps, x0, lambda u: 0 * u)
        forced = _integrate(integrator, num_steps, substeps, 0 * x0, lambda u: torch.sin(7 * u))
        return (free - exact_free).abs().max().item(), abs(forced[0].item() - exact_forced)

    coarse, fine = errors(100), errors(200)
    for e_coarse, e_fine in zip(coarse, fine):
        assert e_coarse / e_fine == pytest.approx(2.0**order, rel=0.25)


def test_central_scheme_is_what_forcing_targets_invert():
    # Any forcing sequence, stepped with the central scheme: the forcing targets of the
    # resulting samples give that sequence back (exact inverse, no O(h^2)).
    generator = torch.Generator().manual_seed(1)
    num_samples, h = 60, 0.02
    forcing = torch.randn(num_samples, generator=generator, dtype=torch.float64) * 50
    phi, gamma, offsets = discretise(A_V, B_V, h, "central")
    assert offsets.tolist() == [0.0, 1.0]
    increments = gamma[0] * forcing[:-1, None] + gamma[1] * forcing[1:, None]
    x = propagate(phi, torch.tensor([0.4, 1.0], dtype=torch.float64), increments)
    recovered = forcing_targets(x[None, :, :1], h, A_V, B_V)[0, :, 0]
    torch.testing.assert_close(recovered, forcing[1:-1], rtol=1e-9, atol=1e-9)
    # and its velocity state is the central difference of the positions
    torch.testing.assert_close(x[1:-1, 1], (x[2:, 0] - x[:-2, 0]) / (2 * h))


def test_discretise_rejects_unstable_steps_and_bad_arguments():
    with pytest.raises(ValueError, match="unstable"):
        discretise(A_V, B_V, 0.2, "euler")
    assert discretise(A_V, B_V, 0.2, "euler", substeps=4)[0].shape == (2, 2)
    with pytest.raises(ValueError, match="integrator"):
        discretise(A_V, B_V, 0.01, "leapfrog")
    with pytest.raises(ValueError, match="substeps"):
        discretise(A_V, B_V, 0.01, "rk4", substeps=0)


def test_settling_steps_kill_the_transient():
    phi = discretise(A_V, B_V, 0.01)[0]
    n = settling_steps(phi)
    assert torch.linalg.matrix_power(phi, n).abs().max().item() < 1e-20
    # ... and not absurdly many: the continuous transient (1 + w u) exp(-w u) is 1e-20 near u ~ 4.
    assert n * 0.01 < 12


def test_propagate_applies_the_hook_before_recording():
    phi = torch.tensor([[0.5, 0.1], [0.0, 0.9]], dtype=torch.float64)
    increments = torch.ones(3, 2, dtype=torch.float64)

    def kick(step, x):
        return x + torch.tensor([10.0, 0.0], dtype=torch.float64) if step == 1 else x

    x = torch.zeros(2, dtype=torch.float64)
    expected = [x]
    for step in range(3):
        x = x @ phi.T + increments[step]
        x = kick(step + 1, x)
        expected.append(x)
    x0 = torch.zeros(2, dtype=torch.float64)
    torch.testing.assert_close(propagate(phi, x0, increments, kick), torch.stack(expected))


def _sines(num_samples, dt, omega, harmonics, batch=3, noise=0.0, seed=0):
    generator = torch.Generator().manual_seed(seed)
    t = torch.arange(num_samples, dtype=torch.float64) * dt
    Y = torch.zeros(batch, num_samples, len(harmonics), dtype=torch.float64)
    for d, components in enumerate(harmonics):
        for n, amplitude in components:
            phase = 2 * math.pi * torch.rand(batch, 1, generator=generator, dtype=torch.float64)
            Y[:, :, d] += amplitude * torch.sin(n * omega * t + phase)
    return Y + noise * torch.randn(Y.shape, generator=generator, dtype=torch.float64)


@pytest.mark.parametrize(
    ("num_samples", "dt", "omega", "harmonics"),
    [
        (200, 0.01, 2 * math.pi / 0.54, [[(1, 1.0)], [(1, 0.5)]]),  # 3.7 periods
        (300, 0.01, math.pi, [[(1, 1.0)], [(2, 1.0)]]),  # figure-8, 1.5 periods
        (400, 0.01, math.pi, [[(1, 0.3)], [(2, 1.0)]]),  # harmonic dominates the spectrum
        (500, 0.01, 2.0, [[(1, 0.2), (3, 1.0)], [(3, 0.5)]]),  # third harmonic dominates
        (100, 0.02, math.pi, [[(1, 1.0)], [(2, 1.0)]]),  # exactly one period, end excluded
    ],
)
def test_estimate_frequency_finds_the_fundamental(num_samples, dt, omega, harmonics):
    estimate = estimate_frequency(_sines(num_samples, dt, omega, harmonics), dt)
    assert estimate == pytest.approx(omega, rel=1e-9)


def test_estimate_frequency_of_one_period_with_both_endpoints(figure8):
    assert estimate_frequency(figure8(0.3, 101, 0.02), 0.02) == pytest.approx(math.pi, rel=1e-9)


def test_estimate_frequency_tolerates_noise():
    Y = _sines(300, 0.01, 5.0, [[(1, 1.0), (2, 0.5)], [(1, 0.2)]], noise=0.01)
    assert estimate_frequency(Y, 0.01) == pytest.approx(5.0, rel=1e-4)


def test_estimate_frequency_rejects_constant_and_too_short_data():
    with pytest.raises(ValueError, match="constant"):
        estimate_frequency(torch.ones(1, 50, 2, dtype=torch.float64), 0.1)
    half_period = _sines(50, 0.01, math.pi, [[(1, 1.0)]])  # a quarter of a period
    with pytest.raises(ValueError, match="period"):
        estimate_frequency(half_period, 0.01)


def test_similarity_maps_batch_like_a_loop_and_handle_one_dimension() -> None:
    from motionlatent.dmp import similarity_maps

    generator = torch.Generator().manual_seed(3)
    u = torch.randn(4, 3, 3, generator=generator, dtype=torch.float64)
    v = torch.randn(4, 3, 3, generator=generator, dtype=torch.float64)
    v[1, 2] = -0.5 * u[1, 2]  # one opposite pair inside the batch
    v[2, 0] = 0.0  # and one zero target
    A = similarity_maps(u, v)
    assert A.shape == (4, 3, 3, 3)
    torch.testing.assert_close((A @ u[..., None])[..., 0], v, rtol=0, atol=1e-12)
    for i in range(4):
        for j in range(3):
            torch.testing.assert_close(A[i, j], similarity_maps(u[i, j], v[i, j]), rtol=0,
                                       atol=1e-15)
    scale = torch.linalg.vector_norm(v, dim=-1) / torch.linalg.vector_norm(u, dim=-1)
    gram = A.transpose(-1, -2) @ A
    torch.testing.assert_close(gram, scale[..., None, None] ** 2 * torch.eye(
        3, dtype=torch.float64).expand_as(gram), rtol=0, atol=1e-12)
    # One dimension: the ratio, sign included (the scaled DMP's map).
    torch.testing.assert_close(similarity_maps(torch.tensor([[2.0]]), torch.tensor([[-3.0]])),
                               torch.tensor([[[-1.5]]]))
