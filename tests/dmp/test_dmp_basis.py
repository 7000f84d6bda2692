"""Basis functions: normalisation, centres/widths as documented, periodicity, stability."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.dmp import GaussianBasis, VonMisesBasis


def test_gaussian_centres_are_the_phase_at_evenly_spaced_times():
    basis = GaussianBasis(num_basis=5, a_xi=4.0, overlap=0.5)
    u = torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0], dtype=torch.float64)
    torch.testing.assert_close(basis.centres, torch.exp(-4.0 * u))
    # Each Gaussian has fallen to `overlap` at its right neighbour's centre.
    c, h = basis.centres, basis.widths
    torch.testing.assert_close(
        torch.exp(-h[:-1] * (c[1:] - c[:-1]) ** 2), torch.full((4,), 0.5, dtype=torch.float64)
    )
    assert h[-1] == h[-2]


def test_gaussian_activations_match_the_formula_and_sum_to_one():
    basis = GaussianBasis(num_basis=7, a_xi=3.0, overlap=0.4)
    xi = torch.linspace(0.05, 1.0, 11, dtype=torch.float64)
    psi = torch.exp(-basis.widths * (xi[:, None] - basis.centres) ** 2)
    torch.testing.assert_close(basis(xi), psi / psi.sum(-1, keepdim=True))
    torch.testing.assert_close(basis(xi).sum(-1), torch.ones(11, dtype=torch.float64))


def test_gaussian_is_finite_far_from_every_centre():
    basis = GaussianBasis(num_basis=50, a_xi=4.6)
    # Every unnormalised Gaussian underflows at xi = 50; the softmax form stays a partition
    # of unity dominated by the nearest (widest) one.
    out = basis(torch.tensor([0.0, 1e-12, 50.0], dtype=torch.float64))
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out.sum(-1), torch.ones(3, dtype=torch.float64))
    assert torch.exp(-basis.widths * (50.0 - basis.centres) ** 2).max() == 0.0
    assert out[2, 0].item() == pytest.approx(1.0)


def test_von_mises_matches_the_formula_and_is_periodic():
    basis = VonMisesBasis(num_basis=8, overlap=0.5)
    torch.testing.assert_close(
        basis.centres, 2 * math.pi * torch.arange(8, dtype=torch.float64) / 8
    )
    phi = torch.linspace(-7.0, 7.0, 29, dtype=torch.float64)
    psi = torch.exp(-basis.widths * (1 - torch.cos(phi[:, None] - basis.centres)))
    torch.testing.assert_close(basis(phi), psi / psi.sum(-1, keepdim=True))
    torch.testing.assert_close(basis(phi + 2 * math.pi), basis(phi))
    # Width: a bump has fallen to `overlap` at its neighbour.
    h = basis.widths[0]
    assert torch.exp(-h * (1 - math.cos(2 * math.pi / 8))).item() == pytest.approx(0.5)


def test_follows_input_dtype():
    assert GaussianBasis(4, 2.0)(torch.rand(3)).dtype == torch.float32
    assert VonMisesBasis(4)(torch.rand(3, dtype=torch.float64)).dtype == torch.float64


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: GaussianBasis(1, 2.0), "num_basis"),
        (lambda: GaussianBasis(4, 0.0), "a_xi"),
        (lambda: GaussianBasis(4, 2.0, overlap=1.0), "overlap"),
        (lambda: VonMisesBasis(3, overlap=0.0), "overlap"),
        (lambda: VonMisesBasis(2.5), "num_basis"),
    ],
)
def test_rejects_bad_arguments(make, match):
    with pytest.raises(ValueError, match=match):
        make()
