"""Geometry of the task-space generators (spacing, radii, minimum-jerk, figure-8)."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.data.synthetic import figure8, grid, minimum_jerk, parallel_reaches, star


def test_minimum_jerk_boundary_conditions_and_symmetry():
    num_steps = 201
    s = minimum_jerk(num_steps)
    dt = 1.0 / (num_steps - 1)
    assert s[0] == 0 and s[-1] == 1
    # s(tau) + s(1 - tau) = 1 and s(1/2) = 1/2 for the quintic.
    torch.testing.assert_close(s + s.flip(0), torch.ones_like(s), rtol=0, atol=1e-14)
    # Analytic derivatives: s' = 30 tau^2 (1 - tau)^2, s'' = 60 tau (1 - tau)(1 - 2 tau).
    velocity = torch.gradient(s, spacing=dt)[0]
    tau = torch.linspace(0, 1, num_steps, dtype=torch.float64)
    torch.testing.assert_close(velocity[1:-1], (30 * tau**2 * (1 - tau) ** 2)[1:-1],
                               rtol=0, atol=1e-3)
    accel = (s[2:] - 2 * s[1:-1] + s[:-2]) / dt**2
    expected_accel = 60 * tau * (1 - tau) * (1 - 2 * tau)
    torch.testing.assert_close(accel, expected_accel[1:-1], rtol=0, atol=1e-3)
    assert expected_accel[0] == 0 and expected_accel[-1] == 0


def test_grid_spacing_shape_and_centre():
    g = grid(rows=16, cols=16, spacing=0.1, centre=(0.1, 1.2, 0.0))
    pts = g.x.reshape(16, 16, 3)
    torch.testing.assert_close((pts[:, 1:] - pts[:, :-1]).norm(dim=-1),
                               torch.full((16, 15), 0.1, dtype=torch.float64))
    torch.testing.assert_close((pts[1:] - pts[:-1]).norm(dim=-1),
                               torch.full((15, 16), 0.1, dtype=torch.float64))
    torch.testing.assert_close(g.x.mean(0), torch.tensor([0.1, 1.2, 0.0], dtype=torch.float64))
    assert float(g.x[:, 0].max() - g.x[:, 0].min()) == pytest.approx(1.5)


def test_parallel_reaches_are_parallel_straight_and_spread():
    d = parallel_reaches(num_reaches=6, spacing=0.06, length=0.3, num_steps=50,
                         placement_jitter=0.02, rotation_jitter=0.2, seed=3)
    direction = d.x[:, -1] - d.x[:, 0]
    torch.testing.assert_close(direction.norm(dim=-1), torch.full((6,), 0.3, dtype=torch.float64))
    unit = direction / direction.norm(dim=-1, keepdim=True)
    torch.testing.assert_close(unit, unit[:1].expand_as(unit))  # parallel
    # Straight: every sample lies on its start-goal segment.
    rel = d.x - d.x[:, :1]
    along = (rel * unit[:, None]).sum(-1, keepdim=True)
    torch.testing.assert_close(rel, along * unit[:, None], rtol=0, atol=1e-12)
    spread = (d.x[-1, 0] - d.x[0, 0]).norm()
    assert float(spread) == pytest.approx(0.3)
    # The seed moves the placement, the geometry stays.
    other = parallel_reaches(num_reaches=6, spacing=0.06, length=0.3, num_steps=50,
                             placement_jitter=0.02, rotation_jitter=0.2, seed=4)
    assert not torch.allclose(other.x, d.x)
    torch.testing.assert_close(parallel_reaches(num_reaches=6, spacing=0.06, length=0.3,
                                                num_steps=50, placement_jitter=0.02,
                                                rotation_jitter=0.2, seed=3).x, d.x)


def test_star_starts_and_goals_on_quarter_circles():
    centre = torch.tensor([0.3, -0.3, 0.0], dtype=torch.float64)
    d = star(num_reaches=10, inner_radius=0.5, outer_radius=2.0, scale=0.15, num_steps=30)
    assert d.x.shape == (10, 30, 3)
    torch.testing.assert_close((d.x[:, 0] - centre).norm(dim=-1),
                               torch.full((10,), 0.075, dtype=torch.float64))
    torch.testing.assert_close((d.x[:, -1] - centre).norm(dim=-1),
                               torch.full((10,), 0.3, dtype=torch.float64))
    angles = torch.atan2(d.x[:, -1, 1] - centre[1], d.x[:, -1, 0] - centre[0])
    torch.testing.assert_close(angles, torch.linspace(0, math.pi / 2, 10, dtype=torch.float64))


def test_figure8_amplitudes_keep_the_papers_ratios():
    d = figure8(amplitudes=(0.1, 0.2, 0.3), scale=0.5, num_steps=400)
    centre = torch.tensor([0.45, -0.15, 0.0], dtype=torch.float64)
    rel = d.x - centre
    # Default plane: u along y, v along z; u = A sin(pi t) peaks at A, v = A sin(2 pi t) too.
    torch.testing.assert_close(rel[..., 1].abs().amax(-1),
                               torch.tensor([0.05, 0.1, 0.15], dtype=torch.float64))
    torch.testing.assert_close(rel[..., 2].abs().amax(-1),
                               torch.tensor([0.05, 0.1, 0.15], dtype=torch.float64))
    torch.testing.assert_close(rel[..., 0], torch.zeros_like(rel[..., 0]))
    t = d.t
    expected_v = 0.15 * torch.sin(2 * math.pi * t)
    torch.testing.assert_close(rel[2, :, 2], expected_v)
    assert d.periodic and d.t[0] == 0 and d.dt == pytest.approx(2.0 / 400)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: grid(spacing=-1.0), "spacing"),
        (lambda: parallel_reaches(num_reaches=2), "num_reaches"),
        (lambda: star(inner_radius=2.0, outer_radius=1.0), "inner_radius"),
        (lambda: figure8(amplitudes=(0.1,)), "amplitudes"),
        (lambda: grid(centre=(0.0, 1.0)), "centre"),
        (lambda: grid(plane_axes=((1, 0, 0), (2, 0, 0))), "parallel"),
    ],
)
def test_bad_generator_arguments_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()
