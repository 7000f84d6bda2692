"""DiscreteDMP: reproduction, modulation, time scaling, perturbations, batching, gradients."""

from __future__ import annotations

import math
import re

import pytest
import torch

from motionlatent.dmp import DiscreteDMP, GaussianBasis, forcing_targets

OMEGA = 25.0 / 2  # critically damped default: double root at -a_v / 2 (normalised time)


def _free_deviation(u: torch.Tensor, e0: float) -> torch.Tensor:
    """Critically damped response from (e0, v0 = 0): (1 + w u) exp(-w u) e0."""
    return e0 * (1 + OMEGA * u) * torch.exp(-OMEGA * u)


@pytest.fixture
def reaches(min_jerk):
    return min_jerk([[0.0, 1.0], [2.0, -1.0]], [[1.0, 3.0], [-1.0, 0.5]])


@pytest.fixture
def curvy():
    """A movement that does not start or end at rest (like a latent trajectory segment)."""
    t = torch.linspace(0.0, 1.0, 120, dtype=torch.float64)
    Y = torch.stack((torch.sin(6 * t + 0.5) + 0.3 * t**2, 0.5 * torch.cos(4 * t) + t), dim=-1)
    return Y[None], 1.0 / 119


@pytest.mark.parametrize(
    ("integrator", "substeps", "bound"),
    [("central", 1, 1e-10), ("rk4", 1, 1e-7), ("euler", 10, 1e-4)],
)
def test_reproduces_min_jerk(reaches, nmse, integrator, substeps, bound):
    Y, dt = reaches
    dmp = DiscreteDMP(integrator=integrator, substeps=substeps).fit(Y, dt=dt)
    z, v = dmp.rollout()
    assert z.shape == v.shape == Y.shape
    assert nmse(z, Y) < bound  # issue: < 1e-4


def test_reproduces_a_movement_not_at_rest(curvy, nmse):
    Y, dt = curvy
    z, _ = DiscreteDMP().fit(Y, dt=dt).rollout()
    assert nmse(z, Y) < 1e-9
    torch.testing.assert_close(z[:, :2], Y[:, :2], rtol=0, atol=1e-12)  # consistent first step


def test_rollout_inverts_the_fit(curvy):
    # The forcing the central scheme sees is the fitted basis expansion at the closed-form
    # canonical phase xi_k = exp(-a_xi k h): forcing targets of the rollout recover it.
    Y, dt = curvy
    dmp = DiscreteDMP(num_basis=30, a_xi=3.0).fit(Y, dt=dt)
    z, _ = dmp.rollout()
    h = 1.0 / (Y.shape[1] - 1)
    xi = torch.exp(-3.0 * h * torch.arange(Y.shape[1], dtype=torch.float64))
    basis = GaussianBasis(30, 3.0)
    s = dmp.g - dmp.z0
    forcing = s[:, None, :] * torch.einsum("tk,bdk->btd", xi[:, None] * basis(xi), dmp.weights)
    recovered = forcing_targets(z - dmp.g[:, None], h, 25.0, 6.25)
    torch.testing.assert_close(recovered, forcing[:, 1:-1], rtol=1e-7, atol=1e-6)


