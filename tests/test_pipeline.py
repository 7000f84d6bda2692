"""End-to-end pipeline on tiny configurations; grid topology measures."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from motionlatent.data.synthetic import figure8, grid, minimum_jerk, parallel_reaches
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.gplvm import GPLVM
from motionlatent.kinematics import Robot
from motionlatent.pipeline import (
    PERIODIC_NUM_BASIS,
    conditioning_neighbours,
    default_policy,
    grid_topology,
    run_grid,
    run_latent_pipeline,
    run_pipeline,
)
from motionlatent.registration import task_progress
from motionlatent.training import LatentSpaceFitter

FAST_FIT = LatentSpaceFitter(model=GPLVM, trainer={"max_steps": 40})


def test_parallel_reaches_pipeline_errors_are_small(puma):
    data = parallel_reaches(num_reaches=5, spacing=0.075, length=0.3, num_steps=40,
                            centre=(0.62, 0.0, -0.05), plane_axes=((0, 1, 0), (0, 0, 1)))
    result = run_pipeline(puma, data, fit_model=FAST_FIT, policy=DiscreteDMP(),
                          representative=0, held_out=2,
                          ik_options={"orientation": puma.default_rotation})
    # FK of the IK reproduces the demonstrations.
    torch.testing.assert_close(puma.fk(torch.stack(result.q)), data.x, rtol=0, atol=1e-6)
    # The held-out movement is never seen by the GPLVM.
    assert result.model.num_data == 4 * 40 and result.train == [0, 1, 3, 4]
    assert result.modulated == [1, 3, 4]
    # Modulated rollouts start and end where the targets' latents do.
    for m, Z_mod in zip(result.modulated, result.Z_modulated):
        torch.testing.assert_close(Z_mod[0], result.Z[m][0], rtol=0, atol=1e-9)
        assert float((Z_mod[-1] - result.Z[m][-1]).norm()) < 1e-3
    metrics = result.metrics()
    for column in ("fitted", "modulated", "interpolated"):
        for space in ("joint", "task"):
            assert metrics[column][space]["mean"] < 1.0, (column, space)  # < 1e-3 nMSE
    assert metrics["reconstruction"]["latent"]["mean"] is None
    assert metrics["interpolated"]["latent"]["mean"] is None
    assert len(metrics["per_movement"]["modulated"]["task"]) == 3


def test_figure8_pipeline_modulates_amplitude(puma):
    data = figure8(amplitudes=(0.1, 0.2, 0.3), scale=0.5, num_steps=100,
                   centre=(0.62, 0.0, -0.05))
    result = run_pipeline(puma, data, fit_model=FAST_FIT, policy=PeriodicDMP(),
                          representative=2, held_out=1,
                          ik_options={"orientation": puma.default_rotation})
    metrics = result.metrics()
    assert metrics["modulated"]["task"]["mean"] < 3.17  # the paper's Table 2 mean
    assert metrics["interpolated"]["task"]["mean"] < 4.98
    # The interpolated (A = 0.2) figure-8 is about twice as large as the modulated A = 0.1.
    extent = lambda x: float((x.max(0).values - x.min(0).values).norm())  # noqa: E731
    assert extent(result.x_interpolated) / extent(result.x_modulated[0]) == pytest.approx(
        2.0, rel=0.05)


def test_mismatched_policy_and_bad_roles_raise(puma):
    data = parallel_reaches(num_reaches=3, num_steps=20)
    with pytest.raises(ValueError, match="does not match"):
        run_pipeline(puma, data, fit_model=FAST_FIT, policy=PeriodicDMP(),
                     representative=0, held_out=1)
    with pytest.raises(ValueError, match="interior"):
        run_pipeline(puma, data, fit_model=FAST_FIT, policy=DiscreteDMP(),
                     representative=1, held_out=0)


def test_unreachable_data_fail_loudly(puma):
    data = parallel_reaches(num_reaches=3, num_steps=20, centre=(3.0, 0.0, 0.0))
    with pytest.raises(RuntimeError, match="IK failed"):
        run_pipeline(puma, data, fit_model=FAST_FIT, policy=DiscreteDMP(),
                     representative=0, held_out=1)


def test_planar_grid_latent_space_keeps_topology():
    robot = Robot.load("planar3")
    data = grid(rows=6, cols=6, spacing=0.1, centre=(1.6, 0.0, 0.0))
    result = run_grid(robot, data, fit_model=FAST_FIT)
    assert result.metrics()["reconstruction"]["task"]["mean"] < 0.01
    assert result.topology["fold_free"] == 1.0


def test_grid_topology_detects_folds_and_tears():
    rows = cols = 5
    ij = torch.stack(torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij"),
                     dim=-1).reshape(-1, 2).double()
    # A smooth anisotropic, nonlinear distortion keeps the topology.
    warped = torch.stack([ij[:, 0] + 0.1 * ij[:, 0] ** 2, ij[:, 1] * (1 + 0.2 * ij[:, 0])], -1)
    topo = grid_topology(warped, (rows, cols))
    assert topo["fold_free"] == 1.0 and topo["distance_rank_correlation"] > 0.8
    # Folding the last column back over the previous one flips its cells.
    folded = ij.clone()
    last = folded[:, 1] == cols - 1
    folded[last, 1] = cols - 2.5
    assert grid_topology(folded, (rows, cols))["fold_free"] == pytest.approx(
        1 - (rows - 1) / ((rows - 1) * (cols - 1)))
    # Shuffled latents destroy distance ranks.
    shuffled = ij[torch.randperm(rows * cols, generator=torch.Generator().manual_seed(0))]
    assert grid_topology(shuffled, (rows, cols))["distance_rank_correlation"] < 0.5
    with pytest.raises(ValueError, match="shape"):
        grid_topology(ij[:-1], (rows, cols))
    assert math.isfinite(topo["distance_rank_correlation"])


def _stub_space(offsets, num_steps=30, bulges=None):
    """Movements whose latents (an unfitted GPLVM's, set by ``Z_init``) are one curved path
    translated by ``offsets`` (with ``bulges``: movement ``m``'s bowed by an extra
    ``bulges[m] sin(pi s)`` along the second axis, its endpoints kept); the data
    ``(Z, z1 z2)``, the task map the identity."""
    s = torch.linspace(0.0, 1.0, num_steps, dtype=torch.float64)
    base = torch.stack([s, 0.3 * torch.sin(math.pi * s) + 0.2 * s], dim=-1)
    bulges = bulges or [0.0] * len(offsets)
    bow = torch.stack([0 * s, torch.sin(math.pi * s)], dim=-1)
    Z = [base + k * bow + torch.tensor(o, dtype=torch.float64)
         for o, k in zip(offsets, bulges)]
    q = [torch.cat([z, z[:, :1] * z[:, 1:]], dim=-1) for z in Z]
    model = GPLVM(torch.cat(q), 2, Z_init=torch.cat(Z),
                  sequence_lengths=[num_steps] * len(offsets), noise_variance=1e-4)
    return q, base, model


def test_conditioned_interpolation_of_identical_shape_neighbours_is_their_similarity_image():
    q, base, model = _stub_space([(0.0, 0.0), (0.0, 0.4), (0.1, 0.9), (0.2, 1.6)])
    ends = torch.stack([q[1][0] * 0.5 + q[3][0] * 0.5, q[1][-1] * 0.7 + q[3][-1] * 0.3])
    w = 0.25
    result = run_latent_pipeline(q, q, dt=0.02, to_task=lambda v: v, model=model,
                                 policy=DiscreteDMP(scale_forcing="similarity"),
                                 representative=0, held_out=None, neighbours=(1, 3), weight=w,
                                 interpolation_ends=ends)
    assert result.interpolation == "conditioned" and result.registration is None
    # The neighbours' blend is the shared shape, translated: its displacement is base's.
    blend = (1 - w) * model.Z.detach()[30:60] + w * model.Z.detach()[90:120]
    torch.testing.assert_close(blend - blend[0], base - base[0], rtol=0, atol=1e-12)
    z0, g = model.project(ends).detach()
    # The similarity taking u to v, by complex division (an independent 2-D formula).
    u, v = blend[-1] - blend[0], g - z0
    c = complex(float(v[0]), float(v[1])) / complex(float(u[0]), float(u[1]))
    A = torch.tensor([[c.real, -c.imag], [c.imag, c.real]], dtype=torch.float64)
    # Exactly: the blend's own DMP reproduction mapped by A, placed at z0 (the DMP is
    # linear in its demonstration) ...
    own = DiscreteDMP(scale_forcing="similarity").fit(blend[None], dt=0.02).rollout()[0][0]
    torch.testing.assert_close(result.Z_interpolated, z0 + (own - own[0]) @ A.T, rtol=0,
                               atol=1e-9)
    # ... and the analytic similarity image of the shape, to the DMP's reproduction error.
    extent = float((g - z0).norm())
    error = float((result.Z_interpolated - (z0 + (base - base[0]) @ A.T)).norm(dim=-1).max())
    assert error < 0.01 * extent


def test_conditioned_modulation_of_translates_is_the_shape_carried_by_its_similarity():
    # Movements 1-4 are translates of one shape along the second latent axis (offsets 0,
    # 0.4, 0.9, 1.5); the representative 0, far below, is bowed by 0.3 more. Task space is
    # the data (z1, z2, z1 z2): at the start (z1 = 0) and goal (z1 = 1) two translates by
    # (0, d) differ by (0, d, 0) and (0, d, d), so the task-space distance is |d| sqrt(3)
    # and the conditioning neighbours follow the offsets.
    offsets = [(0.0, -3.0), (0.0, 0.0), (0.0, 0.4), (0.0, 0.9), (0.0, 1.5)]
    q, base, model = _stub_space(offsets, bulges=[0.3, 0.0, 0.0, 0.0, 0.0])
    options = dict(dt=0.02, to_task=lambda v: v, model=model, representative=0,
                   held_out=None, neighbours=(1, 3),
                   policy=DiscreteDMP(scale_forcing="similarity"))
    result = run_latent_pipeline(q, q, modulation="conditioned", **options)
    assert result.modulated == [1, 2, 3, 4] and result.metrics()["modulation"] == "conditioned"
    # Nearest two others by |offset difference|; the weight is where the movement's
    # offset lies between theirs (0 beyond the nearer one, at the edge of the set).
    expected = [((2, 3), 0.0), ((1, 3), 0.4 / 0.9), ((2, 4), 0.5 / 1.1), ((3, 2), 0.0)]
    for ((a, b), w), ((a_e, b_e), w_e) in zip(result.modulation_sources, expected):
        assert (a, b) == (a_e, b_e) and w == pytest.approx(w_e, abs=1e-12)
    # Every blend of translates is a translate; the similarity taking its displacement to
    # the movement's own is the identity, so each modulated path is the DMP's reproduction
    # of the shape placed at the movement's start (the DMP is translation equivariant) ...
    own = DiscreteDMP(scale_forcing="similarity").fit(base[None], dt=0.02).rollout()[0][0]
    Z = model.Z.detach().split(30)
    extent = float((base[-1] - base[0]).norm())
    for m, Z_m in zip(result.modulated, result.Z_modulated):
        torch.testing.assert_close(Z_m, Z[m][0] + own - own[0], rtol=0, atol=1e-9)
        # ... the movement itself to the reproduction error ...
        assert float((Z_m - Z[m]).norm(dim=-1).max()) < 0.01 * extent
    # ... while the representative's bowed shape misses every one of them by its bow.
    paper = run_latent_pipeline(q, q, modulation="representative", **options)
    assert paper.modulation_sources == []
    for m, Z_m in zip(paper.modulated, paper.Z_modulated):
        assert float((Z_m - Z[m]).norm(dim=-1).max()) > 0.2
    assert (result.metrics()["modulated"]["joint"]["mean"]
            < 0.01 * paper.metrics()["modulated"]["joint"]["mean"])
    # The new movement does not depend on how the training ones are reproduced.
    torch.testing.assert_close(result.Z_interpolated, paper.Z_interpolated, rtol=0, atol=0)


def test_conditioning_neighbours_rule_and_its_errors():
    ends = {k: torch.tensor(v, dtype=torch.float64)
            for k, v in ((0, [0.0, 0.0]), (1, [1.0, 0.0]), (2, [3.0, 1.0]))}
    # 1's nearest are 0 (distance 1) and 2 (sqrt 5); on 0 -> 2 it lies at (3 + 0) / 10.
    assert conditioning_neighbours(ends, 1) == ((0, 2), pytest.approx(0.3, abs=1e-12))
    # With one other movement, the blend is that movement.
    assert conditioning_neighbours({0: ends[0], 4: ends[2]}, 4) == ((0, 0), 0.0)
    with pytest.raises(ValueError, match="movement 5"):
        conditioning_neighbours(ends, 5)
    with pytest.raises(ValueError, match="movement 0"):
        conditioning_neighbours({0: ends[0]}, 0)


def test_representative_interpolation_is_the_papers_average_of_cp_parameters():
    q, _, model = _stub_space([(0.0, 0.0), (0.0, 0.4), (0.1, 0.9), (0.2, 1.6)])
    result = run_latent_pipeline(q, q, dt=0.02, to_task=lambda v: v, model=model,
                                 policy=DiscreteDMP(), representative=0, held_out=None,
                                 neighbours=(1, 3), interpolation="representative")
    Z = model.Z.detach().split(30)
    reference = DiscreteDMP().fit(Z[0][None], dt=0.02)
    expected = reference.modulate(z0=(Z[1][:1] + Z[3][:1]) / 2, g=(Z[1][-1:] + Z[3][-1:]) / 2,
                                  tau=1.0).rollout(num_steps=30)[0][0]
    torch.testing.assert_close(result.Z_interpolated, expected, rtol=0, atol=1e-12)
    assert result.metrics()["interpolation"] == "representative"


def test_registered_pipeline_learns_the_common_phase_and_replays_own_timings(puma):
    powers = (0.8, 1.25, 1.0, 0.9, 1.2)
    data = parallel_reaches(num_reaches=5, spacing=0.075, length=0.3, num_steps=40,
                            centre=(0.62, 0.0, -0.05), plane_axes=((0, 1, 0), (0, 0, 1)),
                            profile_powers=powers)
    result = run_pipeline(puma, data, fit_model=FAST_FIT, representative=0, held_out=2,
                          ik_options={"orientation": puma.default_rotation})
    assert isinstance(result.policy, DiscreteDMP) and result.policy.scale_forcing == "similarity"
    reg = result.registration
    assert reg is not None and not reg.identity and result.metrics()["register_time"]
    # The common phase of the training reaches (not the held-out one): their mean progress.
    s = minimum_jerk(40)
    mean = torch.stack([s ** powers[m] for m in result.train]).mean(0)
    torch.testing.assert_close(reg.phase_at(40), mean, rtol=0, atol=1e-12)
    # The new reach follows that phase; the reproduced training reaches their own timing.
    assert float((task_progress(result.x_interpolated) - mean).abs().max()) < 0.02
    for m, x_m in zip(result.modulated, result.x_modulated):
        assert float((task_progress(x_m) - s ** powers[m]).abs().max()) < 0.02
    # Registered, the interpolated reach is closer to the truth than unregistered.
    plain = run_pipeline(puma, data, fit_model=FAST_FIT, representative=0, held_out=2,
                         register_time=False, ik_options={"orientation": puma.default_rotation})
    assert plain.registration is None
    assert (result.metrics()["interpolated"]["task"]["mean"]
            < plain.metrics()["interpolated"]["task"]["mean"])


@pytest.mark.parametrize("options, message", [
    ({"interpolation": "blend"}, "'blend'"),
    ({"register_time": "yes"}, "'yes'"),
    ({"register_time": 1}, "1"),
    ({"modulation": "nearest"}, "modulation .*'nearest'"),
])
def test_bad_interpolation_options_raise_naming_the_value(puma, options, message):
    data = parallel_reaches(num_reaches=3, num_steps=20)
    with pytest.raises(ValueError, match=message):
        run_pipeline(puma, data, fit_model=FAST_FIT, representative=0, held_out=1, **options)


def test_bad_latent_pipeline_options_raise_naming_the_value():
    q, _, model = _stub_space([(0.0, 0.0), (0.0, 0.4), (0.1, 0.9), (0.2, 1.6)])
    common = dict(dt=0.02, to_task=lambda v: v, model=model, representative=0, held_out=None,
                  neighbours=(1, 3))
    with pytest.raises(ValueError, match="1.5"):
        run_latent_pipeline(q, q, policy=DiscreteDMP(), weight=1.5, **common)
    with pytest.raises(ValueError, match="PeriodicDMP"):
        run_latent_pipeline(q, q, policy=PeriodicDMP(), register_time=True, **common)
    with pytest.raises(ValueError, match="'nearest'"):
        run_latent_pipeline(q, q, policy=DiscreteDMP(), interpolation="nearest", **common)
    with pytest.raises(ValueError, match="modulation .*'blend'"):
        run_latent_pipeline(q, q, policy=DiscreteDMP(), modulation="blend", **common)
    with pytest.raises(ValueError, match="period=2.0"):
        run_latent_pipeline(q, q, policy=DiscreteDMP(), period=2.0, **common)


def test_a_known_period_reaches_every_periodic_fit():
    # Three one-cycle figure-8 latent paths of 2 s; with period=2.0 the policies use it
    # rather than estimating it from the data.
    t = torch.arange(100, dtype=torch.float64) * 0.02
    Z = [a * torch.stack([torch.sin(math.pi * t), torch.sin(2 * math.pi * t)], -1)
         for a in (0.1, 0.2, 0.3)]
    q = [torch.cat([z, z[:, :1] ** 2], dim=-1) for z in Z]
    model = GPLVM(torch.cat(q), 2, Z_init=torch.cat(Z), sequence_lengths=[100] * 3,
                  noise_variance=1e-4)
    result = run_latent_pipeline(q, q, dt=0.02, to_task=lambda v: v, model=model,
                                 policy=PeriodicDMP(), representative=2, held_out=None,
                                 neighbours=(0, 2), period=2.0)
    assert result.policy.period == pytest.approx(2.0, rel=1e-12)
    # The conditioned figure-8 is the blend of its neighbours (amplitude 0.2), reproduced.
    torch.testing.assert_close(result.Z_interpolated, 0.5 * (Z[0] + Z[2]), rtol=0, atol=2e-3)


def test_periodic_data_refuse_time_registration(puma):
    data = figure8(amplitudes=(0.1, 0.2, 0.3), scale=0.5, num_steps=40)
    with pytest.raises(ValueError, match="register_time=True"):
        run_pipeline(puma, data, fit_model=FAST_FIT, representative=2, held_out=1,
                     register_time=True)


def test_default_periodic_policy_smooths_noise_away_and_still_fits_a_smooth_cycle():
    # A smooth 2-D cycle (harmonics 1 and 2, 100 samples a period) with white noise: a
    # policy with K basis functions per cycle is a least-squares fit in a space of about K
    # dimensions, so it keeps about K / 100 of the noise power; 50 (PeriodicDMP's default)
    # keep (and through the forcing's differences amplify) far more.
    dt, period = 0.02, 2.0
    t = torch.arange(100, dtype=torch.float64) * dt
    w = 2 * math.pi / period
    clean = torch.stack([torch.sin(w * t) + 0.3 * torch.cos(2 * w * t),
                         0.5 * torch.sin(2 * w * t)], -1)
    generator = torch.Generator().manual_seed(0)
    kept = {"default": [], "50": []}
    for _ in range(3):
        noisy = clean + 0.02 * torch.randn(clean.shape, generator=generator,
                                           dtype=torch.float64)
        for name, policy in (("default", default_policy(True)), ("50", PeriodicDMP())):
            z = policy.fit(noisy[None], dt=dt, period=period).rollout()[0][0]
            kept[name].append(float(((z - clean) ** 2).mean() / ((noisy - clean) ** 2).mean()))
    assert default_policy(True).num_basis == PERIODIC_NUM_BASIS < 50
    assert np.mean(kept["default"]) < 0.25 < 0.5 < np.mean(kept["50"])
    fitted = default_policy(True).fit(clean[None], dt=dt, period=period).rollout()[0][0]
    assert float(((fitted - clean) ** 2).mean() / clean.var(0).mean()) < 1e-6
