"""PeriodicDMP: limit-cycle reproduction, amplitude/baseline/tau modulation, robustness."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.dmp import PeriodicDMP

OMEGA_V = 25.0 / 2  # critically damped transformation system: double root at -a_v / 2


@pytest.fixture
def one_period(figure8):
    """One period of the paper's figure-8 at A = 0.3, both endpoints included."""
    return figure8(0.3, 101, 0.02), 0.02


@pytest.fixture
def three_periods(figure8):
    """Three periods, 100 samples per period, moved off the origin."""
    return figure8(0.3, 300, 0.02) + torch.tensor([1.0, -0.5], dtype=torch.float64), 0.02


@pytest.mark.parametrize(
    ("integrator", "substeps", "bound"),
    [("central", 1, 1e-10), ("rk4", 1, 1e-6), ("euler", 20, 1e-4)],
)
def test_reproduces_one_period_of_a_figure8(one_period, nmse, integrator, substeps, bound):
    Y, dt = one_period
    dmp = PeriodicDMP(integrator=integrator, substeps=substeps).fit(Y, dt=dt)
    assert dmp.period == pytest.approx(2.0, rel=1e-9)  # estimated
    z, v = dmp.rollout()
    assert z.shape == v.shape == Y.shape
    assert nmse(z, Y) < bound  # issue: < 1e-3
    # No transient and no lag: the first samples already lie on the demonstration.
    assert (z[:, :3] - Y[:, :3]).abs().max() < 1e-3 * Y.abs().max()


def test_reproduces_each_component_alone(figure8, nmse):
    Y = figure8(0.3, 101, 0.02)
    for d, period in [(0, 2.0), (1, 1.0)]:
        component = Y[:, :, d : d + 1]
        dmp = PeriodicDMP().fit(component, dt=0.02)
        assert dmp.period == pytest.approx(period, rel=1e-9)
        assert nmse(dmp.rollout()[0], component) < 1e-10


def test_rollout_stays_on_the_limit_cycle(three_periods):
    # Period = exactly 100 samples: the rollout repeats sample for sample.
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y[:, :101], dt=dt, period=2.0)
    z, v = dmp.rollout(num_steps=400)
    torch.testing.assert_close(z[:, 100:], z[:, :300], rtol=0, atol=1e-12)
    torch.testing.assert_close(v[:, 100:], v[:, :300], rtol=0, atol=1e-10)
    torch.testing.assert_close(z[:, :300], Y, rtol=0, atol=1e-6)


def test_amplitude_scales_the_oscillation_about_the_baseline(three_periods):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y, dt=dt)
    z1, v1 = dmp.rollout()
    z_m = dmp.z_m[:, None]
    for A in (2.0, 0.5, 0.0, -1.0):
        z, v = dmp.rollout(A=A)
        torch.testing.assert_close(z - z_m, A * (z1 - z_m), rtol=0, atol=1e-12)
        torch.testing.assert_close(v, A * v1, rtol=0, atol=1e-10)
    # doubling A doubles the peak-to-peak oscillation
    span = lambda z: z.amax(1) - z.amin(1)  # noqa: E731
    torch.testing.assert_close(span(dmp.rollout(A=2.0)[0]), 2 * span(z1))


def test_baseline_shifts_the_oscillation(three_periods):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y, dt=dt)
    shift = torch.tensor([0.7, -2.0], dtype=torch.float64)
    z1, v1 = dmp.rollout()
    z, v = dmp.rollout(z_m=dmp.z_m + shift)
    torch.testing.assert_close(z, z1 + shift, rtol=0, atol=1e-13)
    torch.testing.assert_close(v, v1, rtol=0, atol=1e-13)
    # both at once, per dimension: the demo scaled by A about the new baseline
    A, z_m = torch.tensor([[0.5, 3.0]]), torch.tensor([[2.0, 2.0]])
    z, _ = dmp.rollout(A=A, z_m=z_m)
    torch.testing.assert_close(z, z_m.double() + A.double() * (z1 - dmp.z_m), rtol=0, atol=1e-12)


