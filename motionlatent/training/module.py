"""``LitModule``: a Lightning-style task wrapped around a model (own small implementation).

Hook names and signatures follow Lightning (``training_step``, ``configure_optimizers``,
``on_fit_start``, ``on_train_batch_end``, ``on_save_checkpoint``, ...), so code written
against this module reads like Lightning code; ``lightning`` is not a dependency.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

if TYPE_CHECKING:
    from motionlatent.training.trainer import Trainer

__all__ = ["LitModule", "digest", "plain_hyperparameters"]

_PLAIN = (str, int, float, bool, type(None))


def plain_hyperparameters(values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with modules left out and non-plain objects replaced by their ``repr``.

    Checkpoints then hold only plain data (``torch.load(weights_only=True)`` reads them),
    and a model passed to a module is never recorded as a hyperparameter.
    """

    def plain(value: Any) -> Any:
        if isinstance(value, _PLAIN):
            return value
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {str(k): plain(v) for k, v in value.items()}
        return repr(value)

    return {k: plain(v) for k, v in values.items() if not isinstance(v, nn.Module)}


def digest(*items: Any) -> str:
    """SHA-256 (hex) of tensors and plain data: names, dtypes, shapes and every byte.

    Tensors nested in lists, tuples and dicts are hashed in order (dict keys sorted), plain
    values through their JSON text, other objects by their type only (their ``repr`` may
    hold a memory address). Equal inputs give equal digests on any machine.
    """
    hasher = hashlib.sha256()
    stack: list[Any] = list(reversed(items))
    while stack:
        item = stack.pop()
        if isinstance(item, torch.Tensor):
            tensor = item.detach().cpu().contiguous()
            hasher.update(f"tensor:{tensor.dtype}:{tuple(tensor.shape)};".encode())
            hasher.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
        elif isinstance(item, dict):
            hasher.update(b"dict;")
            for key in sorted(item, key=str, reverse=True):
                stack.extend((item[key], f"key:{key}"))
        elif isinstance(item, (list, tuple)):
            hasher.update(f"seq:{len(item)};".encode())
            stack.extend(reversed(item))
        elif isinstance(item, _PLAIN):
            hasher.update(json.dumps(item).encode() + b";")
        else:  # an object without a stable byte form (a loader, a sampler): its type
            hasher.update(f"object:{type(item).__qualname__};".encode())
    return hasher.hexdigest()


class LitModule(nn.Module):
    """Base of the training modules: a model plus how to train it.

    Subclasses implement ``training_step(batch, batch_idx) -> loss`` (a scalar to
    *minimise*) and ``configure_optimizers()``; hooks are optional. Log from hooks with
    ``self.log(name, value)``, never from ``training_step`` (L-BFGS calls it several times
    per step).

    With ``automatic_optimization = False`` (Lightning's manual optimization) the trainer
    calls ``training_step`` once per step, and the step runs the optimizer itself:
    ``self.optimizers().step(closure)``, counting each closure call in
    ``self.trainer.num_evaluations``, and returns the loss at the step's start.
    """

    #: Lightning's switch: ``False`` when ``training_step`` steps the optimizer itself.
    automatic_optimization: bool = True

    def __init__(self) -> None:
        super().__init__()
        self._trainer: Trainer | None = None
        self._hparams: dict[str, Any] = {}

    @property
    def trainer(self) -> Trainer:
        """The ``Trainer`` running this module.

        Raises:
            RuntimeError: outside ``Trainer.fit``.
        """
        if self._trainer is None:
            raise RuntimeError(f"{type(self).__name__} is not attached to a Trainer")
        return self._trainer

    @property
    def hparams(self) -> dict[str, Any]:
        """Hyperparameters recorded by ``save_hyperparameters`` (plain values only)."""
        return dict(self._hparams)

    def save_hyperparameters(self, **values: Any) -> None:
        """Record constructor arguments for checkpoints (modules are left out)."""
        self._hparams.update(plain_hyperparameters(values))

    def log(self, name: str, value: torch.Tensor | float) -> None:
        """Record a scalar metric for the current step (``callback_metrics`` and loggers)."""
        self.trainer.record_metric(name, value)

    def optimizers(self) -> torch.optim.Optimizer:
        """The optimizer the trainer configured (for manual optimization)."""
        return self.trainer.optimizers[0]

    def manual_backward(self, loss: torch.Tensor) -> None:
        """``loss.backward()`` (Lightning's name, for manual optimization)."""
        loss.backward()

    def training_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        """Loss to minimise on ``batch`` (a scalar tensor with a graph)."""
        raise NotImplementedError

    def configure_optimizers(self) -> Any:
        """An optimizer, ``(optimizer, scheduler)`` or ``{"optimizer", "lr_scheduler"}`` dict."""
        raise NotImplementedError

    def on_fit_start(self) -> None:
        """Called once when ``fit`` starts, after a checkpoint (if any) was restored."""

    def on_fit_end(self) -> None:
        """Called once when ``fit`` ends."""

    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        """Called before each optimizer step."""

    def on_train_batch_end(self, outputs: torch.Tensor, batch: Any, batch_idx: int) -> None:
        """Called after each optimizer step with the step's loss."""

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Add entries to a checkpoint dict before it is written."""

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Read entries of a checkpoint dict after the state was restored."""

    def fingerprint(self, batch: Any) -> dict[str, Any]:
        """What a checkpoint must match to resume this module (``Trainer.fit(ckpt_path=)``).

        ``data``: digest of the training batch; ``shape``: every state entry's shape;
        ``settings``: digest of what defines the model beyond its state (``None`` here:
        a subclass that knows its model's settings overrides this). Training options (the
        optimizer, its schedule) are no part of it: a fit may resume with another optimizer.
        """
        return {"data": digest(batch),
                "shape": {name: list(value.shape) for name, value in self.state_dict().items()},
                "settings": None}
