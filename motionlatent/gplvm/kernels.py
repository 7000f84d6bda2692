"""Covariance functions on latent points, as pure functions of tensors.

The GPLVM's covariance (METHOD.md) is the squared exponential (RBF)

    k(z, z') = b1 * exp(-||z - z'||^2 / (2 * b2^2))

with signal variance ``b1`` and length-scale ``b2``; the noise ``b3`` is added on the
diagonal by the caller. Hyperparameters are passed in (already positive), so the same
functions serve the GPLVM, the GPDM dynamics prior and the back-constraint.
"""

from __future__ import annotations

import torch

__all__ = ["rbf_kernel", "squared_distances"]


def squared_distances(Z1: torch.Tensor, Z2: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances ``(..., M, P)`` of ``Z1 (..., M, q)`` and ``Z2 (..., P, q)``.

    Uses ``|a|^2 + |b|^2 - 2 a.b`` (one matrix product, no ``(M, P, q)`` temporary), clamped
    at 0 against round-off; the expansion is smooth, so gradients at coincident points are
    well defined (unlike those of ``cdist``).
    """
    sq1 = Z1.pow(2).sum(-1, keepdim=True)
    sq2 = Z2.pow(2).sum(-1, keepdim=True).transpose(-1, -2)
    return (sq1 + sq2 - 2.0 * (Z1 @ Z2.transpose(-1, -2))).clamp_min(0.0)


def rbf_kernel(
    Z1: torch.Tensor,
    Z2: torch.Tensor,
    signal_variance: torch.Tensor | float,
    lengthscale: torch.Tensor | float,
) -> torch.Tensor:
    """Squared-exponential covariance ``(..., M, P)`` of ``Z1 (..., M, q)``, ``Z2 (..., P, q)``.

    Args:
        Z1: first set of points.
        Z2: second set of points (same ``q``).
        signal_variance: ``b1 > 0``, the prior variance of the function.
        lengthscale: ``b2 > 0``, in the units of ``Z``.

    Example:
        >>> z = torch.tensor([[0.0], [1.0]], dtype=torch.float64)
        >>> float(rbf_kernel(z, z, 1.0, 1.0)[0, 1])  # exp(-1/2)
        0.6065306597126334

    References:
        Rasmussen & Williams, Gaussian Processes for Machine Learning (2006), eq. 2.31.
    """
    scaled = squared_distances(Z1, Z2) / (-2.0 * lengthscale**2)
    return signal_variance * scaled.exp()
