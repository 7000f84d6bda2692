"""The GPLVM module: its NLL, gradients, predictions, projection, learning and validation."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from torch import nn
from torch.autograd import gradcheck
from torch.func import functional_call

from motionlatent.gplvm import (
    GPLVM,
    DynamicsPrior,
    GaussianPrior,
    KernelBackConstraint,
    init_pca,
    neighbour_preservation,
    nmse,
)
from motionlatent.training import fit_gplvm


class _NLL(nn.Module):
    """Makes ``model.nll`` the forward of a module, for ``functional_call``."""

    def __init__(self, model: GPLVM, include_prior: bool = True) -> None:
        super().__init__()
        self.model = model
        self.include_prior = include_prior

    def forward(self) -> torch.Tensor:
        return self.model.nll(include_prior=self.include_prior)


def gradcheck_parameters(model: GPLVM, include_prior: bool = True) -> bool:
    """Gradcheck of nll w.r.t. every parameter of ``model`` (latents, raw_*, priors)."""
    wrapper = _NLL(model, include_prior)
    names, values = zip(  # noqa: B905 (unzipping)
        *[
            (f"model.{n}", p.detach().clone().requires_grad_(True))
            for n, p in model.named_parameters()
        ]
    )

    def nll(*params: torch.Tensor) -> torch.Tensor:
        return functional_call(wrapper, dict(zip(names, params, strict=True)), ())

    return gradcheck(nll, values)


def numpy_reference(model: GPLVM) -> dict[str, np.ndarray]:
    """K, K^-1 Y and friends from the model's hyperparameters, in numpy."""
    Z = model.Z.detach().numpy()
    Y = model.Y.numpy()
    b1, b2, b3 = (
        v.item() for v in (model.signal_variance, model.lengthscale, model.noise_variance)
    )
    sq = ((Z[:, None, :] - Z[None, :, :]) ** 2).sum(-1)
    K_f = b1 * np.exp(-sq / (2 * b2**2))
    return {
        "Z": Z,
        "Y": Y,
        "b1": b1,
        "b2": b2,
        "b3": b3,
        "K_f": K_f,
        "K": K_f + b3 * np.eye(len(Z)),
    }


def test_nll_is_methods_formula(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2)
    ref = numpy_reference(model)
    N, D = ref["Y"].shape
    _, logdet = np.linalg.slogdet(ref["K"])
    expected = (
        0.5 * D * logdet
        + 0.5 * np.trace(np.linalg.solve(ref["K"], ref["Y"] @ ref["Y"].T))
        + (0.5 * N * D * np.log(2 * np.pi))
    )
    assert model.nll().item() == pytest.approx(expected, rel=1e-12)
    # The model's Y is the centred data (the zero-mean GP of the paper).
    torch.testing.assert_close(model.Y, small_data - small_data.mean(0))


def test_gradcheck_latents_and_every_hyperparameter(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2, lengthscale=0.9, noise_variance=0.05)
    assert {n for n, _ in model.named_parameters()} == {
        "latents",
        "raw_signal_variance",
        "raw_lengthscale",
        "raw_noise_variance",
    }
    assert gradcheck_parameters(model)


def test_gradcheck_with_priors_and_back_constraint(small_data: torch.Tensor) -> None:
    model = GPLVM(
        small_data,
        2,
        prior=[GaussianPrior(2.0), DynamicsPrior()],
        sequence_lengths=[5, 7],
        noise_variance=0.05,
    )
    assert any(n.startswith("priors.1.raw_") for n, _ in model.named_parameters())
    assert gradcheck_parameters(model)
    constrained = GPLVM(
        small_data, 2, back_constraint=KernelBackConstraint(lengthscale=1.0), noise_variance=0.05
    )
    assert "back_constraint.weights" in dict(constrained.named_parameters())
    assert gradcheck_parameters(constrained)


def test_nll_and_gradient_match_autograd(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2, lengthscale=0.9, noise_variance=0.05)
    assert model.has_closed_form_gradient
    value, gradients = model.nll_and_gradient()
    loss = model.nll()
    loss.backward()
    assert value.item() == loss.item()
    assert set(gradients) == set(model.parameters())
    for parameter in model.parameters():
        torch.testing.assert_close(gradients[parameter], parameter.grad, rtol=1e-12, atol=0.0)
        assert gradients[parameter].shape == parameter.shape
        assert not gradients[parameter].requires_grad
    for other in (GPLVM(small_data, 2, prior=GaussianPrior(1.0)),
                  GPLVM(small_data, 2, back_constraint=KernelBackConstraint(lengthscale=1.0))):
        assert not other.has_closed_form_gradient
        with pytest.raises(ValueError, match="nll\\(\\).backward"):
            other.nll_and_gradient()