def test_velocity_state_is_tau_eff_times_dz_dt(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP(integrator="rk4", substeps=4).fit(Y, dt=dt)
    z, v = dmp.rollout()
    duration = (Y.shape[1] - 1) * dt
    dz_dt = (z[:, 2:] - z[:, :-2]) / (2 * dt)
    tolerance = 1e-3 * v.abs().max().item()
    torch.testing.assert_close(v[:, 1:-1], duration * dz_dt, rtol=0, atol=tolerance)


def test_scaled_modulation_is_the_affine_image_and_hits_start_and_goal(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y, dt=dt)
    z_fit, _ = dmp.rollout()
    z0_new = torch.tensor([[0.5, -2.0], [1.0, 1.0]], dtype=torch.float64)
    g_new = torch.tensor([[3.0, -1.0], [-4.0, 1.5]], dtype=torch.float64)
    z, _ = dmp.modulate(z0=z0_new, g=g_new).rollout()
    # Ijspeert scaling: z' = z0' + (g' - z0') / (g - z0) * (z - z0), derived from the ODE.
    ratio = (g_new - z0_new) / (dmp.g - dmp.z0)
    expected = z0_new[:, None] + ratio[:, None] * (z_fit - dmp.z0[:, None])
    torch.testing.assert_close(z, expected, rtol=0, atol=1e-12)
    torch.testing.assert_close(z[:, 0], z0_new, rtol=0, atol=1e-14)
    assert ((z[:, -1] - g_new).abs() <= 1e-3 * (g_new - z0_new).abs()).all()


@pytest.mark.parametrize(("integrator", "tolerance"), [("rk4", 1e-6), ("central", 1e-3)])
def test_unscaled_modulation_adds_the_critically_damped_correction(
    reaches, integrator, tolerance
):
    # With s = 1 the change of start/goal adds the free response from
    # (z0' - g') - (z0 - g) towards g' - g: dz(u) = dg + (dz0 - dg) (1 + w u) exp(-w u).
    Y, dt = reaches
    dmp = DiscreteDMP(scale_forcing=False, integrator=integrator).fit(Y, dt=dt)
    dz0, dg = torch.tensor([0.3, -0.2]), torch.tensor([-0.5, 0.4])
    z_fit, _ = dmp.rollout()
    z, _ = dmp.rollout(z0=dmp.z0 + dz0, g=dmp.g + dg)
    u = torch.linspace(0.0, 1.0, Y.shape[1], dtype=torch.float64)
    expected = dg.double() + _free_deviation(u[:, None], 1.0) * (dz0 - dg).double()
    torch.testing.assert_close(z - z_fit, expected.expand_as(z), rtol=0, atol=tolerance * 0.9)
    assert ((z[:, -1] - (dmp.g + dg)).abs() <= 1e-3 * 0.9).all()


def test_modulating_to_zero_displacement_stays_at_the_goal(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y, dt=dt)
    z, v = dmp.rollout(z0=[1.0, 2.0], g=[1.0, 2.0])
    torch.testing.assert_close(z, torch.tensor([1.0, 2.0], dtype=torch.float64).expand_as(z))
    assert v.abs().max() == 0


def test_modulation_broadcasts_one_policy_to_many(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y[:1], dt=dt)
    starts = torch.randn(5, 2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    batched = dmp.modulate(z0=starts)
    assert batched.batch_size == 5 and batched.weights is dmp.weights
    z, _ = batched.rollout()
    for i in range(5):
        torch.testing.assert_close(z[i : i + 1], dmp.rollout(z0=starts[i])[0], rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="broadcast"):
        DiscreteDMP().fit(Y, dt=dt).modulate(z0=starts)  # 2 policies vs 5 starts


def test_estimate_modulation_matches_another_movement(min_jerk, reaches, nmse):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y[:1], dt=dt)
    other, _ = min_jerk([[0.3, 0.9], [0.0, 0.0]], [[1.2, 2.0], [2.0, 1.0]], num_samples=150)
    estimate = dmp.estimate_modulation(other)
    assert estimate["tau"] == pytest.approx(149 / 199)
    z, _ = dmp.modulate(**estimate).rollout()
    assert z.shape == other.shape
    # min-jerk reaches differ only by start, goal and duration: the modulated policy is exact
    # up to discretisation at the new step.
    assert nmse(z, other) < 1e-6


def test_tau_stretches_the_movement(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y, dt=dt)
    z1, v1 = dmp.rollout()
    # Same normalised step: identical samples at twice the sample spacing.
    z2, v2 = dmp.rollout(tau=2.0, dt=2 * dt)
    torch.testing.assert_close(z2, z1, rtol=0, atol=1e-14)
    torch.testing.assert_close(v2, v1, rtol=0, atol=1e-12)
    # At the demo's dt the stretched movement has twice the samples; every other matches.
    z_stretched, _ = dmp.modulate(tau=2.0).rollout()
    assert z_stretched.shape[1] == 2 * (Y.shape[1] - 1) + 1
    torch.testing.assert_close(z_stretched[:, ::2], z1, rtol=0, atol=1e-4)


@pytest.mark.parametrize(("integrator", "tolerance"), [("rk4", 1e-7), ("central", 1e-3)])
def test_position_kick_decays_like_the_free_response(reaches, integrator, tolerance):
    Y, dt = reaches
    dmp = DiscreteDMP(integrator=integrator).fit(Y, dt=dt)
    step, kick = 60, torch.tensor([0.2, -0.4], dtype=torch.float64)
    z, _ = dmp.rollout()
    zp, _ = dmp.rollout(perturbation={step: (kick, 0.0)})
    u = torch.arange(Y.shape[1] - step, dtype=torch.float64) / (Y.shape[1] - 1)
    expected = _free_deviation(u[:, None], 1.0) * kick
    deviation = zp[:, step:] - z[:, step:]
    torch.testing.assert_close(deviation, expected.expand(2, -1, -1), rtol=0, atol=tolerance)
    torch.testing.assert_close(zp[:, :step], z[:, :step], rtol=0, atol=1e-13)


def test_recovers_from_a_push(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y, dt=dt)
    z, _ = dmp.rollout()
    extent = (dmp.g - dmp.z0).abs()[:, None]
    zp, vp = dmp.rollout(perturbation={60: (0.2 * extent[:, 0], -1.0)})
    deviation = (zp - z).abs() / extent
    assert deviation[:, 61].min() > 0.1  # the push is felt
    assert deviation[:, -1].max() < 1e-3  # and gone by the end


def test_callable_perturbation_holds_the_state(reaches):
    # A "stuck" policy: clamp z for 20 samples, then let go; it catches up with the goal.
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y, dt=dt)
    held = {}

    def hold(step, z, v):
        if 40 <= step < 60:
            held.setdefault("z", z)
            return held["z"], torch.zeros_like(v)
        return z, v

    zp, vp = dmp.rollout(perturbation=hold)
    z, _ = dmp.rollout()
    torch.testing.assert_close(zp[:, 40:60], z[:, 40:41].expand(-1, 20, -1))
    assert vp[:, 40:60].abs().max() == 0
    assert ((zp[:, -1] - z[:, -1]).abs() < 1e-3 * (dmp.g - dmp.z0).abs()).all()


