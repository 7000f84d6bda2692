"""Figures like the paper's: latent grids with confidence shading (Fig. 2), latent, task and
joint-space trajectories (Figs. 3-5: data dots, fitted bold, modulated thin, interpolated
dashed) and training loss curves. Every function writes one figure in the format its
path's suffix names (``.png``, ``.pdf``, ``.svg``: vector output) through
:func:`motionlatent._io.save_figure`. Figures are built without pyplot, so Matplotlib's
backend (a user's interactive one included) is left alone.

Conventions shared by all figures: latent panels have equal aspect (a latent distance reads
the same along both axes), axes labelled with units (latents are dimensionless), the
GPLVM's confidence shading has a colorbar, legends sit outside the data (below the
panels), and roles differ in line style and marker as well as colour, so a grayscale print
keeps them apart; CP trajectories mark their start (circle) and end (square).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import torch
from matplotlib.axes import Axes
from matplotlib.colors import LinearSegmentedColormap, PowerNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from motionlatent._io import save_figure
from motionlatent.gplvm import GPLVM
from motionlatent.pipeline import GridResult, PipelineResult

__all__ = ["ROLE_STYLES", "plot_grids", "plot_loss_curve", "plot_loss_curves",
           "plot_trajectories", "shade_confidence"]

#: Line styles of the roles: colour, width, dash and marker all differ (grayscale-safe).
ROLE_STYLES = {
    "data": dict(ls="none", marker=".", ms=2.5, color="0.2"),
    "held out": dict(ls="none", marker="x", ms=3, mew=0.8, color="#d95f02"),
    "fitted": dict(ls="-", lw=2.8, color="black"),
    "modulated": dict(ls="-", lw=1.0, color="#1b9e77"),
    "interpolated": dict(ls="--", lw=1.6, color="#e7298a"),
}
_START = dict(marker="o", ms=5, mfc="white", mew=1.2, ls="none")
_END = dict(marker="s", ms=4.5, mew=1.0, ls="none")
#: Shading: white where the GPLVM is unsure (most of the plane for short length scales),
#: grey where it is confident, so the data and the CPs drawn on top stay visible and a print
#: is not a black square. A square-root scale keeps the falloff visible (the colorbar shows
#: true values).
_SHADING = LinearSegmentedColormap.from_list("confidence", ["white", "0.58"])
_GAMMA = 0.5


def _plane_axes(reference: torch.Tensor) -> list[int]:
    """The two coordinate axes (0 = x, 1 = y, 2 = z) along which ``reference (..., 3)`` varies
    most, in increasing order: the task plane of the paper's data sets."""
    variance = reference.reshape(-1, 3).var(dim=0)
    return sorted(variance.argsort(descending=True)[:2].tolist())


def _label_axes(ax: Axes, axes: list[int]) -> None:
    ax.set_xlabel(f"{'xyz'[axes[0]]} (m)")
    ax.set_ylabel(f"{'xyz'[axes[1]]} (m)")


def _label_latent(ax: Axes) -> None:
    ax.set_xlabel("latent $z_1$ (dimensionless)")
    ax.set_ylabel("latent $z_2$")
    ax.set_aspect("equal", adjustable="box")


def shade_confidence(ax: Axes, model: GPLVM, Z: torch.Tensor, resolution: int = 100,
                     colorbar: bool = True, pad: float = 0.12):
    """Shade ``ax`` with the GPLVM's confidence (``model.confidence``: 1 at the data, 0
    where the prediction falls back to the prior) over the square around latents ``Z``.

    The square (equal extent in both latent axes) keeps the latent geometry undistorted.
    Returns the image; with ``colorbar`` a bar labelled "GPLVM confidence" is added.
    """
    lo, hi = Z.min(dim=0).values, Z.max(dim=0).values
    centre, half = (lo + hi) / 2, float((hi - lo).max()) * (0.5 + pad)
    u = torch.linspace(float(centre[0]) - half, float(centre[0]) + half, resolution,
                       dtype=Z.dtype)
    v = torch.linspace(float(centre[1]) - half, float(centre[1]) + half, resolution,
                       dtype=Z.dtype)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    with torch.no_grad():
        conf = model.confidence(torch.stack([uu.reshape(-1), vv.reshape(-1)], dim=-1))
    image = ax.imshow(conf.reshape(resolution, resolution).clamp(0, 1).numpy(), origin="lower",
                      cmap=_SHADING, norm=PowerNorm(_GAMMA, vmin=0.0, vmax=1.0),
                      extent=(float(u[0]), float(u[-1]), float(v[0]), float(v[-1])),
                      interpolation="bilinear")
    if colorbar:
        bar = ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.03)
        bar.set_label("GPLVM confidence")
    return image


