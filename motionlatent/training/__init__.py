"""Lightning-style training: modules around models, a small full-batch trainer, callbacks.

Vocabulary (as in Lightning):

=========================  ===================================================================
``LitModule``              a model plus how to train it: ``training_step(batch, batch_idx)``
                           returns the loss to minimise, ``configure_optimizers()``
``GPLVMLitModule``         the GPLVM's task: loss ``model.nll()``, L-BFGS (strong Wolfe;
                           ``CompactLBFGS``, torch's algorithm in compact form)
``Trainer``                ``fit(module, data=None, ckpt_path=None)``; one *step* is one
                           ``optimizer.step(closure)`` (up to ``max_iter`` L-BFGS iterations)
``Callback``               ``hook(trainer, pl_module, ...)``: ``EarlyStopping`` (relative
                           plateau of ``train/nll``), ``ModelCheckpoint``, ``TQDMProgressBar``,
                           ``ProgressLog`` (log lines where no bar renders), ``Timer``
                           (a wall-time budget)
``Logger``                 loss curves: ``CSVLogger``, ``JSONLogger``, ``TensorBoardLogger``
metrics                    ``train/nll`` (nats, at the start of each step),
                           ``train/signal_variance``, ``train/lengthscale``,
                           ``train/noise_variance``
=========================  ===================================================================

``fit_latent_space`` / ``fit_gplvm`` / ``fit_staged`` / ``LatentSpaceFitter`` wrap these
with defaults for the Python API and the pipeline.
"""

from __future__ import annotations

from motionlatent.training.callbacks import (
    Callback,
    EarlyStopping,
    ModelCheckpoint,
    ProgressLog,
    TQDMProgressBar,
    Timer,
)
from motionlatent.training.fit import (
    COARSE_OPTIMIZER,
    LatentSpaceFitter,
    coarse_copy,
    fit_gplvm,
    fit_latent_space,
    fit_options,
    fit_staged,
    initialise_from_coarse,
)
from motionlatent.training.gplvm_module import GPLVMLitModule, default_optimizer
from motionlatent.training.lbfgs import CompactLBFGS
from motionlatent.training.loggers import CSVLogger, JSONLogger, Logger, TensorBoardLogger
from motionlatent.training.module import LitModule
from motionlatent.training.seed import seed_everything
from motionlatent.training.trainer import Trainer

__all__ = [
    "COARSE_OPTIMIZER",
    "CSVLogger",
    "Callback",
    "CompactLBFGS",
    "EarlyStopping",
    "GPLVMLitModule",
    "JSONLogger",
    "LatentSpaceFitter",
    "LitModule",
    "Logger",
    "ModelCheckpoint",
    "ProgressLog",
    "TQDMProgressBar",
    "TensorBoardLogger",
    "Timer",
    "Trainer",
    "coarse_copy",
    "default_optimizer",
    "fit_gplvm",
    "fit_latent_space",
    "fit_options",
    "fit_staged",
    "initialise_from_coarse",
    "seed_everything",
]