def test_nll_without_prior_is_the_likelihood_term(small_data: torch.Tensor) -> None:
    plain = GPLVM(small_data, 2)
    with_prior = GPLVM(small_data, 2, prior=GaussianPrior(0.5))
    Z = with_prior.Z.detach()
    expected_prior = 0.5 * float(Z.pow(2).sum()) / 0.5 + 0.5 * Z.numel() * np.log(2 * np.pi * 0.5)
    assert with_prior.nll(include_prior=False).item() == pytest.approx(plain.nll().item())
    assert with_prior.nll().item() == pytest.approx(plain.nll().item() + expected_prior)


def test_predict_matches_gp_posterior_formulas(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2, noise_variance=0.02)
    ref = numpy_reference(model)
    Z_new = np.array([[0.1, -0.2], [1.5, 0.3], [-3.0, 4.0]])
    sq = ((Z_new[:, None, :] - ref["Z"][None]) ** 2).sum(-1)
    k_star = ref["b1"] * np.exp(-sq / (2 * ref["b2"] ** 2))
    mean = k_star @ np.linalg.solve(ref["K"], ref["Y"]) + small_data.mean(0).numpy()
    var = ref["b1"] - np.einsum("mn,nm->m", k_star, np.linalg.solve(ref["K"], k_star.T))
    got_mean, got_var = model.predict(torch.tensor(Z_new))
    np.testing.assert_allclose(got_mean.detach().numpy(), mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(got_var.detach().numpy(), var, rtol=1e-9, atol=1e-12)


def test_reconstruct_is_the_posterior_mean_at_the_training_latents(
    small_data: torch.Tensor,
) -> None:
    model = GPLVM(small_data, 2, scale_data=True, noise_variance=0.05)
    mean, _ = model.predict(model.Z)
    torch.testing.assert_close(model.reconstruct(), mean, rtol=1e-10, atol=1e-10)
    ref = numpy_reference(model)
    expected = ref["K_f"] @ np.linalg.solve(ref["K"], ref["Y"])
    expected = expected * small_data.std(0, correction=0).numpy() + small_data.mean(0).numpy()
    np.testing.assert_allclose(
        model.reconstruct().detach().numpy(), expected, rtol=1e-9, atol=1e-10
    )


def test_predict_batch_shapes_dtype_and_gradient(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2)
    Z = torch.randn(4, 5, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    mean, var = model.predict(Z)
    assert mean.shape == (4, 5, 3) and var.shape == (4, 5)
    flat_mean, flat_var = model.predict(Z.reshape(-1, 2))
    torch.testing.assert_close(mean.reshape(-1, 3), flat_mean)
    torch.testing.assert_close(var.reshape(-1), flat_var)
    mean32, var32 = model.predict(Z.float())
    assert mean32.dtype == var32.dtype == torch.float32
    Z_new = Z[0].clone().requires_grad_(True)
    assert gradcheck(lambda z: model.predict(z)[0].sum() + model.predict(z)[1].sum(), (Z_new,))


def test_confidence_is_one_at_data_and_zero_far_away(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2, noise_variance=1e-4)
    near = model.confidence(model.Z.detach())
    far = model.confidence(torch.full((3, 2), 100.0, dtype=torch.float64))
    assert bool((near > 0.99).all()) and bool((far.abs() < 1e-12).all())
    grid = model.confidence(torch.randn(50, 2, dtype=torch.float64))
    assert bool(((grid >= 0) & (grid <= 1)).all())


@pytest.mark.slow
def test_learning_a_2d_manifold_in_6d(cylinder_data: torch.Tensor) -> None:
    model = GPLVM(cylinder_data, 2)
    before = neighbour_preservation(cylinder_data, model.Z.detach()).mean()
    fit_gplvm(model, max_steps=30)
    with torch.no_grad():
        error = nmse(model.reconstruct(), cylinder_data)
    assert float(error) < 1e-4
    # Neighbourhoods, checked independently of the library: of each point's 5 nearest data
    # neighbours, the fraction among its 10 nearest latent neighbours.
    Y, Z = cylinder_data.numpy(), model.Z.detach().numpy()

    def nearest(X: np.ndarray, k: int) -> np.ndarray:
        d = ((X[:, None] - X[None]) ** 2).sum(-1)
        np.fill_diagonal(d, np.inf)
        return np.argsort(d, axis=1)[:, :k]

    data_nn, latent_nn = nearest(Y, 5), nearest(Z, 10)
    kept = np.mean([np.isin(data_nn[i], latent_nn[i]).mean() for i in range(len(Y))])
    assert kept >= 0.9
    # ... which the PCA initialisation did not achieve: the GPLVM did the work.
    assert float(before) < 0.85


def test_project_recovers_latents_of_model_generated_points(spiral_data) -> None:
    t, Y = spiral_data
    model = GPLVM(Y, 1, Z_init=t[:, None] * 4)
    fit_gplvm(model, max_steps=20)
    Z = model.Z.detach()
    # Points between training latents, generated by the model's own mean mapping.
    Z_true = 0.5 * (Z[10:40:5] + Z[11:41:5])
    Y_new, _ = model.predict(Z_true)
    Z_found = model.project(Y_new.detach())
    assert Z_found.shape == Z_true.shape and not Z_found.requires_grad
    torch.testing.assert_close(Z_found, Z_true, rtol=0, atol=1e-4)


def test_state_dict_and_pickle_round_trip(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2, prior=DynamicsPrior(), sequence_lengths=[6, 6])
    clone = pickle.loads(pickle.dumps(model))
    Z = torch.randn(5, 2, dtype=torch.float64)
    torch.testing.assert_close(clone.predict(Z)[0], model.predict(Z)[0], rtol=0, atol=0)
    assert clone.nll().item() == model.nll().item()
    other = GPLVM(small_data * 2, 2, prior=DynamicsPrior(), sequence_lengths=[6, 6])
    other.load_state_dict(model.state_dict())
    assert other.nll().item() == model.nll().item()


def test_priors_are_copied_per_model(small_data: torch.Tensor) -> None:
    prior = DynamicsPrior()
    first, second = GPLVM(small_data, 2, prior=prior), GPLVM(small_data, 2, prior=prior)
    assert first.priors[0] is not prior and first.priors[0] is not second.priors[0]


def test_default_hyperparameters_follow_the_data(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data * 10, 2)
    variance = float((small_data * 10).var(0, correction=0).mean())
    assert model.signal_variance.item() == pytest.approx(variance)
    assert model.noise_variance.item() == pytest.approx(0.01 * variance)
    assert model.min_noise_variance.item() == pytest.approx(1e-5 * variance)
    assert model.Z.dtype == torch.float64


@pytest.mark.parametrize(
    ("Y", "kwargs", "error", "match"),
    [
        (torch.tensor([[0.0, float("nan")], [1.0, 2.0], [3.0, 1.0]]), {}, ValueError, "NaN"),
        (torch.tensor([[0.0, float("inf")], [1.0, 2.0], [3.0, 1.0]]), {}, ValueError, "NaN/inf"),
        (torch.randn(2, 3), {}, ValueError, "N = 2 <= latent_dim = 2"),
        (torch.randn(5), {}, ValueError, r"shape \(N, D\)"),
        (torch.randn(5, 3, 2), {}, ValueError, r"shape \(N, D\)"),
        (
            torch.randn(6, 3),
            {"Z_init": torch.zeros(5, 2)},
            ValueError,
            r"Z_init must have shape \(6, 2\)",
        ),
        (torch.randn(6, 3), {"Z_init": torch.full((6, 2), float("nan"))}, ValueError, "NaN"),
        (torch.randn(6, 3), {"latent_dim": 0}, ValueError, "latent_dim"),
        (torch.randn(6, 3), {"sequence_lengths": [3, 2]}, ValueError, "sum"),
        (torch.randn(6, 3), {"lengthscale": -1.0}, ValueError, "lengthscale"),
        (torch.randn(6, 3), {"prior": "gaussian"}, TypeError, "LatentPrior"),
        (torch.randn(6, 3), {"back_constraint": GaussianPrior()}, TypeError, "BackConstraint"),
        (torch.ones(6, 3), {}, ValueError, "constant"),
        ("not data", {}, TypeError, "Y"),
    ],
)
def test_bad_inputs_raise(Y, kwargs, error, match) -> None:
    kwargs = {"latent_dim": 2, **kwargs}
    with pytest.raises(error, match=match):
        GPLVM(Y, **kwargs)


def test_bad_prediction_inputs_raise(small_data: torch.Tensor) -> None:
    model = GPLVM(small_data, 2)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        model.predict(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="NaN"):
        model.confidence(torch.tensor([[0.0, float("nan")]]))
    with pytest.raises(ValueError, match=r"Y_new must have shape \(N, 3\)"):
        model.project(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="NaN"):
        model.project(torch.full((1, 3), float("inf")))


def test_init_function_receives_normalised_data(small_data: torch.Tensor) -> None:
    seen = {}

    def init(Y: torch.Tensor, latent_dim: int) -> torch.Tensor:
        seen["Y"], seen["q"] = Y, latent_dim
        return init_pca(Y, latent_dim)

    model = GPLVM(small_data + 5.0, 2, Z_init=init, scale_data=True)
    assert seen["q"] == 2
    torch.testing.assert_close(seen["Y"].std(0, correction=0), torch.ones(3, dtype=torch.float64))
    torch.testing.assert_close(model.Z.detach(), init_pca(model.Y, 2))
