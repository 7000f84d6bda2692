"""Shared fixtures: deterministic seeding and composing the app's Hydra config."""

from __future__ import annotations

import os
import random

import numpy as np
import pytest
import torch

from motionlatent.threads import num_threads

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _seed_everything():
    """Seed torch, numpy and random before each test; restore their states afterwards."""
    torch_state, np_state, py_state = torch.get_rng_state(), np.random.get_state(), random.getstate()
    torch.manual_seed(0)
    np.random.seed(0)
    random.seed(0)
    yield
    torch.set_rng_state(torch_state)
    np.random.set_state(np_state)
    random.setstate(py_state)


#: Intra-op threads per test: ``$OMP_NUM_THREADS`` (CI runs the suite with 1 and with 2),
#: else 1.
TEST_THREADS = max(1, int(os.environ.get("OMP_NUM_THREADS") or 1))


@pytest.fixture(autouse=True)
def _test_threads():
    """Run each test on ``TEST_THREADS`` intra-op threads (restored afterwards).

    One by default: the tensors here are small (why one thread: ``motionlatent.threads``).
    CI repeats the fast tests with ``OMP_NUM_THREADS=2``, so that no result depends on a
    single-threaded summation order.
    """
    with num_threads(TEST_THREADS):
        yield


@pytest.fixture(scope="session")
def puma():
    """The shipped PUMA-560 (``Robot.load("puma560")``)."""
    from motionlatent.kinematics import Robot

    return Robot.load("puma560")


@pytest.fixture(scope="session")
def planar():
    """The shipped planar 3-link arm (``Robot.load("planar3")``)."""
    from motionlatent.kinematics import Robot

    return Robot.load("planar3")


@pytest.fixture
def compose_app():
    """``compose_app(overrides) -> DictConfig`` of ``conf/config.yaml`` (Hydra state cleared)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import motionlatent.cli  # noqa: F401  (registers the app schema)
    from motionlatent._paths import conf_dir

    def _compose(overrides: list[str] | None = None):
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return compose("config", overrides=list(overrides or []))

    yield _compose
    GlobalHydra.instance().clear()
