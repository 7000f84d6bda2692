"""Fixtures for the BVH, skeleton and punch tests.

The CMU excerpt ships with the package, so its tests always run on the shipped file. The
Bandai Namco take is non-commercial and never shipped: its tests run when
``$MOTIONLATENT_MOCAP_DIR`` holds it (CI points the variable at a local copy) and skip with
the reason otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from motionlatent.data import MOCAP_DIR_ENV, shipped_mocap

CMU = "cmu_14_03_excerpt.bvh"
BANDAI = "dataset-1_punch_normal_002.bvh"


def _capture(name: str) -> Path:
    if name == CMU:
        return shipped_mocap(CMU)
    folder = os.environ.get(MOCAP_DIR_ENV)
    path = Path(folder) / name if folder else None
    if path is None or not path.is_file():
        pytest.skip(f"{name} is not shipped (non-commercial licence): set {MOCAP_DIR_ENV} to "
                    f"a folder holding it (now {folder!r})")
    return path


@pytest.fixture(scope="session")
def mocap_file():
    """``mocap_file(name)``: the path of a capture, skipping the test when it is absent."""
    return _capture


@pytest.fixture(scope="session")
def cmu_path() -> Path:
    """The shipped CMU boxing excerpt (120 fps, CMU units, ZYX rotations; ``.bvh.gz``)."""
    return _capture(CMU)


@pytest.fixture(scope="session")
def bandai_path() -> Path:
    """The Bandai Namco punch take (30 fps, centimetres, ZXY rotations, dummy root)."""
    return _capture(BANDAI)


@pytest.fixture(scope="session", params=[CMU, BANDAI])
def capture_path(request: pytest.FixtureRequest) -> Path:
    """Each real capture in turn."""
    return _capture(request.param)