def test_zero_kick_schedule_equals_the_unperturbed_rollout(curvy):
    Y, dt = curvy
    dmp = DiscreteDMP().fit(Y, dt=dt)
    for integrator in ("central", "rk4"):
        unperturbed = dmp.rollout(integrator=integrator, num_steps=300)
        stepped = dmp.rollout(integrator=integrator, num_steps=300, perturbation={0: (0.0, 0.0)})
        for a, b in zip(unperturbed, stepped):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-12)


def test_zero_weights_converge_to_the_goal_with_the_closed_form(reaches):
    Y, dt = reaches
    dmp = DiscreteDMP(integrator="rk4", substeps=4).fit(Y, dt=dt)
    with torch.no_grad():
        dmp.weights.zero_()
        dmp.v0_unit.zero_()
    z, _ = dmp.rollout(num_steps=400)
    u = torch.arange(400, dtype=torch.float64) / 199
    expected = dmp.g[:, None] + _free_deviation(u[None, :, None], 1.0) * (dmp.z0 - dmp.g)[:, None]
    torch.testing.assert_close(z, expected, rtol=0, atol=1e-8)


def test_batched_equals_looped(reaches, curvy):
    Y = torch.cat((reaches[0][:, :120], curvy[0]))  # (3, 120, 2)
    dt = curvy[1]
    batched = DiscreteDMP().fit(Y, dt=dt)
    goals = torch.tensor([[1.0, 1.0], [0.0, 2.0], [-1.0, 3.0]], dtype=torch.float64)
    z_fit, v_fit = batched.rollout()
    z_mod, _ = batched.rollout(g=goals, tau=1.5)
    for i in range(3):
        single = DiscreteDMP().fit(Y[i : i + 1], dt=dt)
        scale = single.weights.abs().max().item()
        torch.testing.assert_close(
            batched.weights[i : i + 1], single.weights, rtol=0, atol=1e-12 * scale
        )
        z, v = single.rollout()
        torch.testing.assert_close(z_fit[i : i + 1], z, rtol=0, atol=1e-12)
        torch.testing.assert_close(v_fit[i : i + 1], v, rtol=0, atol=1e-11)
        z, _ = single.rollout(g=goals[i], tau=1.5)
        torch.testing.assert_close(z_mod[i : i + 1], z, rtol=0, atol=1e-12)


