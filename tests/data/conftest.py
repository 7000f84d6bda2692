"""Fixtures for the BVH, skeleton and punch tests: the real captures, skipped when absent."""

from __future__ import annotations

from pathlib import Path

import pytest

from motionlatent.data import mocap_dir

CMU = "cmu_14_03_excerpt.bvh"
BANDAI = "dataset-1_punch_normal_002.bvh"


def _capture(name: str) -> Path:
    path = mocap_dir() / name
    if not path.is_file():
        pytest.skip(f"real capture {name} not found in {mocap_dir()} (set "
                    "MOTIONLATENT_MOCAP_DIR to the folder holding shared/data/mocap)")
    return path


@pytest.fixture(scope="session")
def mocap_file():
    """``mocap_file(name)``: the path of a real capture, skipping the test when absent."""
    return _capture


@pytest.fixture(scope="session")
def cmu_path() -> Path:
    """The CMU boxing excerpt (120 fps, CMU units, ZYX rotations)."""
    return _capture(CMU)


@pytest.fixture(scope="session")
def bandai_path() -> Path:
    """The Bandai Namco punch take (30 fps, centimetres, ZXY rotations, dummy root)."""
    return _capture(BANDAI)


@pytest.fixture(scope="session", params=[CMU, BANDAI])
def capture_path(request: pytest.FixtureRequest) -> Path:
    """Each real capture in turn."""
    return _capture(request.param)
