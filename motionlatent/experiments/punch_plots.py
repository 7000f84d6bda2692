"""Figures of the punch experiment (the paper's Fig. 5 and more), one figure per function.

``plot_punches`` writes all of them into a directory: ``trajectories.png`` (the main
variant's latent space with the labelled punches and the CP trajectories, the hand's paths
in their principal plane and the joint space, via
:func:`motionlatent.plotting.plot_trajectories`), ``hand_paths.png`` (the punching hand in
3-D, captured vs generated) and ``latent_topology.png`` (every variant's latent punches
with its topology figures). Styles follow :mod:`motionlatent.plotting`.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from motionlatent._io import save_figure
from motionlatent.experiments.punch import PunchResult
from motionlatent.plotting import ROLE_STYLES, plot_trajectories

__all__ = ["plot_hand_paths", "plot_latent_topology", "plot_punches"]

#: One colour and marker per punch (lowest first): distinct in grayscale by marker.
_PUNCH_STYLES = (dict(color="#1b9e77", marker="v"), dict(color="#d95f02", marker="o"),
                 dict(color="#7570b3", marker="^"), dict(color="#a6761d", marker="s"),
                 dict(color="#66a61e", marker="D"))
_START = dict(marker="o", ms=6, mfc="white", mew=1.3, ls="none")
_END = dict(marker="s", ms=5, mew=1.0, ls="none")


def _hand_name(result: PunchResult) -> str:
    return f"punching hand ({result.punches.hand})"


def plot_hand_paths(result: PunchResult, path: str | Path) -> Path:
    """The punching hand's path in 3-D (metres, world axes, y up): captured punches as
    markers in the punch's colour, the fitted CP bold, the modulated ones thin in their
    target's colour, the interpolated dashed; every CP's start circled, end squared."""
    run = result.pipeline
    fig = Figure(figsize=(8.2, 6))
    ax = fig.add_subplot(projection="3d")

    def line(x, **style) -> None:
        ax.plot(x[:, 0], x[:, 2], x[:, 1], **style)

    def ends(x, colour) -> None:
        ax.plot(x[:1, 0], x[:1, 2], x[:1, 1], color=colour, **_START)
        ax.plot(x[-1:, 0], x[-1:, 2], x[-1:, 1], color=colour, **_END)

    for m, (label, x) in enumerate(zip(result.labels, result.x)):
        style = _PUNCH_STYLES[m % len(_PUNCH_STYLES)]
        line(x[::2], ls="none", ms=3, alpha=0.6, label=f"{label} (captured)", **style)
    line(run.x_fitted, **ROLE_STYLES["fitted"],
         label=f"fitted CP ({result.labels[run.representative]})")
    ends(run.x_fitted, "black")
    for m, x in zip(run.modulated, run.x_modulated):
        colour = _PUNCH_STYLES[m % len(_PUNCH_STYLES)]["color"]
        line(x, ls="-", lw=1.2, color=colour, label=f"modulated to {result.labels[m]}")
        ends(x, colour)
    first, second = (result.labels[m] for m in run.neighbours)
    line(run.x_interpolated, **ROLE_STYLES["interpolated"],
         label=f"interpolated {first}-{second}")
    ends(run.x_interpolated, ROLE_STYLES["interpolated"]["color"])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("height y (m)")
    ax.set_title(f"{_hand_name(result)}, {result.main} latent space", fontsize=10)
    handles, names = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="0.2", **_START), Line2D([], [], color="0.2", **_END)]
    names += ["CP start", "CP end"]
    fig.legend(handles, names, fontsize=8, loc="center right", frameon=False)
    fig.subplots_adjust(left=0.0, right=0.72, bottom=0.02, top=0.95)
    return save_figure(fig, path, dpi=110)


def plot_latent_topology(result: PunchResult, path: str | Path) -> Path:
    """One panel per variant (two rows): its latent punches as lines through the frames,
    start circled, end squared, titled with its :mod:`~motionlatent.evaluation.topology`
    figures ``max_stretch``, ``tears`` and ``order``; the last panel explains the marks."""
    names = list(result.runs)
    cols = 3
    rows = (len(names) + 1 + cols - 1) // cols
    fig = Figure(figsize=(3.4 * cols, 3.3 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    flat = [ax for row in axes for ax in row]
    for ax, name in zip(flat, names):
        run = result.runs[name]
        for m, label in enumerate(result.labels):
            Z = run.Z[m]
            style = _PUNCH_STYLES[m % len(_PUNCH_STYLES)]
            ax.plot(Z[:, 0], Z[:, 1], "-", lw=0.8, color=style["color"])
            ax.plot(Z[::3, 0], Z[::3, 1], ls="none", ms=2.5, **style)
            ax.plot(Z[0, 0], Z[0, 1], color=style["color"], **_START)
            ax.plot(Z[-1, 0], Z[-1, 1], color=style["color"], **_END)
        topo = result.topology[name]
        ax.set_title(f"{name}\nstretch {topo['max_stretch']:.1f}, tears {topo['tears']}, "
                     f"order {topo['order']:.2f}", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("latent $z_1$")
        ax.set_ylabel("latent $z_2$")
        ax.tick_params(labelsize=7)
    key = flat[len(names)]
    key.axis("off")
    handles = [Line2D([], [], lw=0.8, ms=4, **_PUNCH_STYLES[m % len(_PUNCH_STYLES)],
                      label=f"{label} punch") for m, label in enumerate(result.labels)]
    handles += [Line2D([], [], color="0.2", **_START, label="first frame"),
                Line2D([], [], color="0.2", **_END, label="last frame")]
    key.legend(handles=handles, loc="upper left", fontsize=8, frameon=False)
    key.text(0.0, 0.36, "stretch: largest latent step per data\nstep, over its median "
             "(1-3: smooth)\ntears: steps to a frame that is not\namong the nearest "
             "latents (0: one\ncontinuous curve per punch)\norder: |rank correlation| of "
             "the\npunches' latent order with hand\nheight (1: kept)",
             fontsize=7.5, va="top", transform=key.transAxes)
    for ax in flat[len(names) + 1:]:
        ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_punches(result: PunchResult, directory: str | Path,
                 plot_format: str = "png") -> list[Path]:
    """Write every punch figure into ``directory`` as ``plot_format`` files (png, pdf, svg);
    returns the paths."""
    directory = Path(directory)
    return [
        plot_trajectories(result.pipeline, directory / f"trajectories.{plot_format}",
                          labels=result.labels, title=f"punches, {result.main} latent space",
                          joint_label="joint value (rad; root offset m)"),
        plot_hand_paths(result, directory / f"hand_paths.{plot_format}"),
        plot_latent_topology(result, directory / f"latent_topology.{plot_format}"),
    ]
