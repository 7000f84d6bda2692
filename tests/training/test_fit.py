"""One-call fits: fit_latent_space, fit_gplvm, fit_staged and LatentSpaceFitter."""

from __future__ import annotations

import functools
import math

import pytest
import torch

from motionlatent.gplvm import GPLVM, DynamicsPrior, init_random, nmse
from motionlatent.training import (
    Callback,
    GPLVMLitModule,
    JSONLogger,
    LatentSpaceFitter,
    fit_gplvm,
    fit_latent_space,
    fit_staged,
)


def test_fit_latent_space_defaults(curve_data) -> None:
    model = fit_latent_space(curve_data, 1)
    assert isinstance(model, GPLVM) and model.Z.shape == (30, 1)
    assert model.Y.dtype == torch.float64
    with torch.no_grad():
        assert float(nmse(model.reconstruct(), curve_data)) < 1e-4
        initial = GPLVM(curve_data, 1).nll().item()
        assert model.nll().item() < initial


def test_fit_latent_space_is_deterministic_given_the_seed(curve_data) -> None:
    def fit(seed: int) -> torch.Tensor:
        return fit_latent_space(curve_data, 2, init=init_random, seed=seed, max_steps=3).Z

    torch.testing.assert_close(fit(1), fit(1), rtol=0, atol=0)
    assert not torch.equal(fit(1), fit(2))


def test_fit_gplvm_passes_training_options(curve_data, tmp_path) -> None:
    model = GPLVM(curve_data, 2)
    fit_gplvm(
        model,
        max_steps=2,
        logger=JSONLogger(tmp_path),
        optimizer=functools.partial(torch.optim.Adam, lr=0.01),
    )
    assert (tmp_path / "metrics.json").is_file()


def _three_sequences(num_steps: int = 25) -> torch.Tensor:
    """Three movements of increasing "height" h; columns 0-2 are the "arm"."""
    g = torch.Generator().manual_seed(0)
    parts = []
    for h in (0.0, 1.0, 2.0):
        s = torch.linspace(0, 1, num_steps, dtype=torch.float64)
        arm = torch.stack(
            [torch.sin(math.pi * s) * (1 + 0.3 * h), 0.5 * h + 0.2 * s, torch.cos(math.pi * s)], 1
        )
        rest = torch.stack(
            [torch.sin(2 * math.pi * s + h), 0.3 * torch.cos(3 * s) * h, 0.1 * s], 1
        )
        parts.append(
            torch.cat([arm, rest], 1)
            + 0.01 * torch.randn(num_steps, 6, generator=g, dtype=torch.float64)
        )
    return torch.cat(parts)


@pytest.mark.slow
@pytest.mark.parametrize("order", [[0, 1, 2], [2, 1, 0]])
def test_fit_staged_imposes_the_order_of_the_sequences(order) -> None:
    Y = _three_sequences()
    model = fit_staged(Y, [0, 1, 2], 2, order=order, sequence_lengths=[25] * 3, max_steps=15)
    assert model.data_dim == 6 and model.Z.shape == (75, 2)
    means = model.Z.detach()[:, 0].reshape(3, 25).mean(1)
    assert means.argsort().tolist() == order
    with torch.no_grad():  # the reconstruction error is at the level of the added noise
        assert float((model.reconstruct() - Y).pow(2).mean()) < 0.01**2


def test_fit_staged_validation() -> None:
    Y = _three_sequences(5)
    with pytest.raises(ValueError, match="subset_dims"):
        fit_staged(Y, [7])
    with pytest.raises(ValueError, match="sequence_lengths"):
        fit_staged(Y, [0, 1], order=[0, 1, 2])


def test_latent_space_fitter_builds_from_config_pieces(curve_data) -> None:
    fitter = LatentSpaceFitter(
        model=functools.partial(GPLVM, latent_dim=1, prior=DynamicsPrior()),
        init=functools.partial(init_random, seed=0),
        trainer={"max_steps": 3},
        seed=0,
    )
    first = fitter(curve_data, sequence_lengths=[10, 20])
    second = fitter(curve_data, sequence_lengths=[10, 20])
    assert first.sequence_lengths == [10, 20] and first.latent_dim == 1
    torch.testing.assert_close(first.Z, second.Z, rtol=0, atol=0)
    assert first.priors[0] is not second.priors[0]
    with pytest.raises(TypeError, match="mapping"):
        LatentSpaceFitter(trainer=[("max_steps", 3)])


def test_gplvm_module_scales_exactly_the_hyperparameters(curve_data) -> None:
    """Kernel and prior ``raw_*`` parameters get the scale; latents keep 1; Adam ignores it."""
    model = GPLVM(curve_data, 2, prior=DynamicsPrior(), sequence_lengths=[len(curve_data)])
    optimizer = GPLVMLitModule(model, hyperparameter_scale=3.0).configure_optimizers()
    sizes = {name: p.numel() for name, p in model.named_parameters()}
    expected = torch.cat([
        torch.full((size,), 3.0 if name.rsplit(".", 1)[-1].startswith("raw_") else 1.0,
                   dtype=torch.float64)
        for name, size in sizes.items()
    ])
    assert sum(name.rsplit(".", 1)[-1].startswith("raw_") for name in sizes) == 7
    assert torch.equal(optimizer._scale, expected)
    assert GPLVMLitModule(model).configure_optimizers()._scale is None  # default: off
    adam = GPLVMLitModule(model, optimizer=functools.partial(torch.optim.Adam, lr=1e-2))
    assert isinstance(adam.configure_optimizers(), torch.optim.Adam)


def test_a_capped_fit_warns_and_a_converged_one_does_not(curve_data, recwarn) -> None:
    with pytest.warns(UserWarning, match="stopped at max_steps=2 before"):
        fit_gplvm(GPLVM(curve_data, 1), max_steps=2)
    recwarn.clear()
    fit_gplvm(GPLVM(curve_data, 1), max_steps=500)  # plateaus long before 500 steps
    assert not [w for w in recwarn if "max_steps" in str(w.message)]


def test_progress_is_logged_without_a_terminal_and_threads_are_restored(curve_data,
                                                                         caplog) -> None:
    import logging

    from motionlatent.threads import num_threads

    with num_threads(2), caplog.at_level(logging.INFO):  # pytest's stderr is no terminal
        seen = []
        fit_gplvm(GPLVM(curve_data, 1), max_steps=2, name="curve fit",
                  callbacks=[_ThreadProbe(seen)])
        assert torch.get_num_threads() == 2
    assert seen == [1]  # "auto": one thread for 30 points
    assert any(r.getMessage().startswith("curve fit: started") for r in caplog.records)


class _ThreadProbe(Callback):
    """Records torch's thread count when a fit starts."""

    def __init__(self, seen: list[int]) -> None:
        self.seen = seen

    def on_train_start(self, trainer, pl_module) -> None:
        self.seen.append(torch.get_num_threads())
