"""``GPLVMLitModule``: the training task of a GPLVM (full batch, L-BFGS by default)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from typing import Any

import torch

from motionlatent.gplvm.model import GPLVM
from motionlatent.gplvm.serialization import latent_space_payload
from motionlatent.training.lbfgs import CompactLBFGS
from motionlatent.training.module import LitModule, digest

__all__ = ["GPLVMLitModule", "default_optimizer"]

OptimizerFactory = Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer]

#: Full-batch L-BFGS with a strong-Wolfe line search: 20 iterations per trainer step, so
#: early stopping and logging see the loss every 20 iterations. A long history (600 pairs:
#: every direction of problems up to N = 300 latents) matters on GPLVM latents, whose noise
#: runs to its floor and leaves them badly conditioned; ``CompactLBFGS`` keeps a pair cheap.
#: Measurements: ``scripts/benchmarks/NOTES.md``.
default_optimizer: OptimizerFactory = functools.partial(
    CompactLBFGS, lr=1.0, max_iter=20, history_size=600, line_search_fn="strong_wolfe"
)


class GPLVMLitModule(LitModule):
    """Trains a ``GPLVM`` by minimising ``model.nll()`` (data term plus priors).

    The GPLVM holds its data, so the batch is ignored: every step is full batch.

    Args:
        model: the GPLVM to train (its ``Z`` / back-constraint and ``raw_*`` are learnt).
        optimizer: factory ``params -> torch.optim.Optimizer`` (a ``functools.partial`` or
            a Hydra ``_partial_: true`` config); defaults to :data:`default_optimizer`.
            ``partial(torch.optim.Adam, lr=1e-2)`` is the first-order alternative.
        scheduler: optional factory ``optimizer -> LRScheduler``, stepped once per step
            (for Adam; L-BFGS takes none).
        hyperparameter_scale: with :class:`CompactLBFGS`, the kernel and prior
            hyperparameters (the ``raw_*`` parameters) are optimised divided by this
            (``CompactLBFGS.scale_parameters``), so that three hyperparameters keep pace
            with hundreds of latent coordinates. 1 (the default) leaves the problem as it
            is: larger values fit plain manifolds faster but the punches worse
            (``scripts/benchmarks/NOTES.md``).
    """

    def __init__(
        self,
        model: GPLVM,
        optimizer: OptimizerFactory | None = None,
        scheduler: Callable[[torch.optim.Optimizer], Any] | None = None,
        hyperparameter_scale: float = 1.0,
    ) -> None:
        super().__init__()
        if not isinstance(model, GPLVM):
            raise TypeError(f"model must be a GPLVM, got {type(model).__name__}")
        if optimizer is not None and not callable(optimizer):
            raise TypeError(f"optimizer must be a factory params -> Optimizer, got {optimizer!r}")
        self.model = model
        self.optimizer_factory = default_optimizer if optimizer is None else optimizer
        self.scheduler_factory = scheduler
        self.hyperparameter_scale = float(hyperparameter_scale)
        self.save_hyperparameters(optimizer=self.optimizer_factory, scheduler=scheduler,
                                  hyperparameter_scale=self.hyperparameter_scale)

    def forward(self, Z_new: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and variance at ``Z_new (..., q)`` (``GPLVM.predict``)."""
        return self.model.predict(Z_new)

    #: Manual optimization: the closure sets closed-form gradients without autograd.
    automatic_optimization = False

    def training_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        """One optimizer step on ``model.nll()``; returns the loss at the step's start.

        ``batch`` is unused (the model holds its data). The closure takes the gradient from
        ``model.nll_and_gradient()`` when the model has neither priors nor a
        back-constraint, and from ``nll().backward()`` otherwise: the same numbers, but
        recording and walking the graph cost about 0.15 ms of a 1.5 ms evaluation at
        N = 256.
        """
        optimizer = self.optimizers()
        model = self.model
        parameters = [p for p in model.parameters() if p.requires_grad]
        closed_form = model.has_closed_form_gradient

        def closure() -> torch.Tensor:
            self.trainer.num_evaluations += 1
            if closed_form:
                loss, gradients = model.nll_and_gradient()
                for parameter in parameters:
                    parameter.grad = gradients.get(parameter)
                return loss
            for parameter in parameters:  # zero_grad(set_to_none) without its dynamo guard
                parameter.grad = None
            loss = model.training_nll()  # nll(), or a mini-batch estimate of it
            self.manual_backward(loss)
            return loss

        return optimizer.step(closure)

    def configure_optimizers(self) -> Any:
        """The optimizer over the model's parameters (and the scheduler, if any)."""
        optimizer = self.optimizer_factory(self.model.parameters())
        if isinstance(optimizer, CompactLBFGS):
            optimizer.scale_parameters({
                parameter: self.hyperparameter_scale
                for name, parameter in self.model.named_parameters()
                if name.rsplit(".", 1)[-1].startswith("raw_")
            })
        if self.scheduler_factory is None:
            return optimizer
        return {"optimizer": optimizer, "lr_scheduler": self.scheduler_factory(optimizer)}

    def on_train_batch_end(self, outputs: torch.Tensor, batch: Any, batch_idx: int) -> None:
        """Log the kernel hyperparameters after each step."""
        self.log("train/signal_variance", self.model.signal_variance)
        self.log("train/lengthscale", self.model.lengthscale)
        self.log("train/noise_variance", self.model.noise_variance)

    def fingerprint(self, batch: Any) -> dict[str, Any]:
        """The GPLVM's training data (normalised ``Y``, ``data_mean``, ``data_scale``), the
        state shapes and the model settings (``GPLVM.config``: sizes, priors,
        back-constraint, sequences; and the noise floor): a checkpoint of another model or
        other data cannot be resumed."""
        model = self.model
        return {**super().fingerprint(None),
                "data": digest(model.Y, model.data_mean, model.data_scale),
                "settings": digest(model.config, model.min_noise_variance)}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Store the model's export payload, so a checkpoint can be exported directly."""
        checkpoint["latent_space"] = latent_space_payload(self.model)
