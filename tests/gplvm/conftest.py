"""Data sets for the GPLVM tests, each a known smooth manifold (deterministic)."""

from __future__ import annotations

import math

import pytest
import torch


def cylinder(num_side: int = 12) -> torch.Tensor:
    """``(num_side**2, 6)``: a 286-degree section of a cylinder (2-D manifold) in 6-D.

    Sampled on a regular grid of the intrinsic coordinates ``(u, v)``; its 2-D PCA
    projection squeezes the far sides of the cylinder together, so only a nonlinear
    latent space keeps every neighbourhood.
    """
    s = torch.linspace(-1, 1, num_side, dtype=torch.float64)
    a, b = (g.reshape(-1) for g in torch.meshgrid(s, s, indexing="ij"))
    return torch.stack(
        [
            torch.cos(2.5 * a),
            torch.sin(2.5 * a),
            1.2 * b,
            0.3 * torch.sin(2 * a) * b,
            0.2 * torch.cos(3 * b),
            0.1 * a * b,
        ],
        dim=1,
    )


def spiral(num_points: int = 60) -> tuple[torch.Tensor, torch.Tensor]:
    """``(t (N,), Y (N, 6))``: a 1.5-turn spiral with growing radius, a 1-D curve in 6-D."""
    t = torch.linspace(0, 1, num_points, dtype=torch.float64)
    angle, radius = 3 * math.pi * t, 1 + t
    Y = torch.stack(
        [
            radius * torch.cos(angle),
            radius * torch.sin(angle),
            0.5 * torch.cos(2 * angle),
            0.3 * t,
            torch.sin(angle / 2),
            0.2 * radius * torch.sin(2 * angle),
        ],
        dim=1,
    )
    return t, Y


@pytest.fixture
def small_data() -> torch.Tensor:
    """``(12, 3)`` points on a smooth curve plus a little structure (for exact checks)."""
    t = torch.linspace(0, 2, 12, dtype=torch.float64)
    return torch.stack([torch.sin(2 * t), torch.cos(t), t**2 / 4], dim=1)


@pytest.fixture
def cylinder_data() -> torch.Tensor:
    """See :func:`cylinder`."""
    return cylinder()


@pytest.fixture
def spiral_data() -> tuple[torch.Tensor, torch.Tensor]:
    """See :func:`spiral`."""
    return spiral()
