"""Figures like the paper's: latent grids with confidence shading (Fig. 2) and latent /
task-space trajectories (Figs. 3-5: data dots, fitted bold, modulated thin, interpolated
dashed). Every function writes one figure, in the format its path's suffix names
(``.png``, ``.pdf``, ``.svg``). Figures are built without pyplot, so Matplotlib's backend
(a user's interactive one included) is left alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure
import torch

from motionlatent._io import save_figure
from motionlatent.gplvm import GPLVM
from motionlatent.pipeline import GridResult, PipelineResult

__all__ = ["plot_grids", "plot_loss_curves", "plot_trajectories"]


def _plane_axes(reference: torch.Tensor) -> list[int]:
    """The two coordinate axes (0 = x, 1 = y, 2 = z) along which ``reference (..., 3)`` varies
    most, in increasing order: the task plane of the paper's data sets."""
    variance = reference.reshape(-1, 3).var(dim=0)
    return sorted(variance.argsort(descending=True)[:2].tolist())


def _label_axes(ax: Axes, axes: list[int]) -> None:
    ax.set_xlabel(f"{'xyz'[axes[0]]} (m)")
    ax.set_ylabel(f"{'xyz'[axes[1]]} (m)")


def _shade_confidence(ax: Axes, model: GPLVM, Z: torch.Tensor, resolution: int = 80) -> None:
    lo, hi = Z.min(dim=0).values, Z.max(dim=0).values
    pad = 0.15 * (hi - lo)
    u = torch.linspace(float(lo[0] - pad[0]), float(hi[0] + pad[0]), resolution, dtype=Z.dtype)
    v = torch.linspace(float(lo[1] - pad[1]), float(hi[1] + pad[1]), resolution, dtype=Z.dtype)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    with torch.no_grad():
        conf = model.confidence(torch.stack([uu.reshape(-1), vv.reshape(-1)], dim=-1))
    ax.imshow(conf.reshape(resolution, resolution).numpy(), origin="lower", cmap="gray",
              extent=(float(u[0]), float(u[-1]), float(v[0]), float(v[-1])), aspect="auto")


def _draw_grid(ax: Axes, points: torch.Tensor, shape: tuple[int, int], **style) -> None:
    grid = points.reshape(*shape, 2).numpy()
    for row in grid:
        ax.plot(row[:, 0], row[:, 1], **style)
    for col in grid.transpose(1, 0, 2):
        ax.plot(col[:, 0], col[:, 1], **style)


def plot_grids(results: Sequence[GridResult], titles: Sequence[str], path: str | Path) -> Path:
    """Task grid of the first result plus every result's latent grid (Fig. 2)."""
    fig = Figure(figsize=(4 * (len(results) + 1), 4))
    axes = fig.subplots(1, len(results) + 1)
    first = results[0]
    plane = _plane_axes(first.dataset.x)
    _draw_grid(axes[0], first.dataset.x[:, plane], first.dataset.shape, color="k", lw=0.8)
    _label_axes(axes[0], plane)
    axes[0].set_title(f"task space ({first.dataset.spacing:g} m grid)")
    axes[0].set_aspect("equal")
    for ax, result, title in zip(axes[1:], results, titles):
        _shade_confidence(ax, result.model, result.Z)
        _draw_grid(ax, result.Z, result.dataset.shape, color="tab:red", lw=0.8)
        topo = result.topology
        ax.set_title(f"{title}\nfold-free {topo['fold_free']:.2f}, distance rank corr. "
                     f"{topo['distance_rank_correlation']:.3f}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_trajectories(result: PipelineResult, path: str | Path) -> Path:
    """Latent and task-space trajectories of one pipeline run (Figs. 3-5).

    Data as dots (the held-out movement in orange), the fitted CP bold, modulated CPs thin,
    the interpolated movement dashed.
    """
    fig = Figure(figsize=(11, 5))
    ax_z, ax_x = fig.subplots(1, 2)
    _shade_confidence(ax_z, result.model, torch.cat([result.Z[m] for m in result.train]))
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
            colour = "tab:orange" if m == result.held_out else "tab:blue"
            ax.plot(movement[:, 0], movement[:, 1], ".", ms=2, color=colour)
        ax.plot(fitted[:, 0], fitted[:, 1], "-", lw=2.5, color="k", label="fitted")
        for k, traj in enumerate(modulated):
            ax.plot(traj[:, 0], traj[:, 1], "-", lw=0.8, color="tab:green",
                    label="modulated" if k == 0 else None)
        ax.plot(interpolated[:, 0], interpolated[:, 1], "--", lw=1.5, color="tab:red",
                label="interpolated")
    ax_z.set_title(f"{result.name}: latent space (dots: data; orange: held out)")
    ax_x.set_title("task space")
    _label_axes(ax_x, axes)
    ax_x.set_aspect("equal")
    ax_x.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_loss_curves(rows: Sequence[dict[str, float]], path: str | Path,
                     metric: str = "train/nll") -> Path:
    """The loss of every fit against its step (``Logger.rows``: ``fit``, ``step``, metrics).

    One line per fit (a run may fit several models), labelled by its number.
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    fits = sorted({int(row.get("fit", 1)) for row in rows})
    for fit in fits:
        points = [(row["step"], row[metric]) for row in rows
                  if int(row.get("fit", 1)) == fit and metric in row]
        if points:
            steps, values = zip(*points)
            ax.plot(steps, values, lw=1.2, label=f"fit {fit}")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel(f"{metric} (nats)")
    ax.set_title("loss curves")
    if fits:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
