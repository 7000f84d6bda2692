"""Fixtures for the trainer tests: small GPLVMs (seeding and threads: tests/conftest.py)."""

from __future__ import annotations


import pytest
import torch

from motionlatent.gplvm import GPLVM


@pytest.fixture
def curve_data() -> torch.Tensor:
    """``(30, 3)`` points on a smooth curve."""
    t = torch.linspace(0, 3, 30, dtype=torch.float64)
    return torch.stack([torch.sin(t), torch.cos(2 * t), 0.5 * t], dim=1)


@pytest.fixture
def make_model(curve_data):
    """Factory of fresh, identical GPLVMs on ``curve_data``."""

    def make(**kwargs) -> GPLVM:
        return GPLVM(curve_data, kwargs.pop("latent_dim", 2), **kwargs)

    return make
