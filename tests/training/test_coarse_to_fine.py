"""Coarse-to-fine fits: fit_gplvm(coarse_stride=k), coarse_copy, initialise_from_coarse."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.gplvm import (
    GPLVM,
    DynamicsPrior,
    KernelBackConstraint,
    SparseGPLVM,
    StochasticSparseGPLVM,
)
from motionlatent.training import (
    COARSE_OPTIMIZER,
    CompactLBFGS,
    coarse_copy,
    fit_gplvm,
    initialise_from_coarse,
)


def _sequences(num_sequences: int = 12, length: int = 40, data_dim: int = 8) -> torch.Tensor:
    """``(num_sequences * length, data_dim)``: arcs of varying radius through a fixed map."""
    g = torch.Generator().manual_seed(0)
    mixing = torch.randn(4, data_dim, generator=g, dtype=torch.float64)
    t = torch.linspace(0, 1.6 * math.pi, length, dtype=torch.float64)
    rows = []
    for s in range(num_sequences):
        radius = 1.0 + 0.1 * s
        features = torch.stack([radius * t.cos(), radius * t.sin(), (2 * t).sin(),
                                torch.full_like(t, radius)], dim=1)
        rows.append(features @ mixing)
    Y = torch.cat(rows)
    return Y + 0.01 * torch.randn(Y.shape, generator=g, dtype=torch.float64)


def _exact_nll(Z, Y, b1, b2, b3) -> float:
    """``-log N(Y | 0, K + b3 I)`` column by column, through torch.distributions."""
    K = b1 * torch.exp(-torch.cdist(Z, Z).pow(2) / (2 * b2**2)) + b3 * torch.eye(Z.shape[0],
                                                                               dtype=Z.dtype)
    normal = torch.distributions.MultivariateNormal(torch.zeros(Z.shape[0], dtype=Z.dtype), K)
    return -float(sum(normal.log_prob(Y[:, d]) for d in range(Y.shape[1])))


def test_coarse_copy_keeps_every_kth_point_of_each_sequence_in_the_models_units() -> None:
    Y = _sequences(num_sequences=3, length=10)
    model = GPLVM(Y, 2, sequence_lengths=[10, 10, 10], scale_data=True, noise_variance=0.05)
    coarse, index = coarse_copy(model, 4)
    assert index.tolist() == [0, 4, 8, 10, 14, 18, 20, 24, 28]
    assert coarse.sequence_lengths == [3, 3, 3]
    with torch.no_grad():
        # The full model's normalisation, not the subset's own (whose mean differs).
        torch.testing.assert_close(coarse.Y, model.Y[index], rtol=0, atol=0)
        torch.testing.assert_close(coarse.Z, model.Z[index], rtol=0, atol=0)
        expected = _exact_nll(model.Z[index], model.Y[index], float(model.signal_variance),
                              float(model.lengthscale), float(model.noise_variance))
        assert float(coarse.nll()) == pytest.approx(expected, rel=1e-10)
        reconstructed = coarse.reconstruct()
    # reconstruct() answers in data units, the same as the full model's data rows.
    assert reconstructed.shape == (9, Y.shape[1])
    torch.testing.assert_close(coarse.Y * coarse.data_scale + coarse.data_mean, Y[index])


def test_coarse_copy_of_a_sparse_model_keeps_its_inducing_inputs_and_options() -> None:
    model = SparseGPLVM(_sequences(), 2, num_inducing=15, approximation="dtc", jitter=1e-5)
    coarse, index = coarse_copy(model, 5)
    assert type(coarse) is SparseGPLVM and coarse.num_data == 96 == index.numel()
    assert coarse.sparse_options == model.sparse_options
    for name, parameter in model.named_parameters():
        if name != "latents":
            torch.testing.assert_close(coarse.get_parameter(name), parameter, rtol=0, atol=0)


def test_initialise_from_coarse_takes_the_nearest_coarse_latent_and_the_hyperparameters():
    model = SparseGPLVM(_sequences(), 2, num_inducing=15)
    coarse, index = coarse_copy(model, 4)
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():  # a "fitted" coarse model: arbitrary latents and parameters
        coarse.latents.copy_(torch.randn(coarse.latents.shape, generator=g, dtype=torch.float64))
        coarse.inducing.add_(0.3)
        coarse.raw_lengthscale.add_(0.2)
        coarse.raw_noise_variance.sub_(1.0)
    initialise_from_coarse(model, coarse, index)
    Z, Zc = model.Z.detach(), coarse.Z.detach()
    torch.testing.assert_close(Z[index], Zc, rtol=0, atol=0)
    for row in range(model.num_data):  # brute force, one row at a time
        distances = ((coarse.Y - model.Y[row]) ** 2).sum(dim=1)
        torch.testing.assert_close(Z[row], Zc[int(distances.argmin())], rtol=0, atol=0)
    for name, parameter in coarse.named_parameters():
        if name != "latents":
            torch.testing.assert_close(model.get_parameter(name), parameter, rtol=0, atol=0)


def _perturbed(model: SparseGPLVM, seed: int = 1) -> SparseGPLVM:
    """``model`` with arbitrary latents and hyperparameters: a stand-in for a fitted one."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        model.latents.copy_(torch.randn(model.latents.shape, generator=g, dtype=torch.float64))
        model.inducing.add_(0.3)
        model.raw_lengthscale.add_(0.2)
        model.raw_noise_variance.sub_(1.0)
    return model


