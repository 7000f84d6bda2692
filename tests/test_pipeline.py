"""End-to-end pipeline on tiny configurations; grid topology measures."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.data.synthetic import figure8, grid, parallel_reaches
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.gplvm import GPLVM
from motionlatent.kinematics import Robot
from motionlatent.pipeline import grid_topology, run_grid, run_pipeline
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
