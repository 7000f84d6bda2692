"""Animations of a run: the arm or skeleton playing the movements, one panel per role.

:func:`animate_movements` draws, side by side, the demonstrations (the joint data), the
fitted CP, the modulated CPs and the interpolated movement, each posed frame by frame on
the body's stick figure (:mod:`motionlatent.viewer.bodies`) with the tip's trail, in side
view: the body's up axis vertical, horizontal the axis along which the tips move most (a
planar arm in its own plane). Matplotlib
Agg canvas, blitted; a GIF through Pillow (a Matplotlib dependency) always, an MP4 through
ffmpeg where it is on the PATH. Every file goes through :func:`motionlatent._io.atomic_write`.
"""

from __future__ import annotations

import io
import logging
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from motionlatent._io import write_bytes
from motionlatent.pipeline import PipelineResult
from motionlatent.viewer.bodies import Body

__all__ = ["animate_movements", "animate_run", "pipeline_movements"]

log = logging.getLogger(__name__)

#: Distinct in colour and, for grayscale prints, in lightness.
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def pipeline_movements(result: PipelineResult, labels: Sequence[str] | None = None
                       ) -> dict[str, dict[str, torch.Tensor]]:
    """The movements of a pipeline run by role, in the GPLVM's data space.

    Returns:
        ``{"demonstrations": {name: (T, D)}, "fitted": {...}, "modulated": {...},
        "interpolated": {...}}``; names from ``labels`` (one per movement) or the indices.
    """
    name = (lambda m: labels[m]) if labels is not None else (lambda m: f"movement {m}")
    first, second = result.neighbours
    return {
        "demonstrations": {name(m): q for m, q in enumerate(result.q)},
        "fitted": {f"fitted ({name(result.representative)})": result.q_fitted},
        "modulated": {f"to {name(m)}": q for m, q in zip(result.modulated, result.q_modulated)},
        "interpolated": {f"{name(first)} - {name(second)}": result.q_interpolated},
    }


def _view_axes(body: Body, points: torch.Tensor, tips: torch.Tensor) -> list[int]:
    """The two data axes shown (horizontal, vertical): a planar body's own plane; otherwise
    the body's up axis vertical and, horizontal, the other axis along which the tips move
    most (a side view of a person, not a top view)."""
    variance = points.reshape(-1, 3).var(dim=0)
    if float(variance.min()) <= 1e-12 * float(variance.max()):
        return sorted(variance.argsort(descending=True)[:2].tolist())
    up = body.display_axes[2]
    others = [a for a in range(3) if a != up]
    tip_variance = tips.reshape(-1, 3).var(dim=0)
    return [max(others, key=lambda a: float(tip_variance[a])), up]