def test_a_stochastic_model_started_from_a_collapsed_fit_predicts_as_it_does() -> None:
    # The "coarse" model is a collapsed SparseGPLVM on all the rows: every point is its own
    # nearest neighbour, so the stochastic model gets the same state and, with q(u) at the
    # collapsed optimum, the same posterior mean and bound.
    Y = _sequences()
    source = _perturbed(SparseGPLVM(Y, 2, num_inducing=15, scale_data=True))
    model = StochasticSparseGPLVM(Y, 2, num_inducing=15, batch_size=50, scale_data=True)
    with torch.no_grad():  # they start apart
        assert float(model.nll()) != pytest.approx(float(source.nll()), rel=1e-3)
    initialise_from_coarse(model, source, torch.arange(source.num_data))
    with torch.no_grad():
        torch.testing.assert_close(model.Z, source.Z, rtol=0, atol=0)
        torch.testing.assert_close(model.reconstruct(), source.reconstruct(), rtol=1e-10,
                                   atol=1e-10)
        assert float(model.nll()) == pytest.approx(float(source.nll()), rel=1e-10)


def test_a_stochastic_model_starts_from_a_coarse_collapsed_copy() -> None:
    Y = _sequences()
    full = SparseGPLVM(Y, 2, num_inducing=15)
    coarse, index = coarse_copy(full, 4)
    _perturbed(coarse)
    model = StochasticSparseGPLVM(Y, 2, num_inducing=15, batch_size=50)
    initialise_from_coarse(model, coarse, index)
    expected = initialise_from_coarse(SparseGPLVM(Y, 2, num_inducing=15), coarse, index)
    with torch.no_grad():  # the same latents and parameters as a collapsed model gets
        for name, parameter in expected.named_parameters():
            torch.testing.assert_close(model.get_parameter(name), parameter, rtol=0, atol=0)
        assert float(model.nll()) == pytest.approx(float(expected.nll()), rel=1e-10)


def test_initialise_from_coarse_rejects_a_model_of_another_class() -> None:
    Y = _sequences()
    coarse, index = coarse_copy(GPLVM(Y, 2), 4)
    with pytest.raises(ValueError, match="coarse must be a StochasticSparseGPLVM .* got a GPLVM"):
        initialise_from_coarse(StochasticSparseGPLVM(Y, 2, num_inducing=15, batch_size=50),
                               coarse, index)


def test_coarse_to_fine_is_ahead_at_equal_full_evaluations_and_ends_no_worse():
    """From the same PCA start: after two trainer steps on the full model (up to 40 L-BFGS
    iterations) the coarse-started fit has the lower bound; at the plateau (relative
    change < 1e-7) its bound is no more than 1 % above the plain fit's. The two need not
    find the same optimum: here the coarse start's is 2.5 % lower, on 12 sequences of 40
    frames (M = 20, stride 4) it was 0.3 % higher."""
    Y = _sequences(num_sequences=8, length=30)

    def fit(max_steps: int, **options) -> float:
        model = SparseGPLVM(Y, 2, num_inducing=15, sequence_lengths=[30] * 8)
        fit_gplvm(model, max_steps=max_steps, min_rel_delta=1e-7, num_threads=1,
                  enable_progress_bar=False, **options)
        return float(model.nll().detach())

    with pytest.warns(UserWarning, match="max_steps"):
        early_plain, early_staged = fit(2), fit(2, coarse_stride=3)
    assert early_staged < early_plain
    plain, staged = fit(300), fit(300, coarse_stride=3)
    assert staged < plain + 0.01 * abs(plain)


