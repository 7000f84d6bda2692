"""``Trainer``: a small Lightning-style loop for full-batch models (L-BFGS or Adam).

One *step* is one ``optimizer.step(closure)``. The closure zeroes the gradients, runs
``training_step`` and ``backward`` and returns the loss; L-BFGS calls it several times per
step (its line search), Adam once. Metrics are therefore recorded once per step, from the
loss ``step`` returns (the loss at the start of the step, as in Lightning), never inside
the closure. A module with ``automatic_optimization = False`` runs the step itself in
``training_step`` (Lightning's manual optimization).

Host synchronisation: a step's metrics stay tensors on the module's device until they are
*read back*, all of them at once (one device-to-host copy, ``devices.read_back``), every
``sync_every_n_steps`` steps and at the last step. Callbacks run, and the finiteness check
and the loggers see the buffered steps, at those read-backs only. On the CPU reading back
costs nothing, so the interval is 1 there (every step, as before); on a GPU a read-back
every step would stall the host until the device finished the step, leaving the GPU idle
while Python queues the next one, so an Adam fit reads back every
:data:`DEVICE_SYNC_INTERVAL` steps. Its price: a stop condition (a plateau, a NaN) is seen
up to that many steps late, and callbacks see every that-many-th step. L-BFGS reads back
every step on every device: its line search synchronises several times per step anyway
(``training.lbfgs``).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import torch

from motionlatent import devices
from motionlatent._io import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, load_versioned, save_torch
from motionlatent._version import __version__
from motionlatent.training.callbacks import Callback, ModelCheckpoint, TQDMProgressBar
from motionlatent.training.loggers import Logger
from motionlatent.training.module import LitModule
from motionlatent.training.seed import seed_everything

__all__ = ["DEVICE_SYNC_INTERVAL", "Trainer"]

log = logging.getLogger(__name__)

#: Steps between metric read-backs of a first-order fit off the CPU (``sync_every_n_steps=
#: "auto"``): one host synchronisation per 10 steps instead of one per step, at the price of
#: stopping up to 9 steps late.
DEVICE_SYNC_INTERVAL = 10


def _first_batch(data: Any) -> Any:
    """The (single, full) batch of ``data``: a datamodule, a loader, or the batch itself."""
    if data is None:
        return None
    if hasattr(data, "train_dataloader"):
        if hasattr(data, "setup"):
            data.setup("fit")
        data = data.train_dataloader()
    if isinstance(data, (torch.Tensor, dict, tuple, list)):
        return data
    if isinstance(data, Iterable):
        # Full-batch training: the first batch is kept for every step (no re-collation).
        return next(iter(data))
    return data


def _check_fingerprint(path: Path, stored: Any, current: dict[str, Any], what: str) -> None:
    """Refuse to resume from a checkpoint of another model or other data, naming what differs.

    Loading it would silently replace this model's data and settings with the checkpoint's.
    """
    if not isinstance(stored, dict):
        raise ValueError(f"checkpoint {path} has no fingerprint (written before motionlatent "
                         "checked them): it cannot be shown to belong to this model and data; "
                         "start the fit afresh")
    problems = []
    if stored.get("shape") != current["shape"]:
        old, new = stored.get("shape") or {}, current["shape"]
        entries = [f"{name} {tuple(old[name]) if name in old else 'absent'} vs "
                   f"{tuple(new[name]) if name in new else 'absent'}"
                   for name in sorted(set(old) | set(new)) if old.get(name) != new.get(name)]
        problems.append("the state shapes differ (checkpoint vs this module: "
                        + "; ".join(entries[:5]) + ("; ..." if len(entries) > 5 else "") + ")")
    for key, meaning in (("data", "the training data differ"),
                         ("settings", "the model settings differ")):
        if current.get(key) is not None and stored.get(key) != current[key]:
            problems.append(f"{meaning} (fingerprint {str(stored.get(key))[:12]} vs "
                            f"{current[key][:12]})")
    if problems:
        raise ValueError(f"checkpoint {path} does not belong to this {what}: "
                         + "; ".join(problems))


class Trainer:
    """Runs a ``LitModule``'s optimisation with callbacks, loggers and checkpoints.

    Args:
        max_steps: number of optimizer steps (for L-BFGS, each up to ``max_iter`` iterations).
        callbacks: ``Callback`` objects (``EarlyStopping``, ``ModelCheckpoint``, ...). A
            progress bar is added when ``enable_progress_bar`` and none is given;
            checkpoint callbacks run last, so they save the other callbacks' updated state.
        logger: a ``Logger``, a list of them, or ``None``.
        optimizer: factory ``params -> Optimizer`` that overrides the module's
            ``configure_optimizers`` (e.g. a second, L-BFGS phase after an Adam warm-up).
        seed: if given, ``seed_everything(seed)`` at the start of ``fit``.
        enable_progress_bar: show a tqdm bar.
        default_root_dir: where checkpoints go by default (``ModelCheckpoint``).
        device: move the module there at the start of ``fit`` (``None``: leave it).
        dtype: cast the module's floating parameters/buffers (``None``: leave them).
        log_every_n_steps: send metrics to the loggers every this many steps.
        flush_every_n_steps: rewrite the loggers' files every this many steps.
        sync_every_n_steps: read the metrics back to the host (and run the callbacks)
            every this many steps (module docstring); ``"auto"``: 1 for a module on the
            CPU or an L-BFGS optimizer, else :data:`DEVICE_SYNC_INTERVAL`.

    Attributes:
        global_step: steps taken (restored on resume).
        num_evaluations: closure calls in this ``fit`` (loss + gradient evaluations); a
            module with manual optimization counts its own.
        should_stop: set by callbacks to end ``fit`` after the current step.
        callback_metrics: the latest read-back value of every recorded metric (floats).
        sync_interval: the read-back interval of the current ``fit`` (``sync_every_n_steps``
            resolved).
    """

    def __init__(
        self,
        max_steps: int = 1000,
        callbacks: Sequence[Callback] | None = None,
        logger: Logger | Sequence[Logger] | None = None,
        optimizer: Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer] | None = None,
        seed: int | None = None,
        enable_progress_bar: bool = True,
        default_root_dir: str | Path = ".",
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
        log_every_n_steps: int = 1,
        flush_every_n_steps: int = 100,
        sync_every_n_steps: int | str = "auto",
    ) -> None:
        for name, value in (
            ("max_steps", max_steps),
            ("log_every_n_steps", log_every_n_steps),
            ("flush_every_n_steps", flush_every_n_steps),
            *((("sync_every_n_steps", sync_every_n_steps),)
              if sync_every_n_steps != "auto" else ()),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if optimizer is not None and not callable(optimizer):
            raise TypeError(f"optimizer must be a factory params -> Optimizer, got {optimizer!r}")
        callbacks = list(callbacks or [])
        for callback in callbacks:
            if not isinstance(callback, Callback):
                raise TypeError(
                    f"callbacks must be Callback objects, got {type(callback).__name__}"
                )
        if enable_progress_bar and not any(isinstance(c, TQDMProgressBar) for c in callbacks):
            callbacks.insert(0, TQDMProgressBar())
        # Checkpoints last (Lightning's order): they must see the other callbacks' new state.
        self.callbacks = [c for c in callbacks if not isinstance(c, ModelCheckpoint)] + [
            c for c in callbacks if isinstance(c, ModelCheckpoint)
        ]
        loggers = (
            [] if logger is None else [logger] if isinstance(logger, Logger) else list(logger)
        )
        for item in loggers:
            if not isinstance(item, Logger):
                raise TypeError(f"logger must be a Logger, got {type(item).__name__}")
        self.loggers = loggers
        self.max_steps = max_steps
        self.optimizer_factory = optimizer
        self.seed = seed
        self.default_root_dir = Path(default_root_dir)
        self.device = device
        self.dtype = dtype
        self.log_every_n_steps = log_every_n_steps
        self.flush_every_n_steps = flush_every_n_steps
        self.sync_every_n_steps = sync_every_n_steps
        self.sync_interval = 1

        self.lightning_module: LitModule | None = None
        self.optimizers: list[torch.optim.Optimizer] = []
        self.lr_schedulers: list[Any] = []
        self.global_step = 0
        self.num_evaluations = 0
        self.should_stop = False
        self.callback_metrics: dict[str, float] = {}
        self._step_metrics: dict[str, torch.Tensor | float] = {}
        self._batch: Any = None

    @property
    def logger(self) -> Logger | None:
        """The first logger (Lightning's ``trainer.logger``), or ``None``."""
        return self.loggers[0] if self.loggers else None

    def record_metric(self, name: str, value: torch.Tensor | float) -> None:
        """Record a scalar for the current step (``LitModule.log`` lands here).

        A number goes to ``callback_metrics`` at once; a tensor is kept (detached, on its
        device) until the next read-back, so logging one costs no host synchronisation.
        """
        if isinstance(value, torch.Tensor):
            if value.numel() != 1:
                raise ValueError(f"metric {name!r} must be a scalar, got a tensor of shape "
                                 f"{tuple(value.shape)}")
            self._step_metrics[name] = value.detach()
            return
        value = float(value)
        self._step_metrics[name] = value
        self.callback_metrics[name] = value

    def _sync_interval(self, module: LitModule) -> int:
        """``sync_every_n_steps`` resolved for this module and optimizer."""
        if self.sync_every_n_steps != "auto":
            return int(self.sync_every_n_steps)
        parameter = next(iter(module.parameters()), None)
        on_cpu = parameter is None or parameter.device.type == "cpu"
        if on_cpu or isinstance(self.optimizers[0], torch.optim.LBFGS):
            return 1
        return DEVICE_SYNC_INTERVAL

    def _read_back(self, steps: Sequence[dict[str, torch.Tensor | float]]) -> None:
        """Replace the tensors in ``steps``' metrics by floats (one synchronisation) and
        bring ``callback_metrics`` up to date, the latest step last."""
        slots = [(metrics, name) for metrics in steps for name, value in metrics.items()
                 if isinstance(value, torch.Tensor)]
        if slots:
            for (metrics, name), number in zip(
                    slots, devices.read_back([metrics[name] for metrics, name in slots])):
                metrics[name] = number
        for metrics in steps:
            self.callback_metrics.update(metrics)  # type: ignore[arg-type]

    # -- fit -------------------------------------------------------------------------------

    def _configure_optimizers(self, module: LitModule) -> None:
        if self.optimizer_factory is not None:
            config: Any = self.optimizer_factory(module.parameters())
        else:
            config = module.configure_optimizers()
        scheduler = None
        if isinstance(config, dict):
            optimizer, scheduler = config["optimizer"], config.get("lr_scheduler")
        elif isinstance(config, (tuple, list)):
            optimizer, scheduler = config if len(config) == 2 else (config[0], None)
        else:
            optimizer = config
        if not isinstance(optimizer, torch.optim.Optimizer):
            raise TypeError(
                f"configure_optimizers must give a torch.optim.Optimizer, got "
                f"{type(optimizer).__name__}"
            )
        if isinstance(optimizer, torch.optim.LBFGS) and scheduler is not None:
            raise ValueError(
                "L-BFGS takes no learning-rate scheduler (its line search sets steps)"
            )
        self.optimizers = [optimizer]
        self.lr_schedulers = [] if scheduler is None else [scheduler]

    def _call(self, hook: str, *args: Any) -> None:
        module = self.lightning_module
        for callback in self.callbacks:
            getattr(callback, hook)(self, module, *args)

    def fit(
        self, module: LitModule, data: Any = None, ckpt_path: str | Path | None = None
    ) -> None:
        """Optimise ``module`` for up to ``max_steps`` steps (or until a callback stops it).

        Args:
            module: the ``LitModule`` to train.
            data: a datamodule (``setup`` / ``train_dataloader``), a loader, or a batch;
                its first batch is used for every step. ``None`` for models that hold their
                data (``GPLVMLitModule``).
            ckpt_path: resume from this checkpoint (``Trainer.save_checkpoint`` /
                ``ModelCheckpoint``): module, optimizer, scheduler, step and callback state.
                If it was written with another optimizer class (the first phase of a
                two-phase fit), only the module, step and callback states are restored.

        Raises:
            TypeError: if ``module`` is not a ``LitModule``.
            FileNotFoundError / ValueError: for a missing, unreadable or mismatched checkpoint.
            FloatingPointError: if the loss becomes NaN/inf and no callback stops the run.
        """
        if not isinstance(module, LitModule):
            raise TypeError(f"module must be a LitModule, got {type(module).__name__}")
        if self.device is not None or self.dtype is not None:
            module.to(device=self.device, dtype=self.dtype)
        if self.seed is not None:
            seed_everything(self.seed)
        self.lightning_module = module
        module._trainer = self
        self.should_stop = False
        self.num_evaluations = 0
        self.global_step = 0
        batch = _first_batch(data)
        self._batch = batch
        module.train()
        self._configure_optimizers(module)
        self.sync_interval = self._sync_interval(module)
        if ckpt_path is not None:
            self._restore(module, ckpt_path, batch)
        for item in self.loggers:
            item.begin_fit()
            item.log_hyperparams(module.hparams)
        try:
            self._call("on_fit_start")
            module.on_fit_start()
            self._call("on_train_start")
            self._run(module, batch)
            self._call("on_train_end")
            module.on_fit_end()
            self._call("on_fit_end")
        except BaseException as exception:
            self._call("on_exception", exception)
            for item in self.loggers:
                item.finalize("failed")
            raise
        finally:
            module._trainer = None
        for item in self.loggers:
            item.finalize("success")

    def _run(self, module: LitModule, batch: Any) -> None:
        optimizer = self.optimizers[0]
        params = [p for group in optimizer.param_groups for p in group["params"]]

        def closure() -> torch.Tensor:
            # optimizer.zero_grad() (set_to_none) without its dynamo guard, which costs
            # 80 us per call: 4 % of a GPLVM evaluation at N = 256.
            for parameter in params:
                parameter.grad = None
            loss = module.training_step(batch, 0)
            loss.backward()
            self.num_evaluations += 1
            return loss

        pending: list[tuple[int, dict[str, torch.Tensor | float]]] = []
        while self.global_step < self.max_steps and not self.should_stop:
            self._step_metrics = {}
            module.on_train_batch_start(batch, 0)
            self._call("on_train_batch_start", batch, 0)
            if module.automatic_optimization:
                loss = optimizer.step(closure)
            else:
                loss = module.training_step(batch, 0)
            for scheduler in self.lr_schedulers:
                scheduler.step()
            self.global_step += 1
            self.record_metric("train/nll", loss)
            module.on_train_batch_end(loss, batch, 0)
            pending.append((self.global_step, self._step_metrics))
            if (self.global_step % self.sync_interval and self.global_step < self.max_steps
                    and not self.should_stop):
                continue  # no read-back, no callbacks: the device keeps running
            self._read_back([metrics for _, metrics in pending])
            self._call("on_train_batch_end", loss, batch, 0)
            self._read_back([self._step_metrics])  # what the callbacks logged
            for step, metrics in pending:
                if step % self.log_every_n_steps == 0:
                    for item in self.loggers:
                        item.log_metrics(metrics, step)
            if any(step % self.flush_every_n_steps == 0 for step, _ in pending):
                for item in self.loggers:
                    item.save()
            pending = []
            value = self.callback_metrics["train/nll"]
            if not math.isfinite(value) and not self.should_stop:
                raise FloatingPointError(
                    f"training loss is {value} at step {self.global_step}; add "
                    "EarlyStopping(check_finite=True) to stop instead of raising"
                )

    # -- checkpoints -----------------------------------------------------------------------

    def save_checkpoint(self, path: str | Path) -> None:
        """Write a resumable, Lightning-shaped checkpoint dict to ``path`` (atomically).

        Keys: ``global_step``, ``state_dict``, ``optimizer_states``, ``lr_schedulers``,
        ``callbacks`` (by ``state_key``), ``hyper_parameters``, format and library versions,
        plus whatever ``on_save_checkpoint`` hooks add. Plain data only: it loads with
        ``torch.load(weights_only=True)``.
        """
        module = self.lightning_module
        if module is None:
            raise RuntimeError("save_checkpoint needs a module: call it during fit")
        checkpoint: dict[str, Any] = {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "motionlatent_version": __version__,
            "epoch": 0,
            "global_step": self.global_step,
            "state_dict": module.state_dict(),
            "optimizer_types": [type(o).__name__ for o in self.optimizers],
            "optimizer_states": [o.state_dict() for o in self.optimizers],
            "lr_schedulers": [s.state_dict() for s in self.lr_schedulers],
            "callbacks": {c.state_key: c.state_dict() for c in self.callbacks},
            "hyper_parameters": module.hparams,
            "fingerprint": module.fingerprint(self._batch),
        }
        module.on_save_checkpoint(checkpoint)
        self._call("on_save_checkpoint", checkpoint)
        save_torch(checkpoint, path)

    def _restore(self, module: LitModule, ckpt_path: str | Path, batch: Any) -> None:
        path = Path(ckpt_path)
        checkpoint = load_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "checkpoint")
        _check_fingerprint(path, checkpoint.get("fingerprint"), module.fingerprint(batch),
                           type(module).__name__)
        try:
            module.load_state_dict(checkpoint["state_dict"])
        except RuntimeError as err:
            raise ValueError(
                f"checkpoint {path} does not match this {type(module).__name__}: {err}"
            ) from err
        types = [type(o).__name__ for o in self.optimizers]
        if checkpoint.get("optimizer_types") == types:
            try:
                for optimizer, state in zip(
                    self.optimizers, checkpoint["optimizer_states"], strict=True
                ):
                    optimizer.load_state_dict(state)
                for scheduler, state in zip(
                    self.lr_schedulers, checkpoint["lr_schedulers"], strict=True
                ):
                    scheduler.load_state_dict(state)
            except (RuntimeError, ValueError, KeyError) as err:
                raise ValueError(
                    f"checkpoint {path}: optimizer state does not match {types}: {err}"
                ) from err
        else:
            # A two-phase fit (Adam warm-up, then L-BFGS) resumes the module's state only.
            log.info(
                "checkpoint %s was written with %s; starting fresh %s state",
                os.fspath(path),
                checkpoint.get("optimizer_types"),
                types,
            )
        self.global_step = int(checkpoint["global_step"])
        for callback in self.callbacks:
            state = checkpoint["callbacks"].get(callback.state_key)
            if state is not None:
                callback.load_state_dict(state)
        module.on_load_checkpoint(checkpoint)
        self._call("on_load_checkpoint", checkpoint)
        log.info("resumed from %s at step %d", os.fspath(path), self.global_step)