def test_tau_rescales_time(three_periods):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y, dt=dt)
    z1, v1 = dmp.rollout()
    z2, v2 = dmp.rollout(tau=2.0, dt=2 * dt)
    torch.testing.assert_close(z2, z1, rtol=0, atol=1e-14)
    torch.testing.assert_close(v2, v1, rtol=0, atol=1e-12)
    slow = dmp.modulate(tau=2.0)
    z_slow, _ = slow.rollout()
    assert z_slow.shape[1] == 2 * (Y.shape[1] - 1) + 1  # covers the same 3 (slower) periods
    # O(h^2) apart: the slow policy is sampled twice as finely in normalised time
    torch.testing.assert_close(z_slow[:, ::2], z1, rtol=0, atol=1e-3 * 0.3)


@pytest.mark.parametrize(("integrator", "substeps"), [("rk4", 8), ("central", 1)])
def test_kick_decays_back_to_the_limit_cycle(three_periods, integrator, substeps):
    Y, dt = three_periods
    dmp = PeriodicDMP(integrator=integrator, substeps=substeps).fit(Y, dt=dt)
    step, kick = 50, torch.tensor([0.1, -0.2], dtype=torch.float64)
    z, _ = dmp.rollout()
    zp, _ = dmp.rollout(perturbation={step: (kick, 0.0)})
    deviation = zp[0, step:] - z[0, step:]
    torch.testing.assert_close(zp[0, :step], z[0, :step], rtol=0, atol=1e-13)
    if integrator == "rk4":
        # the free response of the transformation system from (kick, 0), in normalised
        # time u = omega t: (1 + w u) exp(-w u) kick (the central scheme resolves the
        # stiff transient only to O((w h)^2) at 100 samples per period)
        u = math.pi * dt * torch.arange(Y.shape[1] - step, dtype=torch.float64)
        expected = (1 + OMEGA_V * u[:, None]) * torch.exp(-OMEGA_V * u[:, None]) * kick
        torch.testing.assert_close(deviation, expected, rtol=0, atol=1e-6)
    # one period after the push the oscillation is back to within 1e-3 of its amplitude
    assert deviation[100].abs().max() < 1e-3 * 0.3


def test_starting_off_the_cycle_converges_onto_it(three_periods):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y, dt=dt)
    z, _ = dmp.rollout()
    zp, vp = dmp.rollout(perturbation=lambda k, z, v: (dmp.z_m, 0 * v) if k == 0 else (z, v))
    torch.testing.assert_close(zp[:, 0], dmp.z_m)  # started at rest at the baseline
    assert (zp[:, 100:] - z[:, 100:]).abs().max() < 1e-3 * 0.3


def test_estimate_modulation_recovers_amplitude_and_baseline(three_periods, figure8, nmse):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y, dt=dt)
    # a target built from the demonstration itself: exact recovery
    target = torch.tensor([[-1.0, 4.0]], dtype=torch.float64)[:, None] + torch.tensor(
        [[0.4, 2.5]], dtype=torch.float64
    )[:, None] * (Y[:, :250] - dmp.z_m[:, None])
    estimate = dmp.estimate_modulation(target)
    torch.testing.assert_close(estimate["A"], torch.tensor([[0.4, 2.5]], dtype=torch.float64))
    torch.testing.assert_close(estimate["z_m"], torch.tensor([[-1.0, 4.0]], dtype=torch.float64))
    # the paper's case: fitted at A = 0.3, modulated to A = 0.1
    small = figure8(0.1, 300, dt)
    estimate = dmp.estimate_modulation(small)
    torch.testing.assert_close(estimate["A"], torch.full((1, 2), 1 / 3, dtype=torch.float64))
    z, _ = dmp.modulate(**estimate).rollout(num_steps=small.shape[1])
    assert nmse(z, small) < 1e-10


