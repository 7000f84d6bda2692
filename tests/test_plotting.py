"""Figures: what they show (axes, aspect, colorbars, legends, markers), and their formats.

``save_figure`` is intercepted to inspect the Matplotlib figure before it is written.
"""

from __future__ import annotations

from functools import partial

import pytest
import torch

import motionlatent.plotting as plotting
from motionlatent.data.synthetic import grid, parallel_reaches
from motionlatent.dmp import DiscreteDMP
from motionlatent.gplvm import GPLVM, init_pca
from motionlatent.kinematics import Robot
from motionlatent.pipeline import run_grid, run_pipeline


@pytest.fixture
def captured(monkeypatch):
    figures = []

    def keep(fig, path, **kwargs):
        figures.append(fig)
        return path

    monkeypatch.setattr(plotting, "save_figure", keep)
    return figures


def _untrained(Y, sequence_lengths=None):
    return GPLVM(Y, 2, Z_init=init_pca, sequence_lengths=sequence_lengths)


@pytest.fixture(scope="module")
def reaches_run():
    robot = Robot.load("planar3")
    data = parallel_reaches(num_reaches=5, num_steps=20, spacing=0.1, length=0.4,
                            centre=(0.5, 1.6, 0.0), plane_axes=((1, 0, 0), (0, 1, 0)))
    return run_pipeline(robot, data, fit_model=_untrained, policy=DiscreteDMP(),
                        representative=0, held_out=2)


def _labels(ax) -> tuple[str, str]:
    return ax.get_xlabel(), ax.get_ylabel()


def test_trajectory_figure_has_equal_latent_aspect_units_colorbar_and_outside_legend(
        reaches_run, captured, tmp_path):
    plotting.plot_trajectories(reaches_run, tmp_path / "t.png", labels=list("abcde"))
    (fig,) = captured
    ax_z, ax_x, ax_q, bar = fig.axes  # the colorbar is added last
    assert ax_z.get_aspect() == 1.0
    assert "latent" in ax_z.get_xlabel() and "latent" in ax_z.get_ylabel()
    assert bar.get_ylabel() == "GPLVM confidence"
    assert _labels(ax_x) == ("x (m)", "y (m)")
    assert ax_q.get_xlabel() == "sample" and "(rad)" in ax_q.get_ylabel()
    # The role legend is the figure's (below the panels), not inside a data panel.
    (legend,) = fig.legends
    names = [t.get_text() for t in legend.get_texts()]
    assert names == ["data", "held out (not trained on)", "fitted CP", "modulated CPs",
                     "interpolated", "start", "end"]
    # Fitted, 3 modulated (every training movement but the representative) and the
    # interpolated CP: each a start circle and an end square in both trajectory panels.
    for ax in (ax_z, ax_x):
        starts = [line for line in ax.lines if line.get_marker() == "o"]
        ends = [line for line in ax.lines if line.get_marker() == "s"]
        assert len(starts) == len(ends) == 1 + 3 + 1
        # The labels name the movements at their starts.
        assert sorted(t.get_text() for t in ax.texts) == list("abcde")
    # Roles differ in line style or width, not only in colour (grayscale-safe).
    styles = {(s["ls"], s.get("lw"), s.get("marker")) for s in plotting.ROLE_STYLES.values()}
    assert len(styles) == len(plotting.ROLE_STYLES)


def test_grid_figure_puts_each_task_grid_above_its_own_latent_grid(captured, tmp_path):
    robot = Robot.load("planar3")
    results = [run_grid(robot, grid(rows=4, cols=5, spacing=s, centre=(0.3, 1.6, 0.0)),
                        fit_model=_untrained) for s in (0.1, 0.05)]
    plotting.plot_grids(results, ["coarse", "fine"], tmp_path / "g.png")
    (fig,) = captured
    task_axes = [ax for ax in fig.axes if ax.get_xlabel() == "x (m)"]
    latent_axes = [ax for ax in fig.axes if "latent" in ax.get_xlabel()]
    assert len(task_axes) == len(latent_axes) == 2
    for ax, result in zip(task_axes, results):
        # The drawn grid points are this column's own data set (x, y of its plane).
        drawn = torch.cat([torch.as_tensor(line.get_xydata()) for line in ax.lines[:9]])
        expected = result.dataset.x[:, :2]
        assert torch.cdist(drawn, expected).min(dim=1).values.max() < 1e-6  # spacing 5e-2
        assert f"{result.dataset.spacing:g} m apart" in ax.get_title()
    for ax in latent_axes:
        assert ax.get_aspect() == 1.0


def test_loss_curve_labels_runs_and_refuses_non_finite(captured, tmp_path):
    plotting.plot_loss_curve({"pca": [3.0, 2.0, 1.5], "laplacian": [4.0, 1.0]},
                             tmp_path / "l.png")
    (fig,) = captured
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"  # all positive
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["pca", "laplacian"]
    assert ax.get_xlabel() == "optimizer step" and "nats" in ax.get_ylabel()
    plotting.plot_loss_curve([-3.0, -5.0], tmp_path / "m.png")
    assert captured[1].axes[0].get_yscale() == "linear"
    with pytest.raises(ValueError, match="'b' has a non-finite loss at step 1"):
        plotting.plot_loss_curve({"a": [1.0], "b": [2.0, float("nan")]}, tmp_path / "n.png")


@pytest.mark.parametrize("suffix, magic", [(".pdf", b"%PDF"), (".svg", b"<?xml"),
                                           (".png", b"\x89PNG")])
def test_vector_output_when_the_suffix_asks(suffix, magic, tmp_path):
    path = plotting.plot_loss_curve([3.0, 2.0], tmp_path / f"loss{suffix}")
    assert path.read_bytes()[: len(magic)] == magic


def test_loss_curves_from_logger_rows_one_line_per_fit(captured, tmp_path):
    rows = [{"fit": 1, "step": 0, "train/nll": 5.0}, {"fit": 1, "step": 20, "train/nll": 2.0},
            {"fit": 2, "step": 0, "train/nll": 9.0}, {"fit": 2, "step": 20, "other": 1.0},
            {"fit": 2, "step": 40, "train/nll": 3.0}]
    plotting.plot_loss_curves(rows, tmp_path / "l.png")
    (ax,) = captured[0].axes
    lines = {line.get_label(): line.get_xydata().tolist() for line in ax.lines}
    assert lines == {"fit 1": [[0, 5], [20, 2]], "fit 2": [[0, 9], [40, 3]]}
    assert ax.get_ylabel() == "train/nll (nats)"
