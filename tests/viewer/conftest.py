"""A small latent space for the explorer's tests: three planar-arm reaches, PCA latents.

The GPLVM is not trained (PCA initialisation): the explorer shows any GPLVM, and the tests
compare what it shows against the model's own predictions, so training adds nothing.
"""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.gplvm import GPLVM, init_pca
from motionlatent.kinematics import Robot


@pytest.fixture(scope="module")
def planar_space() -> tuple[GPLVM, Robot]:
    """A GPLVM of three 40-sample joint-space reaches of the planar arm, and the arm."""
    robot = Robot.load("planar3")
    s = torch.linspace(0, 1, 40, dtype=torch.float64)[:, None]
    smooth = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    start = torch.tensor([0.3, 0.9, 0.6], dtype=torch.float64)
    goals = [torch.tensor(g, dtype=torch.float64) for g in
             ([0.9, 0.4, 0.2], [1.1, 0.7, -0.1], [0.6, 1.2, 0.5])]
    movements = [start + smooth * (g - start) + 0.02 * torch.sin(math.pi * s) for g in goals]
    model = GPLVM(torch.cat(movements), 2, Z_init=init_pca, sequence_lengths=[40, 40, 40])
    return model, robot