def _draw_grid(ax: Axes, points: torch.Tensor, shape: tuple[int, int], **style) -> None:
    """Grid lines through ``points (rows * cols, 2)``; the first row and column are drawn
    bold and dashed and the first point is circled, so the orientation of a task grid and
    of its latent image can be matched."""
    grid = points.reshape(*shape, 2).numpy()
    for row in grid:
        ax.plot(row[:, 0], row[:, 1], **style)
    for col in grid.transpose(1, 0, 2):
        ax.plot(col[:, 0], col[:, 1], **style)
    ax.plot(grid[0, :, 0], grid[0, :, 1], "-", lw=2.2, color="#d95f02")
    ax.plot(grid[:, 0, 0], grid[:, 0, 1], "--", lw=2.2, color="#1b9e77")
    ax.plot(grid[0, 0, 0], grid[0, 0, 1], color="black", **_START)


def plot_grids(results: Sequence[GridResult], titles: Sequence[str], path: str | Path) -> Path:
    """Fig. 2: per result, its own task-space grid (top) above its latent grid (bottom).

    Each column shows one latent space beside the grid it was learnt from, so a PUMA latent
    grid sits under the PUMA's task grid, not the planar arm's.
    """
    n = len(results)
    fig = Figure(figsize=(4.2 * n, 8.2))
    axes = fig.subplots(2, n, squeeze=False)
    grid_style = dict(color="#377eb8", lw=0.7)
    for k, (result, title) in enumerate(zip(results, titles)):
        task, latent = axes[0][k], axes[1][k]
        plane = _plane_axes(result.dataset.x)
        _draw_grid(task, result.dataset.x[:, plane], result.dataset.shape, **grid_style)
        _label_axes(task, plane)
        task.set_aspect("equal", adjustable="datalim")
        rows, cols = result.dataset.shape
        task.set_title(f"({chr(97 + k)}) {title}: task grid\n{rows} x {cols} points, "
                       f"{result.dataset.spacing:g} m apart", fontsize=9)
        shade_confidence(latent, result.model, result.Z)
        _draw_grid(latent, result.Z, result.dataset.shape, color="#e41a1c", lw=0.7)
        _label_latent(latent)
        topo = result.topology
        latent.set_title(f"GPLVM latent grid\nfold-free {topo['fold_free']:.2f}, distance "
                         f"rank corr. {topo['distance_rank_correlation']:.2f}", fontsize=9)
    handles = [Line2D([], [], **grid_style, label="grid lines"),
               Line2D([], [], lw=2.2, color="#d95f02", label="first row"),
               Line2D([], [], lw=2.2, ls="--", color="#1b9e77", label="first column"),
               Line2D([], [], color="black", **_START, label="first point")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_figure(fig, path, dpi=110)


def _trajectory(ax: Axes, xy: torch.Tensor, role: str, marks: bool = True) -> None:
    style = ROLE_STYLES[role]
    ax.plot(xy[:, 0], xy[:, 1], **style)
    if marks:
        ax.plot(xy[0, 0], xy[0, 1], color=style["color"], **_START)
        ax.plot(xy[-1, 0], xy[-1, 1], color=style["color"], **_END)


def plot_trajectories(result: PipelineResult, path: str | Path,
                      labels: Sequence[str] | None = None, title: str | None = None,
                      joint_label: str = "joint angle (rad)") -> Path:
    """Figs. 3-5: one run's movements in latent, task and joint space.

    Left, the latent space with the GPLVM's confidence; middle, the task space (the plane of
    largest spread); right, the joint angles over time of the fitted CP and of its
    demonstration. Data as grey dots (the held-out movement as crosses), the fitted CP
    bold, modulated CPs thin, the interpolated movement dashed; starts circled, ends
    squared. ``labels`` names the movements (e.g. punch heights), written beside each
    movement's start; ``joint_label`` is the joint panel's axis label (units).
    """
    fig = Figure(figsize=(15, 5.2))
    ax_z, ax_x, ax_q = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.15, 1, 1.1]})
    shade_confidence(ax_z, result.model, torch.cat([result.Z[m] for m in result.train]))
    axes = _plane_axes(torch.cat(result.x))

    def plane(x: torch.Tensor) -> torch.Tensor:
        return x[..., axes]

    spaces = (
        (ax_z, result.Z, result.Z_fitted, result.Z_modulated, result.Z_interpolated),
        (ax_x, [plane(x) for x in result.x], plane(result.x_fitted),
         [plane(x) for x in result.x_modulated], plane(result.x_interpolated)),
    )
    for ax, data, fitted, modulated, interpolated in spaces:
        for m, movement in enumerate(data):
            _trajectory(ax, movement, "held out" if m == result.held_out else "data",
                        marks=False)
            if labels is not None:
                ax.annotate(labels[m], (float(movement[0, 0]), float(movement[0, 1])),
                            textcoords="offset points", xytext=(4, 4), fontsize=8,
                            color="0.1", bbox=dict(boxstyle="round,pad=0.15", fc="white",
                                                   ec="none", alpha=0.7))
        for traj in modulated:
            _trajectory(ax, traj, "modulated")
        _trajectory(ax, interpolated, "interpolated")
        _trajectory(ax, fitted, "fitted")
    _label_latent(ax_z)
    ax_z.set_title("latent space", fontsize=10)
    ax_x.set_title("task space", fontsize=10)
    _label_axes(ax_x, axes)
    ax_x.set_aspect("equal", adjustable="datalim")

    # Joint space: the fitted CP against its demonstration, one colour per joint.
    q_data, q_fit = result.q[result.representative], result.q_fitted
    joint_colours = matplotlib.colormaps["tab10"].colors
    shown = range(min(q_fit.shape[-1], 10))
    for j in shown:
        colour = joint_colours[j % 10]
        ax_q.plot(q_data[:, j], ".", ms=2.5, color=colour)
        ax_q.plot(q_fit[:, j], "-", lw=1.6, color=colour, label=f"joint {j + 1}")
    ax_q.set_xlabel("sample")
    ax_q.set_ylabel(joint_label)
    name = labels[result.representative] if labels is not None else (
        f"movement {result.representative}")
    ax_q.set_title(f"joint space: fitted CP (lines) vs {name} (dots)"
                   + ("" if q_fit.shape[-1] <= 10 else f", first 10 of {q_fit.shape[-1]}"),
                   fontsize=10)
    ax_q.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)

    handles = [Line2D([], [], **ROLE_STYLES["data"], label="data"),
               Line2D([], [], **ROLE_STYLES["fitted"], label="fitted CP"),
               Line2D([], [], **ROLE_STYLES["modulated"], label="modulated CPs"),
               Line2D([], [], **ROLE_STYLES["interpolated"], label="interpolated"),
               Line2D([], [], color="0.2", **_START, label="start"),
               Line2D([], [], color="0.2", **_END, label="end")]
    if result.held_out is not None:
        handles.insert(1, Line2D([], [], **ROLE_STYLES["held out"],
                                 label="held out (not trained on)"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False, markerscale=1.5)
    fig.suptitle(title or result.name, fontsize=11)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save_figure(fig, path, dpi=110)


def plot_loss_curve(losses: Sequence[float] | Mapping[str, Sequence[float]],
                    path: str | Path, *, xlabel: str = "optimizer step",
                    ylabel: str = "negative log-likelihood (nats)",
                    title: str = "training loss") -> Path:
    """The training loss per step, one line per named run (e.g. the punch variants).

    Args:
        losses: the values (one per step), or ``{name: values}``.
        path: the figure (suffix picks the format).
        xlabel, ylabel, title: the labels; the defaults suit GPLVM fits.

    Raises:
        ValueError: no values, or a non-finite one (named with its run and step).
    """
    curves = dict(losses) if isinstance(losses, Mapping) else {"": losses}
    return _loss_figure({name: (list(range(len(values))), [float(x) for x in values])
                         for name, values in curves.items()}, path, xlabel, ylabel, title)


def plot_loss_curves(rows: Sequence[Mapping[str, float]], path: str | Path,
                     metric: str = "train/nll") -> Path:
    """:func:`plot_loss_curve` of a logger's rows (``Logger.rows``: ``step``, metrics and,
    when a run fits several models, ``fit``): one line per fit against its logged step."""
    fits: dict[int, tuple[list[float], list[float]]] = {}
    for row in rows:
        if metric in row:
            steps, values = fits.setdefault(int(row.get("fit", 1)), ([], []))
            steps.append(float(row["step"]))
            values.append(float(row[metric]))
    curves = {(f"fit {k}" if len(fits) > 1 else ""): v for k, v in sorted(fits.items())}
    return _loss_figure(curves, path, "optimizer step", f"{metric} (nats)", "training loss")


def _loss_figure(curves: dict[str, tuple[list[float], list[float]]], path: str | Path,
                 xlabel: str, ylabel: str, title: str) -> Path:
    if not curves or not any(values for _, values in curves.values()):
        raise ValueError("plot_loss_curve: no loss values")
    for name, (_, values) in curves.items():
        bad = [i for i, x in enumerate(values) if x != x or x in (float("inf"), float("-inf"))]
        if bad:
            raise ValueError(f"plot_loss_curve: run {name or '<unnamed>'!r} has a non-finite "
                             f"loss at step {bad[0]}")
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    styles = ("-", "--", "-.", ":")
    for k, (name, (steps, values)) in enumerate(curves.items()):
        ax.plot(steps, values, styles[k % 4], lw=1.4, label=name or None,
                color=matplotlib.colormaps["tab10"].colors[k % 10])
    # A log scale where every loss is positive; a GPLVM's NLL is often negative, and a log
    # of "loss - min + 1" would hide its units, so that stays linear.
    ax.set_yscale("log" if all(x > 0 for _, v in curves.values() for x in v) else "linear")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if any(curves):
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
