"""Gaussian process latent variable models: the latent space of a class of movements.

Notation (METHOD.md, Lawrence 2005):

=================  ==========================================================================
``Y``              observed data ``(N, D)`` (joint angles, mocap channels), centred per dim
``Z``              latent points ``(N, q)``, one per data point (``q = latent_dim``, 2 in the
                   paper)
``N``, ``D``       number of data points (``num_data``), data dimension (``data_dim``)
``K``              ``(N, N)`` covariance of the latents, ``K = k(Z, Z) + b3 I``
``b1, b2, b3``     ``signal_variance``, ``lengthscale``, ``noise_variance`` of
                   ``k(z, z') = b1 exp(-|z - z'|^2 / (2 b2^2))``; stored as ``raw_*``
                   (softplus), exposed positive
``nll``            ``-log p(Y | Z, b)`` in nats, plus the negative log priors on ``Z``
=================  ==========================================================================

Roles: ``model`` (GPLVM), ``kernels`` and ``likelihood`` (the math of ``nll`` and its
closed-form gradient), ``priors`` (Gaussian, GPDM dynamics) and ``back_constraints``
(``Z = g(Y)``), ``init`` (PCA, Laplacian eigenmaps, random, from an array or a model),
``sparse`` (inducing-point GPLVMs for large N), ``pca`` (the linear baseline). The
measures (nMSE, neighbourhood preservation) live in ``motionlatent.evaluation``; ``nmse``, ``nmse_normaliser`` and ``neighbour_preservation``
stay importable from here (``metrics``).
"""

from __future__ import annotations

from typing import Any

from motionlatent.gplvm.back_constraints import BackConstraint, KernelBackConstraint
from motionlatent.gplvm.constraints import (
    POSITIVE_FLOOR,
    inverse_softplus,
    positive_parameter,
    softplus,
    softplus_with_slope,
)
from motionlatent.gplvm.init import (
    init_from_array,
    init_from_model,
    init_laplacian,
    init_pca,
    init_random,
    order_sequences,
)
from motionlatent.gplvm.kernels import rbf_kernel, squared_distances
from motionlatent.gplvm.likelihood import (
    NotPositiveDefiniteError,
    gaussian_nll,
    rbf_gaussian_nll,
    robust_cholesky,
)
from motionlatent.gplvm import metrics as _metrics
from motionlatent.gplvm.model import GPLVM
from motionlatent.gplvm.pca import PCA, principal_components
from motionlatent.gplvm.priors import DynamicsPrior, GaussianPrior, LatentPrior, sequence_slices
from motionlatent.gplvm.sparse import (
    APPROXIMATIONS,
    SparseGPLVM,
    StochasticSparseGPLVM,
    inducing_kmeans,
    inducing_subset,
)
from motionlatent.gplvm.shape_alignment import (
    ShapeAlignmentPrior,
    align_shapes,
    resample_sequence,
    shape_deviation,
)

__all__ = [
    "GPLVM",
    "PCA",
    "ShapeAlignmentPrior",
    "SparseGPLVM",
    "StochasticSparseGPLVM",
    "APPROXIMATIONS",
    "BackConstraint",
    "DynamicsPrior",
    "GaussianPrior",
    "KernelBackConstraint",
    "LatentPrior",
    "NotPositiveDefiniteError",
    "POSITIVE_FLOOR",
    "gaussian_nll",
    "inducing_kmeans",
    "inducing_subset",
    "align_shapes",
    "init_from_array",
    "init_from_model",
    "init_laplacian",
    "init_pca",
    "init_random",
    "inverse_softplus",
    "positive_parameter",
    "neighbour_preservation",
    "nmse",
    "nmse_normaliser",
    "order_sequences",
    "principal_components",
    "rbf_gaussian_nll",
    "rbf_kernel",
    "resample_sequence",
    "shape_deviation",
    "robust_cholesky",
    "sequence_slices",
    "softplus",
    "softplus_with_slope",
    "squared_distances",
]


def __getattr__(name: str) -> Any:
    """The measures' old names (``motionlatent.gplvm.metrics``), resolved on first use."""
    if name in _metrics.ALIASES:
        return getattr(_metrics, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
