"""Trainer callbacks with Lightning's hook signatures ``hook(trainer, pl_module, ...)``.

A callback with state implements ``state_dict`` / ``load_state_dict``; the trainer files it
in checkpoints under ``state_key`` (the class name), so a resumed fit continues where the
interrupted one stopped (early-stopping counters, best checkpoint score).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from tqdm.auto import tqdm

from motionlatent._checks import check_positive

if TYPE_CHECKING:
    from motionlatent.training.module import LitModule
    from motionlatent.training.trainer import Trainer

__all__ = ["Callback", "EarlyStopping", "ModelCheckpoint", "ProgressLog", "TQDMProgressBar",
           "Timer", "interactive_output"]

log = logging.getLogger(__name__)


class Callback:
    """Base callback: every hook is a no-op."""

    @property
    def state_key(self) -> str:
        """Key of this callback's state in a checkpoint's ``"callbacks"`` dict."""
        return type(self).__qualname__

    def on_fit_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Called when ``fit`` starts (after a checkpoint was restored)."""

    def on_fit_end(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Called when ``fit`` ends normally."""

    def on_train_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Called before the first step."""

    def on_train_end(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Called after the last step."""

    def on_train_batch_start(
        self, trainer: Trainer, pl_module: LitModule, batch: Any, batch_idx: int
    ) -> None:
        """Called before each optimizer step."""

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Called after each step; ``trainer.callback_metrics`` holds the step's metrics."""

    def on_save_checkpoint(
        self, trainer: Trainer, pl_module: LitModule, checkpoint: dict[str, Any]
    ) -> None:
        """Called before a checkpoint dict is written."""

    def on_load_checkpoint(
        self, trainer: Trainer, pl_module: LitModule, checkpoint: dict[str, Any]
    ) -> None:
        """Called after a checkpoint was restored."""

    def on_exception(
        self, trainer: Trainer, pl_module: LitModule, exception: BaseException
    ) -> None:
        """Called when ``fit`` raises, before the exception propagates."""

    def state_dict(self) -> dict[str, Any]:
        """Plain-data state saved in checkpoints."""
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore the state saved by ``state_dict``."""


class TQDMProgressBar(Callback):
    """A tqdm bar over the steps, showing the monitored loss.

    Args:
        monitor: metric shown in the bar.
        refresh_rate: update the bar every this many steps.
    """

    def __init__(self, monitor: str = "train/nll", refresh_rate: int = 1) -> None:
        self.monitor = monitor
        self.refresh_rate = max(1, int(refresh_rate))
        self._bar: tqdm | None = None

    def on_train_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Open the bar at the current step."""
        self._bar = tqdm(
            total=trainer.max_steps,
            initial=trainer.global_step,
            desc="fit",
            unit="step",
            dynamic_ncols=True,
            leave=False,
        )

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Advance the bar and show the loss."""
        if self._bar is not None and trainer.global_step % self.refresh_rate == 0:
            self._bar.n = trainer.global_step
            value = trainer.callback_metrics.get(self.monitor)
            if value is not None:
                self._bar.set_postfix(
                    {self.monitor.rsplit("/", 1)[-1]: f"{value:.6g}"}, refresh=False
                )
            self._bar.refresh()

    def _close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def on_train_end(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Close the bar."""
        self._close()

    def on_exception(
        self, trainer: Trainer, pl_module: LitModule, exception: BaseException
    ) -> None:
        """Close the bar."""
        self._close()


def interactive_output() -> bool:
    """True in a terminal or a Jupyter kernel, where a tqdm bar renders; False when stderr is
    a file or a pipe (CI logs, batch jobs), where periodic log lines are readable instead."""
    if "ipykernel" in sys.modules:
        return True
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


class ProgressLog(Callback):
    """Periodic log lines (``logging.INFO``) while a fit runs: step, loss, elapsed time.

    The non-interactive counterpart of :class:`TQDMProgressBar`: a line when a fit starts,
    at most one every ``interval`` seconds while it runs, and one when it ends.

    Args:
        monitor: the metric reported.
        interval: seconds between lines.
        name: what the lines call the fit.
    """

    def __init__(self, monitor: str = "train/nll", interval: float = 10.0,
                 name: str = "fit") -> None:
        if not interval > 0:
            raise ValueError(f"interval must be positive seconds, got {interval!r}")
        self.monitor = monitor
        self.interval = float(interval)
        self.name = name
        self._start = self._last = 0.0

    def on_train_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Log the start and reset the clock."""
        self._start = self._last = time.monotonic()
        log.info("%s: started at step %d of at most %d", self.name, trainer.global_step,
                 trainer.max_steps)

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Log a line if ``interval`` seconds passed since the last one."""
        now = time.monotonic()
        if now - self._last >= self.interval:
            self._last = now
            log.info("%s: step %d/%d, %s %.6g, %.0f s", self.name, trainer.global_step,
                     trainer.max_steps, self.monitor.rsplit("/", 1)[-1],
                     trainer.callback_metrics.get(self.monitor, math.nan), now - self._start)

    def on_train_end(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Log the end."""
        log.info("%s: ended at step %d, %s %.6g, %.1f s", self.name, trainer.global_step,
                 self.monitor.rsplit("/", 1)[-1],
                 trainer.callback_metrics.get(self.monitor, math.nan),
                 time.monotonic() - self._start)


class Timer(Callback):
    """Stop the fit once ``duration_s`` seconds of wall time have passed since its training
    started (Lightning's ``Timer``): for a fit of 10^4-10^5 points that should end within a
    budget rather than at a plateau.

    The clock is read at every trainer read-back, so a fit overruns by at most one step (for
    L-BFGS up to ``max_iter`` evaluations) plus the read-back interval. A resumed fit starts a
    fresh budget (the timer keeps no checkpoint state).

    Args:
        duration_s: the budget in seconds, > 0.
        clock: the time source in seconds (``None``: ``time.monotonic``, looked up when
            read; tests pass a fake one).

    Attributes:
        stopped_step: the step at which the budget ran out, or ``None``.
    """

    def __init__(self, duration_s: float, clock: Any = None) -> None:
        if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)):
            raise ValueError(f"duration_s must be a positive number of seconds, got "
                             f"{duration_s!r}")
        self.duration_s = check_positive(duration_s, "duration_s")
        self._clock = clock
        self.start: float | None = None
        self.stopped_step: int | None = None

    def on_train_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Start the clock."""
        self.start = self._now()
        self.stopped_step = None

    def _now(self) -> float:
        return time.monotonic() if self._clock is None else self._clock()

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Set ``trainer.should_stop`` once the budget is spent."""
        if self.start is not None and self._now() - self.start >= self.duration_s:
            trainer.should_stop = True
            if self.stopped_step is None:
                self.stopped_step = trainer.global_step


class EarlyStopping(Callback):
    """Stop when the monitored loss has stopped improving by a relative amount per step.

    A step improves if ``(previous - value) / max(|previous|, |value|) > min_rel_delta``
    (for ``mode="min"``; an increase never counts as an improvement); after ``patience``
    steps in a row without improvement the trainer stops. The relative test makes the
    criterion independent of the scale of the NLL (which grows with ``N D``). A
    non-finite loss stops at once (``check_finite``). A "step" here is a trainer read-back:
    every step unless the trainer reads back less often (``Trainer.sync_every_n_steps``,
    e.g. every 10 steps for Adam on a GPU), when the values compared lie that far apart.

    Args:
        monitor: metric in ``trainer.callback_metrics`` to watch.
        min_rel_delta: smallest relative improvement that counts (1e-9: an NLL plateau).
        patience: steps without improvement before stopping.
        mode: ``"min"`` or ``"max"``.
        check_finite: stop when the metric becomes NaN/inf.
    """

    def __init__(
        self,
        monitor: str = "train/nll",
        min_rel_delta: float = 1e-9,
        patience: int = 3,
        mode: str = "min",
        check_finite: bool = True,
    ) -> None:
        if mode not in ("min", "max"):
            raise ValueError(f"mode must be 'min' or 'max', got {mode!r}")
        if not min_rel_delta >= 0:
            raise ValueError(f"min_rel_delta must be >= 0, got {min_rel_delta!r}")
        if isinstance(patience, bool) or not isinstance(patience, int) or patience < 1:
            raise ValueError(f"patience must be a positive int, got {patience!r}")
        self.monitor = monitor
        self.min_rel_delta = float(min_rel_delta)
        self.patience = patience
        self.sign = 1.0 if mode == "min" else -1.0
        self.check_finite = check_finite
        self.previous: float | None = None
        self.wait = 0
        self.stopped_step: int | None = None

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Update the counter; set ``trainer.should_stop`` on a plateau or a non-finite loss."""
        if self.monitor not in trainer.callback_metrics:
            raise KeyError(
                f"EarlyStopping monitors {self.monitor!r}, which was not logged; logged: "
                f"{sorted(trainer.callback_metrics)}"
            )
        value = trainer.callback_metrics[self.monitor]
        if not math.isfinite(value):
            if self.check_finite:
                log.warning(
                    "%s is %s at step %d: stopping", self.monitor, value, trainer.global_step
                )
                self._stop(trainer)
            return
        previous, self.previous = self.previous, value
        if previous is None:
            return
        scale = max(abs(previous), abs(value), 1e-300)
        if self.sign * (previous - value) / scale > self.min_rel_delta:
            self.wait = 0
            return
        self.wait += 1
        if self.wait >= self.patience:
            log.info(
                "%s improved by < %.1e (relative) for %d steps: stopping at step %d",
                self.monitor,
                self.min_rel_delta,
                self.patience,
                trainer.global_step,
            )
            self._stop(trainer)

    def _stop(self, trainer: Trainer) -> None:
        trainer.should_stop = True
        self.stopped_step = trainer.global_step

    def state_dict(self) -> dict[str, Any]:
        """Previous value, wait counter and the step it stopped at."""
        return {"previous": self.previous, "wait": self.wait, "stopped_step": self.stopped_step}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore the counters."""
        self.previous = state_dict["previous"]
        self.wait = state_dict["wait"]
        self.stopped_step = state_dict["stopped_step"]


class ModelCheckpoint(Callback):
    """Write resumable checkpoints: ``last.ckpt`` and ``best.ckpt`` (lowest monitored value).

    Checks every ``every_n_steps`` steps (at the trainer's read-backs) and when training
    ends. Files are Lightning-shaped dicts (``Trainer.save_checkpoint``), written
    atomically, and resume with ``Trainer.fit(..., ckpt_path=...)``.

    Args:
        dirpath: directory; ``None`` uses ``<trainer.default_root_dir>/checkpoints``.
        monitor: metric deciding ``best.ckpt`` (``None``: only ``last.ckpt``).
        mode: ``"min"`` or ``"max"``.
        every_n_steps: check cadence (in steps).
        save_last: keep ``last.ckpt`` up to date.
    """

    def __init__(
        self,
        dirpath: str | Path | None = None,
        monitor: str | None = "train/nll",
        mode: str = "min",
        every_n_steps: int = 10,
        save_last: bool = True,
    ) -> None:
        if mode not in ("min", "max"):
            raise ValueError(f"mode must be 'min' or 'max', got {mode!r}")
        if (
            isinstance(every_n_steps, bool)
            or not isinstance(every_n_steps, int)
            or (every_n_steps < 1)
        ):
            raise ValueError(f"every_n_steps must be a positive int, got {every_n_steps!r}")
        self.dirpath = None if dirpath is None else Path(dirpath)
        self.monitor = monitor
        self.sign = 1.0 if mode == "min" else -1.0
        self.every_n_steps = every_n_steps
        self.save_last = save_last
        self.best_model_score: float | None = None
        self.best_model_path: str | None = None
        self.last_model_path: str | None = None
        self._saved_step: int | None = None
        self._previous_step: int | None = None  # global_step at the last call

    def _directory(self, trainer: Trainer) -> Path:
        if self.dirpath is None:
            self.dirpath = Path(trainer.default_root_dir) / "checkpoints"
        return self.dirpath

    def _check(self, trainer: Trainer) -> None:
        if self._saved_step == trainer.global_step:
            return
        directory = self._directory(trainer)
        if self.monitor is not None:
            value = trainer.callback_metrics.get(self.monitor)
            if (
                value is not None
                and math.isfinite(value)
                and (
                    self.best_model_score is None
                    or self.sign * (self.best_model_score - value) > 0
                )
            ):
                self.best_model_score = value
                self.best_model_path = str(directory / "best.ckpt")
                trainer.save_checkpoint(self.best_model_path)
        if self.save_last:
            self.last_model_path = str(directory / "last.ckpt")
            trainer.save_checkpoint(self.last_model_path)
        self._saved_step = trainer.global_step

    def on_train_batch_end(
        self,
        trainer: Trainer,
        pl_module: LitModule,
        outputs: torch.Tensor,
        batch: Any,
        batch_idx: int,
    ) -> None:
        """Save when a multiple of ``every_n_steps`` was reached since the last call (every
        such step when the trainer reads back every step; else at the read-back after it)."""
        previous = (trainer.global_step - 1 if self._previous_step is None
                    else self._previous_step)
        self._previous_step = trainer.global_step
        if trainer.global_step // self.every_n_steps > previous // self.every_n_steps:
            self._check(trainer)

    def on_train_start(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Note the step the fit starts at (a resumed fit's)."""
        self._previous_step = trainer.global_step

    def on_train_end(self, trainer: Trainer, pl_module: LitModule) -> None:
        """Save the final state."""
        self._check(trainer)

    def state_dict(self) -> dict[str, Any]:
        """Best score and paths."""
        return {
            "best_model_score": self.best_model_score,
            "best_model_path": self.best_model_path,
            "last_model_path": self.last_model_path,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore the best score and paths."""
        self.best_model_score = state_dict["best_model_score"]
        self.best_model_path = state_dict["best_model_path"]
        self.last_model_path = state_dict["last_model_path"]
