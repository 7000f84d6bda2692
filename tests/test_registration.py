"""Time registration of reaches (motionlatent.registration) against closed-form profiles."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motionlatent.data.synthetic import minimum_jerk, reach_path
from motionlatent.evaluation import baselines
from motionlatent.experiments import generalisation
from motionlatent.registration import (
    common_phase,
    register_time,
    retime,
    task_progress,
)

START = torch.tensor([0.6, -0.1, 0.0], dtype=torch.float64)
GOAL = torch.tensor([0.6, 0.2, 0.1], dtype=torch.float64)


def test_register_time_recovers_the_common_phase_of_known_velocity_profiles():
    # Three straight reaches, profiles s^p (s minimum jerk), of 41, 51 and 61 samples.
    powers, lengths = (0.8, 1.0, 1.25), (41, 51, 61)
    x = [reach_path(START, GOAL, num_steps=n, power=p) for p, n in zip(powers, lengths)]
    registration = register_time(x)
    assert not registration.identity
    for m, n in enumerate(lengths):
        # Independent: each closed-form profile sampled on its own grid, interpolated
        # linearly (numpy) onto the n-sample grid of normalised time, averaged.
        grid = np.linspace(0.0, 1.0, n)
        expected = np.mean([
            np.interp(grid, np.linspace(0.0, 1.0, k), minimum_jerk(k).numpy() ** p)
            for p, k in zip(powers, lengths)], axis=0)
        np.testing.assert_allclose(registration.phase[m].numpy(), expected, rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(registration.progress[m].numpy(),
                                   minimum_jerk(n).numpy() ** powers[m], rtol=0, atol=1e-12)
        # Registered, each reach is the straight path along the common phase (to the linear
        # interpolation between its samples); back along its own progress it is itself.
        along = registration.register(m, x[m])
        straight = START + registration.phase[m][:, None] * (GOAL - START)
        torch.testing.assert_close(along, straight, rtol=0, atol=5e-4)
        torch.testing.assert_close(registration.unregister(m, along), x[m], rtol=0, atol=1e-3)
    torch.testing.assert_close(registration.phase_at(51), registration.phase[1], rtol=0,
                               atol=0)


def test_reaches_sharing_one_timing_register_to_themselves():
    x = [reach_path(START, GOAL + 0.05 * k, num_steps=51, power=1.1) for k in range(3)]
    registration = register_time(x)
    assert registration.identity
    assert registration.register(1, x[1]) is x[1]
    assert registration.unregister(2, x[2]) is x[2]


def test_register_time_rejects_bad_reaches():
    with pytest.raises(ValueError, match="at least one reach"):
        register_time([])
    with pytest.raises(ValueError, match="goal differs"):
        register_time([torch.zeros(5, 3, dtype=torch.float64)])


def test_the_benchmark_keeps_the_old_names():
    # Public API: the benchmark's names are the library's functions.
    assert generalisation.task_progress is task_progress
    assert generalisation.common_phase is common_phase
    assert generalisation.retime is retime
    assert generalisation.similarity_transfer is baselines.similarity_transfer
    assert generalisation.similarity_map is baselines.similarity_map