def test_gradients_reach_start_and_goal():
    t = torch.linspace(0.0, 1.0, 25, dtype=torch.float64)
    Y = torch.stack((t**2, torch.sin(2 * t)), dim=-1)[None]
    dmp = DiscreteDMP(num_basis=10).fit(Y)
    z0 = torch.tensor([[0.1, -0.2]], dtype=torch.float64, requires_grad=True)
    g = torch.tensor([[1.3, 0.8]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: dmp.rollout(z0=a, g=b), (z0, g))


def test_gradients_reach_the_weights(curvy):
    Y, dt = curvy
    dmp = DiscreteDMP(num_basis=12).fit(Y, dt=dt)
    probe = torch.randn(Y.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)

    def loss():
        z, v = dmp.rollout(g=[0.5, 2.0])
        return (probe * z).sum() + (probe * v).sum()

    loss().backward()
    grad = dmp.weights.grad.clone()
    # The rollout is affine in the weights: central differences are exact up to rounding.
    for index in [(0, 0, 0), (0, 1, 5), (0, 0, 11)]:
        with torch.no_grad():
            dmp.weights[index] += 1.0
            up = loss()
            dmp.weights[index] -= 2.0
            down = loss()
            dmp.weights[index] += 1.0
        assert grad[index].item() == pytest.approx((up - down).item() / 2, rel=1e-8, abs=1e-10)


def test_float32_in_float32_out(reaches, nmse):
    Y, dt = reaches
    dmp = DiscreteDMP().fit(Y.float(), dt=dt)
    z, v = dmp.rollout()
    assert dmp.weights.dtype == dmp.z0.dtype == z.dtype == v.dtype == torch.float32
    assert nmse(z.double(), Y) < 1e-8


def test_state_dict_round_trip(curvy):
    Y, dt = curvy
    dmp = DiscreteDMP(num_basis=20, scale_forcing=False).fit(Y, dt=dt)
    restored = DiscreteDMP(num_basis=20, scale_forcing=False)
    restored.load_state_dict(dmp.state_dict())
    assert restored.dt == dmp.dt and restored.duration == dmp.duration
    for a, b in zip(restored.rollout(g=[1.0, 1.0]), dmp.rollout(g=[1.0, 1.0])):
        assert torch.equal(a, b)
    with pytest.raises(RuntimeError, match="size mismatch"):
        DiscreteDMP(num_basis=10).load_state_dict(dmp.state_dict())


def test_degenerate_goal_equals_start_in_scaled_mode(min_jerk, nmse):
    t = torch.linspace(0.0, 1.0, 100, dtype=torch.float64)
    there_and_back = torch.stack((torch.sin(math.pi * t) ** 2, t), dim=-1)[None]
    with pytest.raises(ValueError, match=r"scale_forcing=False.*|g != z0"):
        DiscreteDMP().fit(there_and_back)
    # The documented alternative: s = 1 reproduces it.
    z, _ = DiscreteDMP(scale_forcing=False).fit(there_and_back).rollout()
    assert nmse(z, there_and_back) < 1e-9
    with pytest.raises(ValueError, match="g != z0"):
        DiscreteDMP().fit(torch.ones(1, 10, 1, dtype=torch.float64))


_RAMP = torch.linspace(0, 1, 4)[None, :, None]


@pytest.mark.parametrize(
    ("Y", "kwargs", "error", "match"),
    [
        (torch.zeros(1, 2, 1), {}, ValueError, "at least 3 samples"),
        (torch.zeros(5, 2), {}, ValueError, r"\(B, T, D\)"),
        (torch.zeros(1, 5, 1, dtype=torch.int64), {}, TypeError, "floating-point"),
        (torch.tensor([[[0.0], [float("nan")], [1.0]]]), {}, ValueError, "NaN"),
        (torch.tensor([[[0.0], [float("inf")], [1.0]]]), {}, ValueError, "NaN or inf"),
        (_RAMP, {"dt": -0.1}, ValueError, "dt"),
        (_RAMP, {"t": torch.tensor([0.0, 1.0, 1.5, 3.0])}, ValueError, "uniformly"),
        (_RAMP, {"t": torch.arange(4.0), "dt": 0.5}, ValueError, "disagrees"),
        (_RAMP, {"t": torch.arange(3.0)}, ValueError, "shape"),
    ],
)
def test_fit_rejects_bad_input(Y, kwargs, error, match):
    with pytest.raises(error, match=match):
        DiscreteDMP().fit(Y, **kwargs)


def test_too_short_for_the_default_integrator_says_how_to_fix_it(min_jerk, nmse):
    Y, dt = min_jerk([[0.0]], [[1.0]], num_samples=5)
    # h = 1/4 is beyond the central scheme's stability limit for a_v = 25 (~ h a_v / 2 < 2)
    with pytest.raises(ValueError, match=r"too coarsely.*a_v <= (\d+\.?\d*)") as error:
        DiscreteDMP().fit(Y, dt=dt)
    a_v = float(re.search(r"a_v <= ([\d.]+)", str(error.value)).group(1))
    assert 10 < a_v < 16
    z, _ = DiscreteDMP(a_v=a_v).fit(Y, dt=dt).rollout()
    assert nmse(z, Y) < 1e-6  # consistent again: only the basis error is left


def test_time_stamps_give_the_same_fit_as_dt(reaches):
    Y, dt = reaches
    t = 5.0 + dt * torch.arange(Y.shape[1], dtype=torch.float64)
    a, b = DiscreteDMP().fit(Y, t=t), DiscreteDMP().fit(Y, dt=dt)
    assert a.dt == pytest.approx(dt)
    torch.testing.assert_close(a.rollout()[0], b.rollout()[0])


def test_rejects_bad_modulation_and_rollout_arguments(reaches):
    Y, dt = reaches
    with pytest.raises(RuntimeError, match="not fitted"):
        DiscreteDMP().rollout()
    dmp = DiscreteDMP().fit(Y, dt=dt)
    with pytest.raises(ValueError, match="dims"):
        dmp.modulate(g=torch.zeros(2, 3))
    with pytest.raises(ValueError, match="NaN"):
        dmp.modulate(z0=[float("nan"), 0.0])
    with pytest.raises(ValueError, match="tau"):
        dmp.modulate(tau=0.0)
    with pytest.raises(ValueError, match="num_steps"):
        dmp.rollout(num_steps=0)
    with pytest.raises(ValueError, match="integrator"):
        dmp.rollout(integrator="midpoint")
    with pytest.raises(ValueError, match="unstable"):
        dmp.rollout(integrator="euler", dt=0.5)
    with pytest.raises(ValueError, match="perturbation steps"):
        dmp.rollout(perturbation={500: (1.0, 0.0)})
    with pytest.raises(TypeError, match="perturbation"):
        dmp.rollout(perturbation=[1.0])
    with pytest.raises(ValueError, match="a_v"):
        DiscreteDMP(a_v=-1.0)


# -- scale_forcing="similarity" --------------------------------------------------------------


def _plane_rotation(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotation turning u's direction into v's, built from an orthonormal basis of their
    plane and the angle (independent of the library's Rodrigues form)."""
    e1 = u / u.norm()
    w = v - (v @ e1) * e1
    e2 = w / w.norm()
    angle = torch.atan2(v @ e2, v @ e1)
    eye = torch.eye(len(u), dtype=u.dtype)
    return (eye + (torch.cos(angle) - 1) * (torch.outer(e1, e1) + torch.outer(e2, e2))
            + torch.sin(angle) * (torch.outer(e2, e1) - torch.outer(e1, e2)))


@pytest.fixture
def bowed():
    """A 3-D path: a minimum-jerk ramp along x and a bulge across it (0.3 along y)."""
    s = torch.linspace(0.0, 1.0, 80, dtype=torch.float64)
    ramp = 10 * s**3 - 15 * s**4 + 6 * s**5
    return torch.stack((1.5 * ramp, 0.3 * torch.sin(math.pi * s), 0.2 * ramp), dim=-1)[None]


def test_similarity_modulation_is_the_rotated_scaled_image(bowed):
    fitted = DiscreteDMP(scale_forcing="similarity").fit(bowed, dt=0.01)
    z, _ = fitted.rollout()
    unscaled, _ = DiscreteDMP(scale_forcing=False).fit(bowed, dt=0.01).rollout()
    torch.testing.assert_close(z, unscaled, rtol=0, atol=1e-12)  # A = I at the fit
    z0, g = torch.tensor([0.2, -0.4, 1.0], dtype=torch.float64), torch.tensor(
        [-0.5, 1.2, 0.3], dtype=torch.float64)
    moved, v = fitted.modulate(z0=z0, g=g).rollout()
    u_demo = bowed[0, -1] - bowed[0, 0]
    A = (g - z0).norm() / u_demo.norm() * _plane_rotation(u_demo, g - z0)
    expected = z0 + (z[0] - z[0, 0]) @ A.T
    torch.testing.assert_close(moved[0], expected, rtol=0, atol=1e-10)
    torch.testing.assert_close(moved[0, 0], z0, rtol=0, atol=1e-12)
    assert float((moved[0, -1] - g).detach().norm()) < 1e-3  # ends at the new goal (the fit's error)


def test_similarity_equals_the_scaled_form_for_a_uniformly_scaled_displacement(curvy):
    # Both axes move net: the scaled form is well defined; a parallel, 2x displacement
    # is scaled alike in every axis, so the per-axis and the axis-free maps agree.
    demo, dt = curvy
    z0 = torch.tensor([0.3, -0.2], dtype=torch.float64)
    g = z0 + 2.0 * (demo[0, -1] - demo[0, 0])
    ours = DiscreteDMP(scale_forcing="similarity").fit(demo, dt=dt).rollout(z0=z0, g=g)
    scaled = DiscreteDMP().fit(demo, dt=dt).rollout(z0=z0, g=g)
    for a, b in zip(ours, scaled):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-10)


def test_similarity_keeps_a_bulge_that_the_scaled_form_multiplies(bowed):
    """The generalisation benchmark's seed blow-ups: a demonstration that barely moves net
    along one axis (y: 0) but bulges there; a new goal a little off that axis makes the
    scaled form's ratio (g' - z0') / (g - z0) huge along y."""
    demo = bowed.clone()
    demo[..., 1] += torch.linspace(0.0, 0.002, 80, dtype=torch.float64)  # y moves 2 mm net
    z0 = demo[0, 0]
    g = demo[0, -1] + torch.tensor([0.0, -0.014, 0.0], dtype=torch.float64)  # y: -12 mm net
    similar, _ = DiscreteDMP(scale_forcing="similarity").fit(demo, dt=0.01).rollout(
        z0=z0, g=g)
    scaled, _ = DiscreteDMP().fit(demo, dt=0.01).rollout(z0=z0, g=g)
    bulge = lambda z: float((z[0, :, 1] - z0[1]).abs().max())  # noqa: E731
    assert bulge(similar) == pytest.approx(0.3, abs=0.02)
    assert bulge(scaled) > 1.5  # the bulge x -6, flipped


def test_similarity_broadcasts_rejects_degenerate_and_unknown_modes(bowed, reaches):
    fitted = DiscreteDMP(scale_forcing="similarity").fit(bowed, dt=0.01)
    goals = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.5, -0.0, -0.2]],
                         dtype=torch.float64)  # the last: opposite to the demonstration's
    z, _ = fitted.modulate(g=goals).rollout()
    assert z.shape == (3, 80, 3)
    torch.testing.assert_close(z[:, -1], goals, rtol=0, atol=1e-3)
    back = torch.zeros((1, 80, 3), dtype=torch.float64)
    back[0, :, 0] = torch.sin(torch.linspace(0.0, math.pi, 80, dtype=torch.float64))
    with pytest.raises(ValueError, match="end where they start"):
        DiscreteDMP(scale_forcing="similarity").fit(back, dt=0.01)
    with pytest.raises(ValueError, match="scale_forcing must be True, False or 'similarity'"):
        DiscreteDMP(scale_forcing="per-axis")
