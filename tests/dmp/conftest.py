"""Demonstrations and the error measure shared by the DMP tests (all float64)."""

from __future__ import annotations

import math

import pytest
import torch
from helpers.stats import nmse as reference_nmse


def _min_jerk(s: torch.Tensor) -> torch.Tensor:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


@pytest.fixture
def min_jerk():
    """``make(z0, g, num_samples=200, duration=2.0) -> (Y (B, T, D), dt)``: min-jerk reaches."""

    def make(z0, g, num_samples: int = 200, duration: float = 2.0):
        z0 = torch.as_tensor(z0, dtype=torch.float64)
        g = torch.as_tensor(g, dtype=torch.float64)
        s = torch.linspace(0.0, 1.0, num_samples, dtype=torch.float64)
        Y = z0[:, None, :] + (g - z0)[:, None, :] * _min_jerk(s)[None, :, None]
        return Y, duration / (num_samples - 1)

    return make


@pytest.fixture
def figure8():
    """``make(A, num_samples, dt, phase=0) -> Y (1, T, 2)``: x = A sin(pi t), y = A sin(2 pi t).

    The paper's figure-8 (period 2 in x, 1 in y, so the fundamental period is 2).
    """

    def make(A: float, num_samples: int, dt: float, phase: float = 0.0):
        t = torch.arange(num_samples, dtype=torch.float64) * dt
        x = A * torch.sin(math.pi * t + phase)
        y = A * torch.sin(2 * math.pi * t + 2 * phase)
        return torch.stack((x, y), dim=-1)[None]

    return make


@pytest.fixture
def nmse():
    """nMSE as in METHOD.md (``helpers.stats.nmse``, independent of the library's)."""
    return reference_nmse