def test_fit_coarse_stride_with_a_prior_fits_the_full_model() -> None:
    model = GPLVM(_sequences(num_sequences=4, length=20), 2, sequence_lengths=[20] * 4,
                  prior=DynamicsPrior())
    start = float(model.nll().detach())
    with pytest.warns(UserWarning, match="max_steps"):
        fit_gplvm(model, coarse_stride=2, max_steps=5, enable_progress_bar=False)
    assert float(model.nll().detach()) < start


@pytest.mark.parametrize(
    "make, stride, match",
    [
        (lambda Y: GPLVM(Y, 2), 1, "stride must be an integer >= 2"),
        (lambda Y: SparseGPLVM(Y, 2, num_inducing=100), 5, "fewer than the 100 inducing"),
        (lambda Y: GPLVM(Y, 2, back_constraint=KernelBackConstraint()), 2, "back-constrained"),
        (lambda Y: StochasticSparseGPLVM(Y, 2, num_inducing=10, batch_size=50), 2,
         "GPLVM or SparseGPLVM, got StochasticSparseGPLVM"),
    ],
)
def test_coarse_copy_rejects_what_it_cannot_copy(make, stride, match) -> None:
    with pytest.raises(ValueError, match=match):
        coarse_copy(make(_sequences()), stride)


def test_coarse_stride_and_a_checkpoint_exclude_each_other(tmp_path) -> None:
    with pytest.raises(ValueError, match="coarse_stride and ckpt_path"):
        fit_gplvm(GPLVM(_sequences(), 2), coarse_stride=2, ckpt_path=str(tmp_path / "x.ckpt"))
    with pytest.raises(ValueError, match="coarse_stride must be an integer >= 2"):
        fit_gplvm(GPLVM(_sequences(), 2), coarse_stride=0)


def test_coarse_min_rel_delta_sets_the_coarse_fits_plateau_test(caplog) -> None:
    """With a threshold of 1 every coarse step after the first (which has nothing to be
    compared with) counts as a plateau: it stops after 1 + ``patience`` = 4 steps, while
    the full fit runs to its own test."""
    model = SparseGPLVM(_sequences(num_sequences=8, length=30), 2, num_inducing=15)
    with caplog.at_level("INFO", logger="motionlatent.training.fit"):
        fit_gplvm(model, coarse_stride=3, coarse_min_rel_delta=1.0, min_rel_delta=1e-6,
                  max_steps=300, num_threads=1, enable_progress_bar=False)
    coarse_line, full_line = [r.getMessage() for r in caplog.records
                              if r.getMessage().startswith("GPLVM (N=")]
    assert coarse_line.startswith("GPLVM (N=80,") and "after 4 steps" in coarse_line
    assert full_line.startswith("GPLVM (N=240,") and "after 4 steps" not in full_line


def test_a_coarse_copy_of_a_coarse_copy_is_the_coarse_copy_of_the_product_stride() -> None:
    """What multi-level ``coarse_stride`` relies on: every 3rd point of the stride-2 copy's
    sequences are the model's every 6th, with the same latents and data."""
    Y = _sequences(num_sequences=5, length=31)
    model = SparseGPLVM(Y, 2, num_inducing=10, sequence_lengths=[31] * 5)
    middle, index2 = coarse_copy(model, 2)
    inner, index3 = coarse_copy(middle, 3)
    direct, index6 = coarse_copy(model, 6)
    assert index2[index3].tolist() == index6.tolist()
    assert inner.sequence_lengths == direct.sequence_lengths == [6] * 5
    with torch.no_grad():
        torch.testing.assert_close(inner.Y, direct.Y, rtol=0, atol=0)
        torch.testing.assert_close(inner.Z, direct.Z, rtol=0, atol=0)