def test_batched_equals_looped(figure8, three_periods):
    # different amplitudes, phases, baselines and (squared) harmonic content
    squared = 2 * figure8(0.5, 300, 0.02, phase=-2.0) ** 2
    Y = torch.cat((three_periods[0], figure8(0.2, 300, 0.02, phase=1.0), squared))
    batched = PeriodicDMP().fit(Y, dt=0.02, period=2.0)
    amplitudes = torch.tensor([[1.0, 2.0], [0.5, 0.5], [3.0, -1.0]], dtype=torch.float64)
    z_fit, v_fit = batched.rollout()
    z_mod, _ = batched.rollout(A=amplitudes, tau=1.3)
    for i in range(3):
        single = PeriodicDMP().fit(Y[i : i + 1], dt=0.02, period=2.0)
        scale = single.weights.abs().max().item()
        torch.testing.assert_close(
            batched.weights[i : i + 1], single.weights, rtol=0, atol=1e-12 * scale
        )
        z, v = single.rollout()
        torch.testing.assert_close(z_fit[i : i + 1], z, rtol=0, atol=1e-12)
        torch.testing.assert_close(v_fit[i : i + 1], v, rtol=0, atol=1e-12)
        z, _ = single.rollout(A=amplitudes[i], tau=1.3)
        torch.testing.assert_close(z_mod[i : i + 1], z, rtol=0, atol=1e-12)


def test_gradients_reach_amplitude_baseline_and_weights(figure8):
    Y = figure8(0.3, 41, 0.05)
    dmp = PeriodicDMP(num_basis=10).fit(Y, dt=0.05, period=2.0)
    A = torch.tensor([[1.2, 0.7]], dtype=torch.float64, requires_grad=True)
    z_m = torch.tensor([[0.1, -0.1]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: dmp.rollout(A=a, z_m=b), (A, z_m))

    probe = torch.randn(Y.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)

    def loss():
        z, v = dmp.rollout(A=2.0)
        return (probe * z).sum() + (probe * v).sum()

    loss().backward()
    for index in [(0, 0, 0), (0, 1, 7)]:
        with torch.no_grad():
            dmp.weights[index] += 1.0
            up = loss()
            dmp.weights[index] -= 2.0
            down = loss()
            dmp.weights[index] += 1.0
        assert dmp.weights.grad[index].item() == pytest.approx((up - down).item() / 2, rel=1e-8)


def test_float32_in_float32_out(three_periods, nmse):
    Y, dt = three_periods
    dmp = PeriodicDMP().fit(Y.float(), dt=dt)
    z, v = dmp.rollout(A=2.0)
    assert dmp.weights.dtype == dmp.A.dtype == z.dtype == v.dtype == torch.float32
    assert dmp.period == pytest.approx(2.0, rel=1e-9)  # fitted scalars stay Python floats
    assert nmse(dmp.rollout()[0].double(), Y) < 1e-8


def test_state_dict_round_trip(three_periods):
    Y, dt = three_periods
    dmp = PeriodicDMP(num_basis=30).fit(Y, dt=dt).modulate(A=0.5)
    restored = PeriodicDMP(num_basis=30)
    restored.load_state_dict(dmp.state_dict())
    assert restored.omega == dmp.omega
    for a, b in zip(restored.rollout(), dmp.rollout()):
        assert torch.equal(a, b)


def test_fit_rejects_bad_periodic_input(three_periods):
    Y, dt = three_periods
    with pytest.raises(ValueError, match="at least one period"):
        PeriodicDMP().fit(Y[:, :80], dt=dt, period=2.0)
    with pytest.raises(ValueError, match="disagree"):
        PeriodicDMP().fit(Y, dt=dt, period=2.0, omega=3.0)
    with pytest.raises(ValueError, match="aliasing"):
        PeriodicDMP().fit(Y, dt=dt, period=0.03)
    with pytest.raises(ValueError, match=r"too coarsely.*a_v <="):
        PeriodicDMP().fit(Y[:, ::4], dt=4 * dt, period=2.0)  # 25 samples per period
    with pytest.raises(ValueError, match="constant"):
        PeriodicDMP().fit(torch.ones(1, 50, 2, dtype=torch.float64), dt=dt)
    with pytest.raises(ValueError, match="period"):
        PeriodicDMP().fit(Y, dt=dt, period=-1.0)
    with pytest.raises(ValueError, match="NaN"):
        PeriodicDMP().fit(Y * float("nan"), dt=dt, period=2.0)
    dmp = PeriodicDMP().fit(Y, dt=dt)
    with pytest.raises(ValueError, match="dims"):
        dmp.estimate_modulation(Y[:, :, :1])
    with pytest.raises(ValueError, match="dims"):
        dmp.modulate(A=torch.ones(3))
