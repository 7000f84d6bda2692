"""Normalised basis functions of the DMP forcing terms, fixed a priori (centres and widths).

Both bases return the *normalised* activations ``psi_i / sum_j psi_j``, computed as a
softmax of the log-activations so that points far from every centre (a discrete phase
long after the movement, where every Gaussian underflows) stay well defined.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from motionlatent.dmp.functional import HOST


def _check_basis_args(num_basis: int, overlap: float) -> None:
    if not isinstance(num_basis, int) or num_basis < 2:
        raise ValueError(f"num_basis must be an int >= 2, got {num_basis!r}")
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must lie in (0, 1), got {overlap!r}")


class GaussianBasis(nn.Module):
    """Gaussians in the discrete canonical variable ``xi``, evenly spaced in time.

    ``psi_i(xi) = exp(-h_i (xi - c_i)^2)`` with centres ``c_i = exp(-a_xi i / (K - 1))``,
    the values of ``xi(u) = exp(-a_xi u)`` at ``K`` evenly spaced normalised times
    ``u in [0, 1]`` (the demonstration), and widths set so that each Gaussian has fallen to
    ``overlap`` at its neighbour's centre: ``h_i = -log(overlap) / (c_i - c_{i+1})^2`` (the
    last one reuses its predecessor's spacing).

    Args:
        num_basis: number ``K`` of basis functions, ``>= 2``.
        a_xi: decay rate of the canonical system, ``> 0``.
        overlap: activation of a Gaussian at the centre of its neighbour, in ``(0, 1)``.
    """

    centres: torch.Tensor
    widths: torch.Tensor

    def __init__(self, num_basis: int, a_xi: float, overlap: float = 0.5) -> None:
        super().__init__()
        _check_basis_args(num_basis, overlap)
        if not a_xi > 0.0:
            raise ValueError(f"a_xi must be > 0, got {a_xi!r}")
        centres = torch.exp(-a_xi * torch.linspace(0.0, 1.0, num_basis, **HOST))
        spacing = centres[:-1] - centres[1:]
        spacing = torch.cat((spacing, spacing[-1:]))
        self.register_buffer("centres", centres)
        self.register_buffer("widths", -math.log(overlap) / spacing**2)

    @property
    def num_basis(self) -> int:
        """Number of basis functions ``K``."""
        return self.centres.shape[0]

    def forward(self, xi: torch.Tensor) -> torch.Tensor:
        """Normalised activations.

        Args:
            xi: ``(...)`` canonical variable.

        Returns:
            ``(..., K)`` activations ``psi_i(xi) / sum_j psi_j(xi)`` (rows sum to 1).
        """
        centres = self.centres.to(xi)
        widths = self.widths.to(xi)
        return torch.softmax(-widths * (xi[..., None] - centres) ** 2, dim=-1)


class VonMisesBasis(nn.Module):
    """Von Mises bumps on the phase circle, evenly spaced in phase.

    ``psi_i(phi) = exp(-h (1 - cos(phi - c_i)))`` with ``c_i = 2 pi i / K`` and one width
    ``h = -log(overlap) / (1 - cos(2 pi / K))`` (a bump has fallen to ``overlap`` at its
    neighbour's centre).

    Args:
        num_basis: number ``K`` of basis functions, ``>= 2``.
        overlap: activation of a bump at the centre of its neighbour, in ``(0, 1)``.
    """

    centres: torch.Tensor
    widths: torch.Tensor

    def __init__(self, num_basis: int, overlap: float = 0.5) -> None:
        super().__init__()
        _check_basis_args(num_basis, overlap)
        centres = 2.0 * math.pi * torch.arange(num_basis, **HOST) / num_basis
        width = -math.log(overlap) / (1.0 - math.cos(2.0 * math.pi / num_basis))
        self.register_buffer("centres", centres)
        self.register_buffer("widths", torch.full((num_basis,), width, **HOST))

    @property
    def num_basis(self) -> int:
        """Number of basis functions ``K``."""
        return self.centres.shape[0]

    def forward(self, phi: torch.Tensor) -> torch.Tensor:
        """Normalised activations.

        Args:
            phi: ``(...)`` phase in radians (any real value; the basis is ``2 pi``-periodic).

        Returns:
            ``(..., K)`` activations ``psi_i(phi) / sum_j psi_j(phi)`` (rows sum to 1).
        """
        centres = self.centres.to(phi)
        widths = self.widths.to(phi)
        return torch.softmax(-widths * (1.0 - torch.cos(phi[..., None] - centres)), dim=-1)