def test_multi_level_coarse_stride_is_single_levels_repeated(caplog) -> None:
    """``coarse_stride=(6, 2)`` fits every 6th point, then every 2nd from it, then all:
    the same as a stride-2 copy fitted with ``coarse_stride=3`` and the full model started
    from it (L-BFGS is deterministic, so the results agree to rounding)."""
    Y = _sequences(num_sequences=8, length=30)
    options = dict(max_steps=300, min_rel_delta=1e-7, num_threads=1, enable_progress_bar=False)

    def model() -> SparseGPLVM:
        return SparseGPLVM(Y, 2, num_inducing=15, sequence_lengths=[30] * 8)

    with caplog.at_level("INFO", logger="motionlatent.training.fit"):
        staged = fit_gplvm(model(), coarse_stride=(6, 2), **options)
    fits = [r.getMessage() for r in caplog.records if r.getMessage().startswith("GPLVM (N=")]
    assert [line.split(",")[0] for line in fits] == ["GPLVM (N=40", "GPLVM (N=120",
                                                     "GPLVM (N=240"]
    manual = model()
    middle, index = coarse_copy(manual, 2)
    # A coarse level is fitted by COARSE_OPTIMIZER: the middle level too, here by hand.
    fit_gplvm(middle, coarse_stride=3, optimizer=COARSE_OPTIMIZER, **options)
    fit_gplvm(initialise_from_coarse(manual, middle, index), **options)
    with torch.no_grad():
        torch.testing.assert_close(staged.Z, manual.Z, rtol=1e-6, atol=1e-8)
        assert float(staged.nll()) == pytest.approx(float(manual.nll()), rel=1e-9)


@pytest.mark.parametrize(
    "levels, match",
    [
        ((), "non-empty sequence"),
        ((10, 3), "each a multiple of the next"),
        ((2, 10), "levels must decrease"),
        ((4, 4), "levels must decrease"),
        ((10, 1), "coarse_stride must be an integer >= 2, got 1"),
        ((10, 2.5), "coarse_stride must be an integer >= 2, got 2.5"),
        ("10", "coarse_stride must be an integer >= 2, got '10'"),
        # 480 points as one sequence: every 40th is 12, fewer than the 15 inducing inputs;
        # named as given, not as the stride-2 copy's stride 20.
        ((40, 2), "coarse_stride = 40 keeps 12 of 480 points, fewer than the 15 inducing"),
    ],
)
def test_bad_coarse_levels_are_rejected_before_any_fit(levels, match) -> None:
    model = SparseGPLVM(_sequences(), 2, num_inducing=15)
    start = model.Z.detach().clone()
    with pytest.raises(ValueError, match=match):
        fit_gplvm(model, coarse_stride=levels, enable_progress_bar=False)
    torch.testing.assert_close(model.Z.detach(), start, rtol=0, atol=0)


def test_coarse_levels_use_the_dense_inverse_hessian_where_it_is_the_cheaper(monkeypatch):
    """``optimizer=None``: the coarse levels get ``COARSE_OPTIMIZER`` ("auto": dense up to
    ``DENSE_MAX_PARAMETERS_PER_PAIR`` parameters per pair), the full fit the compact
    default. With a history of 113 pairs: the 40-point level (40 * 2 + 15 * 2 + 3 = 113
    parameters) is dense, the 120-point one (273) and the full fit compact."""
    import functools

    from motionlatent.training import default_optimizer, fit

    used: list = []
    for name, form in (("_inverse_hessian_times", "compact"),
                       ("_dense_inverse_hessian_times", "dense")):
        original = getattr(CompactLBFGS, name)

        def counted(*args, _original=original, _form=form, **kwargs):
            used.append((_form, args[1].numel()))
            return _original(*args, **kwargs)

        monkeypatch.setattr(CompactLBFGS, name, staticmethod(counted))
    monkeypatch.setattr(fit, "COARSE_OPTIMIZER",
                        functools.partial(default_optimizer, inverse_hessian="auto",
                                          history_size=113))
    model = SparseGPLVM(_sequences(num_sequences=8, length=30), 2, num_inducing=15,
                        sequence_lengths=[30] * 8)
    with pytest.warns(UserWarning, match="max_steps"):
        fit_gplvm(model, coarse_stride=(6, 2), max_steps=2, num_threads=1,
                  enable_progress_bar=False)
    forms = {n: {form for form, size in used if size == n} for _, n in used}
    assert forms == {113: {"dense"}, 273: {"compact"}, 513: {"compact"}}
