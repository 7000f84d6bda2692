"""Every writer of the library as a case ``prepare(variant) -> write(path)``, for the fault
tests.

``variant`` 0 and 1 give different contents, so a test can write an "old" file, then try
to replace it under a fault and check that the old bytes survive. Imported by
``tests/test_writer_faults.py``; heavy modules are imported inside the cases only.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Writes one file at the path it is given.
Writer = Callable[[Path], Any]


def _bytes(variant: int) -> Writer:
    from motionlatent._io import write_bytes

    data = bytes([65 + variant]) * 20_000
    return lambda path: write_bytes(path, data)


def _text(variant: int) -> Writer:
    from motionlatent._io import write_text

    text = f"variant {variant}: é\n" * 2_000
    return lambda path: write_text(path, text)


def _json(variant: int) -> Writer:
    from motionlatent._io import write_json

    data = {"variant": variant, "values": list(range(3_000))}
    return lambda path: write_json(path, data)


def _torch(variant: int) -> Writer:
    import torch

    from motionlatent._io import save_torch

    data = {"variant": torch.full((5_000,), float(variant))}
    return lambda path: save_torch(data, path)


def _figure(variant: int) -> Writer:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from motionlatent._io import save_figure

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, variant, 1], label="line")
    ax.set(xlabel="t (s)", ylabel="z (m)")
    ax.legend()
    return lambda path: save_figure(fig, path, dpi=60)


def small_bvh(variant: int = 0, frames: int = 200):
    """A two-joint BVH whose motion depends on ``variant``."""
    import numpy as np

    from motionlatent.data.bvh import BVH, BVHJoint

    joints = (
        BVHJoint("Hips", -1, np.zeros(3), ("Xposition", "Yposition", "Zposition",
                                           "Zrotation", "Yrotation", "Xrotation")),
        BVHJoint("Arm", 0, np.array([0.0, 10.0, 0.0]), ("Zrotation", "Xrotation", "Yrotation"),
                 end_site=np.array([0.0, 5.0, 0.0])),
    )
    t = np.linspace(0.0, 1.0, frames)[:, None]
    motion = np.hstack([t * (1 + variant)] * 9) * 0.1
    return BVH(joints, motion, 1 / 60)


def _bvh(variant: int) -> Writer:
    from motionlatent.data.bvh import write_bvh

    bvh = small_bvh(variant)
    return lambda path: write_bvh(bvh, path)


def _model(variant: int):
    import torch

    from motionlatent.gplvm import GPLVM

    t = torch.linspace(0.0, 3.0, 40, dtype=torch.float64)
    Y = torch.stack([t.sin(), (2 * t).cos(), 0.3 * t + variant], dim=1)
    return GPLVM(Y, 2)


def _export(variant: int) -> Writer:
    from motionlatent.export import export_latent_space

    model = _model(variant)
    return lambda path: export_latent_space(model, path, metadata={"variant": variant})


def _checkpoint(variant: int) -> Writer:
    from motionlatent.training import GPLVMLitModule, Trainer

    trainer = Trainer(max_steps=1 + variant, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(_model(variant)))
    return trainer.save_checkpoint


def _generated(variant: int) -> Writer:
    """``GeneratedMovement.write``: three CSVs (latent, joint, task); the case's file is the
    first one written, so a fault strikes before the others are touched."""
    import torch

    from motionlatent.export import TaskSpace
    from motionlatent.generation import GeneratedMovement
    from motionlatent.kinematics import Robot

    robot = Robot.load("planar3")
    t = torch.linspace(0.0, 1.0, 300, dtype=torch.float64)[:, None]
    q = torch.cat([t, -t, 0.5 * t], dim=1) * (1 + variant)
    movement = GeneratedMovement(Z=torch.cat([t, t.square()], dim=1), Y=q, q=q,
                                 x=robot.fk(q), dt=0.01,
                                 task_space=TaskSpace(robot))
    suffix = "_latent.csv"
    return lambda path: movement.write(path.parent, path.name[:-len(suffix)])


def _loss_curve(variant: int) -> Writer:
    from motionlatent.plotting import plot_loss_curves

    rows = [{"step": step, "train/nll": 10.0 / (step + 1 + variant)} for step in range(50)]
    return lambda path: plot_loss_curves(rows, path)


def _logger(kind: str) -> Callable[[int], Writer]:
    def prepare(variant: int) -> Writer:
        from motionlatent.training import loggers

        rows = [({"train/nll": 1.0 / (step + 1), "variant": variant}, step)
                for step in range(200 + variant)]

        def write(path: Path) -> None:
            logger = getattr(loggers, kind)(path.parent, path.name)
            for metrics, step in rows:
                logger.log_metrics(metrics, step)
            logger.save()

        return write

    return prepare


#: name -> (file name, prepare). ``prepare(variant)`` does all the computing and returns
#: ``write(path)``, which only writes (a forked child must not start thread pools). Every
#: file the library writes goes through one of these (``test_no_write_bypasses_the_atomic
#: _writer`` checks the rest of the source).
WRITERS: dict[str, tuple[str, Callable[[int], Writer]]] = {
    "write_bytes": ("data.bin", _bytes),
    "write_text": ("notes.md", _text),
    "write_json": ("metrics.json", _json),
    "save_torch": ("state.pt", _torch),
    "save_figure": ("plot.png", _figure),
    "write_bvh": ("punch.bvh", _bvh),
    "export_latent_space": ("latent_space.pt", _export),
    "Trainer.save_checkpoint": ("last.ckpt", _checkpoint),
    "CSVLogger.save": ("metrics.csv", _logger("CSVLogger")),
    "JSONLogger.save": ("log.json", _logger("JSONLogger")),
    "GeneratedMovement.write": ("generated_latent.csv", _generated),
    "plot_loss_curves": ("loss.png", _loss_curve),
}


class HandleProxy:
    """A file handle that forwards everything to ``handle``; subclasses replace ``write``."""

    def __init__(self, handle) -> None:
        self._handle = handle

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)


def _pause_mid_write(signal_fd: int) -> None:
    """Make the next file write stop half-way through its first chunk and wait forever.

    Used by the kill test's forked child: once half the bytes are in the temporary file it
    writes ``paused`` to ``signal_fd`` and sleeps until the parent kills it with SIGKILL.
    """
    import os
    import time

    real_fdopen = os.fdopen

    class Pausing(HandleProxy):
        def write(self, data):
            half = max(1, len(data) // 2)
            self._handle.write(bytes(data[:half]))
            self._handle.flush()
            os.fsync(self._handle.fileno())
            os.write(signal_fd, b"paused\n")
            time.sleep(600)
            raise AssertionError("not killed")

    os.fdopen = lambda fd, *args, **kwargs: Pausing(real_fdopen(fd, *args, **kwargs))
