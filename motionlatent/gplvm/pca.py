"""Principal component analysis, the linear baseline with the GPLVM's fit / predict interface."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from motionlatent._checks import as_matrix, check_latent_dim

__all__ = ["PCA", "principal_components"]


def principal_components(
    Y: torch.Tensor, latent_dim: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Leading principal directions of ``Y (N, D)``, by SVD of the centred data.

    Signs are fixed so that the largest-magnitude loading of each component is positive,
    which makes the result deterministic across LAPACK builds.

    Args:
        Y: data (finite).
        latent_dim: number of components ``q <= min(N, D)``.

    Returns:
        ``(mean (D,), components (q, D) orthonormal rows, scores (N, q))`` with
        ``Y ~ mean + scores @ components``.
    """
    mean = Y.mean(dim=0)
    centred = Y - mean
    _, _, Vh = torch.linalg.svd(centred, full_matrices=False)
    components = Vh[:latent_dim]
    pivot = components.abs().argmax(dim=1)
    signs = torch.sign(components.gather(1, pivot[:, None]))
    components = components * signs
    return mean, components, centred @ components.T


class PCA(nn.Module):
    """PCA with ``fit(Y)``, ``project(Y)``, ``predict(Z)`` and ``reconstruct()``.

    ``Y ~ mean + Z @ components``; the training data and its scores are kept (buffers), so
    ``reconstruct()`` compares directly with the GPLVM's.

    Args:
        latent_dim: number of principal components ``q``.

    Example:
        >>> Y = torch.randn(20, 3, dtype=torch.float64)
        >>> pca = PCA(3).fit(Y)
        >>> bool(torch.allclose(pca.reconstruct(), Y))
        True
    """

    def __init__(self, latent_dim: int = 2) -> None:
        super().__init__()
        if isinstance(latent_dim, bool) or not isinstance(latent_dim, int) or latent_dim < 1:
            raise ValueError(f"latent_dim must be a positive int, got {latent_dim!r}")
        self.latent_dim = latent_dim

    def fit(self, Y: Any) -> PCA:
        """Fit to data ``Y (N, D)`` (float64 unless a floating dtype is given); returns ``self``.

        Raises:
            ValueError: if ``Y`` is not 2-D, holds NaN/inf, or ``latent_dim >= N`` or ``> D``.
        """
        Y = as_matrix(Y, "Y")
        check_latent_dim(self.latent_dim, Y.shape[0])
        if self.latent_dim > Y.shape[1]:
            raise ValueError(
                f"latent_dim = {self.latent_dim} exceeds the data dimension D = {Y.shape[1]}"
            )
        mean, components, scores = principal_components(Y, self.latent_dim)
        self.register_buffer("Y", Y)
        self.register_buffer("mean", mean)
        self.register_buffer("components", components)
        self.register_buffer("Z", scores)
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "components"):
            raise RuntimeError("PCA is not fitted: call fit(Y) first")

    def project(self, Y_new: Any) -> torch.Tensor:
        """Scores ``(M, q)`` of new data ``Y_new (M, D)``."""
        self._check_fitted()
        Y_new = as_matrix(Y_new, "Y_new", dtype=self.mean.dtype, num_cols=self.mean.shape[0])
        return (Y_new - self.mean) @ self.components.T

    def predict(self, Z_new: torch.Tensor) -> torch.Tensor:
        """Data-space points ``(..., D)`` for scores ``Z_new (..., q)`` (PCA gives no variance)."""
        self._check_fitted()
        if Z_new.shape[-1:] != (self.latent_dim,):
            raise ValueError(
                f"Z_new must have shape (..., {self.latent_dim}), got {tuple(Z_new.shape)}"
            )
        return self.mean + Z_new.to(self.mean.dtype) @ self.components

    def reconstruct(self) -> torch.Tensor:
        """Reconstruction ``(N, D)`` of the training data from its ``q`` scores."""
        self._check_fitted()
        return self.predict(self.Z)
