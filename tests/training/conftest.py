"""Fixtures for the trainer tests: small GPLVMs and a deterministic single-threaded run."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from motionlatent.gplvm import GPLVM


@pytest.fixture(autouse=True)
def _deterministic_single_thread():
    """Seed every generator, use one thread (small problems), restore both afterwards."""
    threads = torch.get_num_threads()
    torch_state, np_state, py_state = (
        torch.get_rng_state(),
        np.random.get_state(),
        random.getstate(),
    )
    torch.set_num_threads(1)
    torch.manual_seed(0)
    np.random.seed(0)
    random.seed(0)
    yield
    torch.set_num_threads(threads)
    torch.set_rng_state(torch_state)
    np.random.set_state(np_state)
    random.setstate(py_state)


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
