"""Back-constraints: latents as a smooth function of the data (Lawrence & Quinonero-Candela 2006).

A plain GPLVM guarantees that points far apart in latent space are far apart in data
space, not the converse: it may tear a curve and put neighbouring data far apart. A
back-constrained GPLVM optimises the parameters of a smooth map ``g`` instead of free
latents, ``z_n = g(y_n)``, so nearby data stay nearby in latent space.

A back-constraint is an ``nn.Module`` that the GPLVM sets up once with its (normalised)
training data and initial latents (``setup(Y, Z_init)``, fitting ``g`` so that
``g(Y) ~ Z_init``) and then calls as ``back_constraint(Y_query, Y_train) -> Z``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from motionlatent._checks import check_positive
from motionlatent.gplvm.kernels import rbf_kernel, squared_distances
from motionlatent.gplvm.settings import RecordsSettings

__all__ = ["BackConstraint", "KernelBackConstraint"]


class BackConstraint(nn.Module, RecordsSettings):
    """Base of the back-constraints; records its constructor arguments in ``config``."""

    def __init__(self, **arguments: Any) -> None:
        super().__init__()
        self.record_settings(**arguments)

    def setup(self, Y: torch.Tensor, Z_init: torch.Tensor) -> None:
        """Create the parameters for training data ``Y (N, D)``, fitted to ``Z_init (N, q)``."""
        raise NotImplementedError

    def forward(self, Y: torch.Tensor, Y_train: torch.Tensor) -> torch.Tensor:
        """Latents ``(M, q)`` of data ``Y (M, D)``; ``Y_train (N, D)`` is the setup data."""
        raise NotImplementedError


class KernelBackConstraint(BackConstraint):
    r"""Kernel-regression back-constraint ``z_j(y) = sum_n A_nj k(y, y_n)`` with an RBF ``k``.

    ``k(y, y') = exp(-||y - y'||^2 / (2 l^2))`` on the normalised data; ``A (N, q)`` is
    learnt. ``setup`` initialises ``A = (K_Y + ridge * I)^-1 Z_init`` so that the back-
    constrained latents start near the requested initialisation.

    Args:
        lengthscale: data-space length-scale ``l``; ``None`` takes the median distance from
            each training point to its nearest neighbour, times 5 (so a few dozen neighbours
            share each point's latent neighbourhood). It is stored, so exports reproduce it.
        ridge: Tikhonov term of the initial fit, relative to ``k(y, y) = 1``.

    References:
        Lawrence, N. D., Quinonero-Candela, J. (2006). Local distance preservation in the
        GP-LVM through back constraints. ICML. doi:10.1145/1143844.1143909
    """

    def __init__(self, lengthscale: float | None = None, ridge: float = 1e-3) -> None:
        super().__init__(
            lengthscale=None
            if lengthscale is None
            else check_positive(lengthscale, "lengthscale"),
            ridge=check_positive(ridge, "ridge"),
        )
        self.ridge = float(ridge)
        self._requested_lengthscale = lengthscale

    def setup(self, Y: torch.Tensor, Z_init: torch.Tensor) -> None:
        """Choose the length-scale (if not given) and fit ``A`` to ``Z_init (N, q)``."""
        if self._requested_lengthscale is None:
            dist = squared_distances(Y, Y)
            dist.fill_diagonal_(float("inf"))
            nearest = dist.min(dim=1).values.sqrt()
            value = 5.0 * float(nearest.median())
            if not value > 0:
                raise ValueError(
                    "cannot choose a back-constraint length-scale: the training data has "
                    "duplicate points; pass lengthscale="
                )
        else:
            value = float(self._requested_lengthscale)
        self.register_buffer("lengthscale", torch.tensor(value, dtype=Y.dtype, device=Y.device))
        K = rbf_kernel(Y, Y, 1.0, self.lengthscale)
        K.diagonal().add_(self.ridge)
        self.weights = nn.Parameter(torch.linalg.solve(K, Z_init).contiguous())

    def forward(self, Y: torch.Tensor, Y_train: torch.Tensor) -> torch.Tensor:
        """``Z (M, q) = k(Y, Y_train) A`` for normalised data ``Y (M, D)``."""
        return rbf_kernel(Y, Y_train, 1.0, self.lengthscale) @ self.weights
