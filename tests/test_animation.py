"""Run animations: frames, timing and what they show."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from PIL import Image

from motionlatent.animation import animate_movements
from motionlatent.kinematics import Robot
from motionlatent.viewer.bodies import RobotBody


def _moves(T: int) -> torch.Tensor:
    s = torch.linspace(0, 1, T, dtype=torch.float64)[:, None]
    return torch.tensor([0.2, 0.5, 0.3], dtype=torch.float64) + s * torch.tensor(
        [1.0, -0.5, 0.4], dtype=torch.float64)


def test_gif_has_one_frame_per_sample_and_the_arm_moves(tmp_path):
    body = RobotBody(Robot.load("planar3"))
    q = _moves(25)
    paths = animate_movements(body, {"demos": {"a": q, "b": q + 0.2}, "fitted": {"f": q},
                                     "empty": {}}, tmp_path / "m.gif", fps=10, mp4=False)
    assert paths == [tmp_path / "m.gif"]
    with Image.open(paths[0]) as gif:
        assert gif.n_frames == 25 and gif.info["duration"] == 100 and gif.info["loop"] == 0
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"), dtype=float)
        gif.seek(24)
        last = np.asarray(gif.convert("RGB"), dtype=float)
        width = gif.size[0]
    assert width > 2 * 150  # two panels ("empty" dropped), side by side
    assert np.abs(first - last).mean() > 0.5  # the arms moved


def test_long_movements_are_subsampled_and_bad_paths_refused(tmp_path):
    body = RobotBody(Robot.load("planar3"))
    paths = animate_movements(body, {"x": {"a": _moves(200), "short": _moves(7)}},
                              tmp_path / "m.gif", max_frames=30, mp4=False)
    with Image.open(paths[0]) as gif:
        assert gif.n_frames == 30
    with pytest.raises(ValueError, match="must end in .gif"):
        animate_movements(body, {"x": {"a": _moves(5)}}, tmp_path / "m.png")
    with pytest.raises(ValueError, match="nothing to animate"):
        animate_movements(body, {"x": {}}, tmp_path / "n.gif")


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="needs ffmpeg on the PATH")
def test_mp4_beside_the_gif_where_ffmpeg_exists(tmp_path):
    body = RobotBody(Robot.load("planar3"))
    paths = animate_movements(body, {"x": {"a": _moves(12)}}, tmp_path / "m.gif")
    assert paths[1] == tmp_path / "m.mp4" and paths[1].read_bytes()[4:8] == b"ftyp"


@pytest.mark.slow
def test_a_run_with_animation_on_writes_the_gif(tmp_path):
    from hydra import compose, initialize_config_dir

    import motionlatent.cli  # noqa: F401  (registers the app schema)
    from motionlatent._paths import conf_dir
    from motionlatent.cli.app import run

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=[
            "experiment=puma_parallel", "dataset.num_steps=20", "dataset.num_reaches=4",
            "trainer.max_steps=10", "plots=false", "animation=true"])
    run(cfg, tmp_path, "puma_parallel")
    with Image.open(tmp_path / "movements.gif") as gif:
        assert gif.n_frames == 20
        assert gif.size[0] > 4 * 150  # demonstrations, fitted, modulated, interpolated
