"""Latent priors (Gaussian, GPDM dynamics) and back-constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from helpers.stats import spearman
from motionlatent.gplvm import (
    GPLVM,
    DynamicsPrior,
    GaussianPrior,
    KernelBackConstraint,
    sequence_slices,
)
from motionlatent.training import fit_gplvm



def test_gaussian_prior_value() -> None:
    Z = torch.tensor([[1.0, -2.0], [0.5, 0.0], [0.0, 3.0]], dtype=torch.float64)
    expected = 0.5 * (1 + 4 + 0.25 + 9) / 2.0 + 0.5 * 6 * math.log(2 * math.pi * 2.0)
    assert GaussianPrior(2.0).nll(Z).item() == pytest.approx(expected, rel=1e-14)
    assert GaussianPrior(2.0).config == {
        "_target_": "motionlatent.gplvm.GaussianPrior",
        "variance": 2.0,
    }
    with pytest.raises(ValueError, match="variance"):
        GaussianPrior(0.0)


def test_dynamics_prior_matches_gpdm_formula_with_sequence_boundaries() -> None:
    g = torch.Generator().manual_seed(0)
    Z = torch.randn(7, 2, generator=g, dtype=torch.float64)
    lengths = [3, 4]
    prior = DynamicsPrior(
        signal_variance=0.8,
        lengthscale=1.3,
        linear_variance=0.2,
        noise_variance=0.05,
        weight=2.0,
        start_variance=1.5,
    )
    # Transitions (0->1, 1->2) and (3->4, 4->5, 5->6): none crosses the boundary 2 | 3.
    Z_in, Z_out = Z[[0, 1, 3, 4, 5]].numpy(), Z[[1, 2, 4, 5, 6]].numpy()
    sq = ((Z_in[:, None] - Z_in[None]) ** 2).sum(-1)
    K = 0.8 * np.exp(-sq / (2 * 1.3**2)) + 0.2 * Z_in @ Z_in.T + 0.05 * np.eye(5)
    _, logdet = np.linalg.slogdet(K)
    dynamics = (
        0.5 * 2 * logdet
        + 0.5 * np.trace(np.linalg.solve(K, Z_out @ Z_out.T))
        + (0.5 * 5 * 2 * np.log(2 * np.pi))
    )
    starts = Z[[0, 3]].numpy()
    start = 0.5 * (starts**2).sum() / 1.5 + 0.5 * 4 * np.log(2 * np.pi * 1.5)
    assert prior.nll(Z, lengths).item() == pytest.approx(2.0 * dynamics + start, rel=1e-12)
    Z_in_t, Z_out_t = prior.transitions(Z, lengths)
    torch.testing.assert_close(Z_in_t.numpy(), Z_in)
    torch.testing.assert_close(Z_out_t.numpy(), Z_out)


def test_dynamics_prior_validation() -> None:
    with pytest.raises(ValueError, match=">= 2 points"):
        DynamicsPrior().nll(torch.zeros(4, 2), [3, 1])
    with pytest.raises(ValueError, match="noise_variance"):
        DynamicsPrior(noise_variance=-1.0)
    with pytest.raises(ValueError, match="sum"):
        sequence_slices(5, [2, 2])
    assert sequence_slices(5, None) == [slice(0, 5)]
    assert sequence_slices(5, [2, 3]) == [slice(0, 2), slice(2, 5)]


def _three_noisy_loops(num_steps: int = 40) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    loops = []
    for k in range(3):
        phase = torch.linspace(0, 2 * math.pi, num_steps, dtype=torch.float64)
        h = 0.5 * k
        Y = torch.stack(
            [
                torch.cos(phase) * (1 + h),
                torch.sin(phase),
                0.5 * torch.sin(2 * phase),
                h + 0 * phase,
                torch.cos(phase + h),
                0.3 * torch.sin(3 * phase),
            ],
            1,
        )
        loops.append(Y + 0.05 * torch.randn(Y.shape, generator=g, dtype=torch.float64))
    return torch.cat(loops)


def _step_over_spread(Z: torch.Tensor, num_sequences: int) -> float:
    """Mean distance between consecutive latents over the mean distance from the centroid."""
    seq = Z.reshape(num_sequences, -1, Z.shape[-1])
    steps = (seq[:, 1:] - seq[:, :-1]).norm(dim=-1).mean()
    return float(steps / (Z - Z.mean(0)).norm(dim=-1).mean())


@pytest.mark.slow
def test_dynamics_prior_draws_consecutive_latents_together() -> None:
    Y = _three_noisy_loops(40)
    lengths = [40] * 3
    plain = fit_gplvm(GPLVM(Y, 2, sequence_lengths=lengths), max_steps=10)
    gpdm = fit_gplvm(GPLVM(Y, 2, sequence_lengths=lengths, prior=DynamicsPrior()), max_steps=10)
    # Relative to the size of the latent cloud, so a mere shrinking would not count.
    assert _step_over_spread(gpdm.Z.detach(), 3) < 0.95 * _step_over_spread(plain.Z.detach(), 3)


@pytest.mark.slow
def test_back_constraint_keeps_a_curve_in_order(spiral_data) -> None:
    t, Y = spiral_data
    # A latent order scrambled locally (noise of ~6 point spacings): the free latents keep
    # the inversions; the kernel back-constraint z = g(y) is smooth in the data, so nearby
    # data stay nearby and the fitted latents are ordered along the curve.
    noise = 0.3 * torch.randn(
        len(t), 1, dtype=torch.float64, generator=torch.Generator().manual_seed(0)
    )
    Z_init = 3 * (t[:, None] - 0.5) + noise
    plain = fit_gplvm(GPLVM(Y, 1, Z_init=Z_init), max_steps=15)
    constrained = fit_gplvm(
        GPLVM(Y, 1, Z_init=Z_init, back_constraint=KernelBackConstraint()), max_steps=15
    )
    rho_plain = abs(spearman(plain.Z.detach().numpy()[:, 0], t.numpy()))
    rho_constrained = abs(spearman(constrained.Z.detach().numpy()[:, 0], t.numpy()))
    assert rho_constrained > 0.99
    assert rho_plain < 0.99


def test_back_constraint_initial_fit_and_mapping(spiral_data) -> None:
    _, Y = spiral_data
    Z_init = torch.linspace(-1, 1, len(Y), dtype=torch.float64)[:, None]
    model = GPLVM(Y, 1, Z_init=Z_init, back_constraint=KernelBackConstraint(ridge=1e-8))
    # g(Y) = K_Y (K_Y + ridge I)^-1 Z_init reproduces a smooth initialisation closely.
    torch.testing.assert_close(model.Z.detach(), Z_init, rtol=0, atol=1e-4)
    assert model.latents is None and "back_constraint.lengthscale" in model.state_dict()
    with pytest.raises(ValueError, match="ridge"):
        KernelBackConstraint(ridge=0.0)
