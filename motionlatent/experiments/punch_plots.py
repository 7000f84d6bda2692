"""Figures of the punch experiment (the paper's Fig. 5 and more), one PNG per function.

``plot_punches`` writes all of them into a directory: ``trajectories.png`` (the main
variant's latent space with the punches and the CP trajectories, and the hand's paths in
their principal plane, via ``motionlatent.plotting.plot_trajectories``), ``hand_paths.png``
(the right hand in 3-D, captured vs generated) and ``latent_topology.png`` (every variant's
latent punches with its topology figures).
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from motionlatent._io import save_figure
from motionlatent.experiments.punch import PunchResult
from motionlatent.plotting import plot_trajectories

__all__ = ["plot_hand_paths", "plot_latent_topology", "plot_punches"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def plot_hand_paths(result: PunchResult, path: str | Path) -> Path:
    """The right hand's path in 3-D (metres, world axes): captured punches as dots, the
    fitted CP bold, the modulated ones thin in the target's colour, the interpolated dashed."""
    run = result.pipeline
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for m, (label, x) in enumerate(zip(result.labels, result.x)):
        ax.plot(x[:, 0], x[:, 2], x[:, 1], ".", ms=2, color=_COLOURS[m],
                label=f"{label} (captured)")
    ax.plot(run.x_fitted[:, 0], run.x_fitted[:, 2], run.x_fitted[:, 1], "-", lw=2.5,
            color="k", label=f"fitted ({result.labels[run.representative]})")
    for m, x in zip(run.modulated, run.x_modulated):
        ax.plot(x[:, 0], x[:, 2], x[:, 1], "-", lw=1, color=_COLOURS[m],
                label=f"modulated to {result.labels[m]}")
    first, second = (result.labels[m] for m in run.neighbours)
    x = run.x_interpolated
    ax.plot(x[:, 0], x[:, 2], x[:, 1], "--", lw=1.5, color="tab:red",
            label=f"interpolated {first}-{second}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("height y (m)")
    ax.set_title(f"right hand, {result.main} latent space")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_latent_topology(result: PunchResult, path: str | Path) -> Path:
    """One panel per variant: its latent punches (lines through the frames, start marked)
    titled with ``max_stretch``, ``tears`` and ``order``."""
    names = list(result.runs)
    fig = Figure(figsize=(3.6 * len(names), 3.8))
    axes = fig.subplots(1, len(names), squeeze=False)
    for ax, name in zip(axes[0], names):
        run = result.runs[name]
        for m, label in enumerate(result.labels):
            Z = run.Z[m]
            ax.plot(Z[:, 0], Z[:, 1], ".-", ms=2, lw=0.6, color=_COLOURS[m], label=label)
            ax.plot(Z[0, 0], Z[0, 1], "o", ms=5, color=_COLOURS[m])
        topo = result.topology[name]
        ax.set_title(f"{name}\nstretch {topo['max_stretch']:.1f}, tears {topo['tears']}, "
                     f"order {topo['order']:.2f}", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_punches(result: PunchResult, directory: str | Path) -> list[Path]:
    """Write every punch figure into ``directory``; returns the paths."""
    directory = Path(directory)
    return [
        plot_trajectories(result.pipeline, directory / "trajectories.png"),
        plot_hand_paths(result, directory / "hand_paths.png"),
        plot_latent_topology(result, directory / "latent_topology.png"),
    ]