def animate_movements(body: Body, movements: Mapping[str, Mapping[str, torch.Tensor]],
                      path: str | Path, *, fps: float = 20.0, max_frames: int = 60,
                      title: str | None = None, mp4: bool = True, dpi: int = 72) -> list[Path]:
    """Write a GIF (and an MP4 where ffmpeg exists) of ``movements`` played by ``body``.

    Args:
        body: maps data ``(T, D)`` to stick-figure points (metres).
        movements: ``{panel title: {movement name: (T, D) data}}``, one panel per entry;
            movements of different lengths hold their last frame.
        path: the GIF's path (``.gif``); the MP4 goes beside it with suffix ``.mp4``.
        fps: frames per second of the files.
        max_frames: longer movements are subsampled evenly to this many frames (keeps the
            files small and the run cheap).
        title: figure title.
        mp4: also write the MP4 if Matplotlib finds ffmpeg.
        dpi: raster resolution.

    Returns:
        The written paths (GIF first).

    Raises:
        ValueError: ``path`` is not a ``.gif`` or ``movements`` is empty.
    """
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"animation path {path} must end in .gif (the MP4 goes beside it)")
    panels = {k: v for k, v in movements.items() if v}
    if not panels:
        raise ValueError("nothing to animate: every panel of movements is empty")
    with torch.no_grad():
        points = {k: {n: body.points(y) for n, y in v.items()} for k, v in panels.items()}
    every = torch.cat([p.reshape(-1, p.shape[-2], 3)[:, body.tip] for v in points.values()
                       for p in v.values()])
    allpts = torch.cat([p.reshape(-1, 3) for v in points.values() for p in v.values()])
    axes_xy = _view_axes(body, allpts, every)
    length = max(p.shape[0] for v in points.values() for p in v.values())
    frames = torch.linspace(0, length - 1, min(length, max_frames)).round().long().tolist()
    lo, hi = allpts.min(dim=0).values, allpts.max(dim=0).values
    centre, half = (lo + hi) / 2, float((hi - lo)[axes_xy].max()) * 0.55 + 1e-9

    # An Agg canvas of its own (no pyplot): the user's Matplotlib backend is left alone.
    fig = Figure(figsize=(3.2 * len(panels), 3.6), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    axs = fig.subplots(1, len(panels), squeeze=False)
    artists = []
    for ax, (panel, bodies) in zip(axs[0], points.items()):
        for k, (name, p) in enumerate(bodies.items()):
            colour = _COLOURS[k % len(_COLOURS)]
            tip = p[:, body.tip][:, axes_xy]
            ax.plot(tip[:, 0], tip[:, 1], ":", lw=0.8, color=colour)
            (arm,) = ax.plot([], [], "-o", lw=2, ms=3, color=colour, label=name)
            (trail,) = ax.plot([], [], "-", lw=1.2, color=colour)
            artists.append((arm, trail, p, tip))
        ax.set_xlim(float(centre[axes_xy[0]]) - half, float(centre[axes_xy[0]]) + half)
        ax.set_ylim(float(centre[axes_xy[1]]) - half, float(centre[axes_xy[1]]) + half)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{'xyz'[axes_xy[0]]} (m)")
        ax.set_ylabel(f"{'xyz'[axes_xy[1]]} (m)")
        ax.set_title(panel, fontsize=10)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2,
                  frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    segments = body.segments

    def draw(frame: int) -> None:
        for arm, trail, p, tip in artists:
            t = min(frame, p.shape[0] - 1)
            xs, ys = [], []
            for a, b in segments:
                xs += [float(p[t, a, axes_xy[0]]), float(p[t, b, axes_xy[0]]), float("nan")]
                ys += [float(p[t, a, axes_xy[1]]), float(p[t, b, axes_xy[1]]), float("nan")]
            arm.set_data(xs, ys)
            trail.set_data(tip[: t + 1, 0], tip[: t + 1, 1])

    # Blitting: the axes, ticks and dotted paths are rendered once; each frame restores that
    # background and draws only the moving artists (a full redraw per frame, as
    # matplotlib.animation's writers do, costs 10x more: mostly tick labels).
    for arm, trail, _, _ in artists:
        arm.set_animated(True)
        trail.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for frame in frames:
        draw(frame)
        canvas.restore_region(background)
        for arm, trail, _, _ in artists:
            arm.axes.draw_artist(trail)
            arm.axes.draw_artist(arm)
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    written = [_write_gif(images, path, fps)]
    if mp4 and shutil.which("ffmpeg"):
        written.append(_write_mp4(images, path.with_suffix(".mp4"), fps))
    log.info("animation of %d frames: %s", len(frames), ", ".join(map(str, written)))
    return written


def _write_gif(images: list[np.ndarray], path: Path, fps: float) -> Path:
    # One palette for all frames (from the last, which shows every trail): mapping to a
    # fixed palette is several times faster than an adaptive palette per frame.
    palette = Image.fromarray(images[-1]).quantize(colors=64, dither=Image.Dither.NONE)
    frames = [Image.fromarray(image).quantize(palette=palette, dither=Image.Dither.NONE)
              for image in images]
    buffer = io.BytesIO()
    frames[0].save(buffer, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                   duration=int(round(1000 / fps)))
    return write_bytes(path, buffer.getvalue())


def _write_mp4(images: list[np.ndarray], path: Path, fps: float) -> Path:
    # H.264 wants even sizes; pad by one pixel where needed.
    height, width = images[0].shape[:2]
    pad = ((0, height % 2), (0, width % 2), (0, 0))
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder) / "animation.mp4"
        command = ["ffmpeg", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
                   "-s", f"{width + width % 2}x{height + height % 2}", "-r", f"{fps:g}",
                   "-i", "-", "-pix_fmt", "yuv420p", "-vcodec", "libx264", str(tmp)]
        data = b"".join(np.pad(image, pad, mode="edge").tobytes() for image in images)
        subprocess.run(command, input=data, check=True, capture_output=True)
        return write_bytes(path, tmp.read_bytes())


def animate_run(body: Body, result: PipelineResult, path: str | Path,
                labels: Sequence[str] | None = None, **options) -> list[Path]:
    """:func:`animate_movements` of a pipeline run's movements (:func:`pipeline_movements`)."""
    return animate_movements(body, pipeline_movements(result, labels), path,
                             title=options.pop("title", result.name), **options)
