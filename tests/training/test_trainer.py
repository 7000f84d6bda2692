"""The Lightning-style Trainer: optimisation, determinism, checkpoints and resume."""

from __future__ import annotations

import functools

import pytest
import torch
from torch import nn

from motionlatent.gplvm import GaussianPrior
from motionlatent.training import (
    EarlyStopping,
    GPLVMLitModule,
    LitModule,
    ModelCheckpoint,
    Trainer,
    default_optimizer,
)

adam = functools.partial(torch.optim.Adam, lr=0.05)
#: The default L-BFGS with the dense inverse Hessian (63 parameters, 600 pairs).
dense_lbfgs = functools.partial(default_optimizer, inverse_hessian="dense")


def test_lbfgs_fit_lowers_the_nll_and_counts_evaluations(make_model) -> None:
    model = make_model()
    before = model.nll().item()
    trainer = Trainer(max_steps=5, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(model))
    assert trainer.global_step == 5
    assert trainer.num_evaluations > trainer.global_step  # the line search re-evaluates
    assert model.nll().item() < before - 10
    assert set(trainer.callback_metrics) == {
        "train/nll",
        "train/signal_variance",
        "train/lengthscale",
        "train/noise_variance",
    }
    assert trainer.callback_metrics["train/noise_variance"] == pytest.approx(
        model.noise_variance.item()
    )


class _AutogradGPLVMModule(GPLVMLitModule):
    """GPLVMLitModule in automatic optimization: the trainer's closure and ``backward``."""

    automatic_optimization = True

    def training_step(self, batch, batch_idx):
        return self.model.nll()


@pytest.mark.parametrize("prior", [None, GaussianPrior(1.0)], ids=["closed_form", "prior"])
def test_manual_optimization_follows_the_automatic_path(make_model, prior) -> None:
    """GPLVMLitModule steps the optimizer itself (closed-form gradients without priors,
    autograd with them); the fit equals the trainer's own autograd closure."""
    models, evaluations, losses = [], [], []
    for module_class in (GPLVMLitModule, _AutogradGPLVMModule):
        model = make_model(prior=prior)
        trainer = Trainer(max_steps=4, enable_progress_bar=False)
        trainer.fit(module_class(model))
        models.append(model)
        evaluations.append(trainer.num_evaluations)
        losses.append(trainer.callback_metrics["train/nll"])
    torch.testing.assert_close(models[0].Z, models[1].Z, rtol=1e-8, atol=1e-10)
    assert evaluations[0] == evaluations[1] > 4
    assert losses[0] == pytest.approx(losses[1], rel=1e-12)


def test_adam_option_and_trainer_optimizer_override(make_model) -> None:
    model = make_model()
    before = model.nll().item()
    Trainer(max_steps=30, enable_progress_bar=False).fit(GPLVMLitModule(model, optimizer=adam))
    middle = model.nll().item()
    assert middle < before
    # The trainer's optimizer wins over the module's (second phase of a two-phase fit).
    trainer = Trainer(max_steps=3, optimizer=torch.optim.LBFGS, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(model, optimizer=adam))
    assert isinstance(trainer.optimizers[0], torch.optim.LBFGS)
    assert model.nll().item() < middle


class _NoisyQuadratic(LitModule):
    """Loss ``(w - 3)^2 + noise * w``: a stochastic objective, as with minibatches."""

    def __init__(self) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.zeros(()))

    def training_step(self, batch, batch_idx):
        return (self.w - 3.0) ** 2 + torch.randn(()) * self.w

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def test_seed_makes_fits_reproducible() -> None:
    def fit(seed: int) -> float:
        module = _NoisyQuadratic()
        Trainer(max_steps=20, seed=seed, enable_progress_bar=False).fit(module)
        return module.w.item()

    assert fit(3) == fit(3)
    assert fit(3) != fit(4)


@pytest.mark.parametrize("optimizer", [None, dense_lbfgs, adam],
                         ids=["lbfgs", "dense_lbfgs", "adam"])
def test_resume_continues_exactly(make_model, tmp_path, optimizer) -> None:
    straight = make_model()
    straight_trainer = Trainer(max_steps=6, enable_progress_bar=False)
    straight_trainer.fit(GPLVMLitModule(straight, optimizer))

    interrupted = make_model()
    first = Trainer(
        max_steps=3,
        enable_progress_bar=False,
        callbacks=[ModelCheckpoint(dirpath=tmp_path, every_n_steps=100)],
    )
    first.fit(GPLVMLitModule(interrupted, optimizer))
    resumed = make_model()  # a fresh process would rebuild the model the same way
    second = Trainer(max_steps=6, enable_progress_bar=False)
    second.fit(GPLVMLitModule(resumed, optimizer), ckpt_path=tmp_path / "last.ckpt")
    assert second.global_step == 6
    if optimizer is not adam:
        # L-BFGS resumes in the saved form (the default compact one, or dense). The
        # compact form resumes with compacted curvature buffers (other strides and
        # alignments for the same products), so BLAS may round differently: same iterates
        # to ~1e-13, as in test_lbfgs.test_resume_from_state_dict_continues_the_same_iterates.
        forms = [trainer.optimizers[0].state[trainer.optimizers[0]._params[0]]["inverse_hessian"]
                 for trainer in (straight_trainer, second)]
        assert forms[0] == forms[1] == ("dense" if optimizer is dense_lbfgs else "compact")
        torch.testing.assert_close(resumed.Z, straight.Z, rtol=1e-9, atol=1e-11)
        assert resumed.nll().item() == pytest.approx(straight.nll().item(), rel=1e-11)
    else:  # Adam's state and update are elementwise: the same operations on the same bits
        torch.testing.assert_close(resumed.Z, straight.Z, rtol=0, atol=0)
        assert resumed.nll().item() == straight.nll().item()


def test_resume_restores_callback_state(make_model, tmp_path) -> None:
    stopping = EarlyStopping(patience=50)
    trainer = Trainer(max_steps=2, enable_progress_bar=False, callbacks=[stopping])
    trainer.fit(GPLVMLitModule(make_model()))
    trainer.save_checkpoint(tmp_path / "a.ckpt")
    restored = EarlyStopping(patience=50)
    Trainer(max_steps=2, enable_progress_bar=False, callbacks=[restored]).fit(
        GPLVMLitModule(make_model()), ckpt_path=tmp_path / "a.ckpt"
    )
    assert restored.previous == stopping.previous is not None


def test_checkpoint_errors_are_clear(make_model, tmp_path) -> None:
    trainer = Trainer(max_steps=1, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(make_model()))
    trainer.save_checkpoint(tmp_path / "one.ckpt")
    fresh = Trainer(max_steps=2, enable_progress_bar=False)
    with pytest.raises(FileNotFoundError, match="missing.ckpt"):
        fresh.fit(GPLVMLitModule(make_model()), ckpt_path=tmp_path / "missing.ckpt")
    with pytest.raises(ValueError, match=r"does not belong.*shapes differ.*latents \(30, 2\) "
                                         r"vs \(30, 1\)"):
        fresh.fit(GPLVMLitModule(make_model(latent_dim=1)), ckpt_path=tmp_path / "one.ckpt")
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes((tmp_path / "one.ckpt").read_bytes()[:200])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        fresh.fit(GPLVMLitModule(make_model()), ckpt_path=truncated)


def test_checkpoint_loads_with_weights_only(make_model, tmp_path) -> None:
    trainer = Trainer(max_steps=2, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(make_model()))
    trainer.save_checkpoint(tmp_path / "c.ckpt")
    checkpoint = torch.load(tmp_path / "c.ckpt", weights_only=True)
    assert checkpoint["global_step"] == 2
    assert {
        "state_dict",
        "optimizer_states",
        "callbacks",
        "hyper_parameters",
        "latent_space",
    } <= set(checkpoint)
    assert "model" not in checkpoint["hyper_parameters"]  # modules are never hyperparameters
    assert "model.latents" in checkpoint["state_dict"]


class _Quadratic(LitModule):
    """Loss ``(w - 3)^2``, or NaN from step ``nan_from`` on."""

    def __init__(self, nan_from: int | None = None) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.zeros(()))
        self.nan_from = nan_from
        self.calls = 0

    def training_step(self, batch, batch_idx):
        self.calls += 1
        loss = (self.w - 3.0) ** 2
        if self.nan_from is not None and self.calls >= self.nan_from:
            loss = loss * float("nan")
        return loss

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


class _ManualQuadratic(_Quadratic):
    """``(w - 3)^2`` with manual optimization: two optimizer steps per trainer step."""

    automatic_optimization = False

    def training_step(self, batch, batch_idx):
        optimizer = self.optimizers()

        def closure():
            self.trainer.num_evaluations += 1
            optimizer.zero_grad()
            loss = super(_ManualQuadratic, self).training_step(batch, batch_idx)
            self.manual_backward(loss)
            return loss

        first = optimizer.step(closure)
        optimizer.step(closure)
        return first


def test_manual_optimization_runs_the_module_s_own_steps() -> None:
    module = _ManualQuadratic()
    trainer = Trainer(max_steps=50, enable_progress_bar=False)
    trainer.fit(module)
    assert module.calls == trainer.num_evaluations == 100  # the trainer called no closure
    assert module.w.item() == pytest.approx(3.0, abs=1e-6)
    # The logged loss is the one training_step returned: that of the step's first update.
    assert trainer.callback_metrics["train/nll"] == pytest.approx((3.0 * 0.8**98) ** 2)


def test_generic_module_and_batch_handling() -> None:
    module = _Quadratic()
    Trainer(max_steps=100, enable_progress_bar=False).fit(module, data=[torch.zeros(1)])
    assert module.w.item() == pytest.approx(3.0, abs=1e-6)


def test_non_finite_loss_raises_or_stops() -> None:
    with pytest.raises(FloatingPointError, match="step 3"):
        Trainer(max_steps=10, enable_progress_bar=False).fit(_Quadratic(nan_from=3))
    trainer = Trainer(max_steps=10, enable_progress_bar=False, callbacks=[EarlyStopping()])
    trainer.fit(_Quadratic(nan_from=3))
    assert trainer.should_stop and trainer.global_step == 3


def test_trainer_validation(make_model) -> None:
    with pytest.raises(ValueError, match="max_steps"):
        Trainer(max_steps=0)
    with pytest.raises(TypeError, match="Callback"):
        Trainer(callbacks=["early"])
    with pytest.raises(TypeError, match="LitModule"):
        Trainer(enable_progress_bar=False).fit(make_model())
    lbfgs_with_scheduler = GPLVMLitModule(
        make_model(), scheduler=functools.partial(torch.optim.lr_scheduler.StepLR, step_size=1)
    )
    with pytest.raises(ValueError, match="scheduler"):
        Trainer(enable_progress_bar=False).fit(lbfgs_with_scheduler)
    with pytest.raises(TypeError, match="GPLVM"):
        GPLVMLitModule(nn.Linear(2, 2))
