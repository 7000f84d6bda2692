"""Error and topology measures for latent spaces.

nMSE (the paper's error measure, METHOD.md): for a prediction ``(..., T, D)`` against a
target of the same shape,

    nmse = mean_d( mean_t (pred - target)^2 / var_d )

where ``var_d`` is the variance (population, ``1/N``) of dimension ``d`` over the whole
data set in that space. A dimension that is constant over the data set (z of movements in
the plane z = 0) would divide by zero; it is normalised by the mean variance of the other
dimensions instead, so its errors still count.
"""

from __future__ import annotations

import torch

__all__ = ["neighbour_preservation", "nmse", "nmse_normaliser"]


def nmse_normaliser(data: torch.Tensor) -> torch.Tensor:
    """Per-dimension variances ``(D,)`` of a data set ``(..., D)``, all leading dims pooled.

    Dimensions whose variance is below ``1e-12`` of the largest get the mean variance of
    the others.

    Raises:
        ValueError: if the data are constant in every dimension.
    """
    flat = data.reshape(-1, data.shape[-1])
    variance = flat.var(dim=0, correction=0)
    if not bool(variance.max() > 0):
        raise ValueError("cannot normalise errors: the data set has zero variance in every dim")
    constant = variance < 1e-12 * variance.max()
    return torch.where(constant, variance[~constant].mean(), variance)


def nmse(
    pred: torch.Tensor, target: torch.Tensor, normaliser: torch.Tensor | None = None
) -> torch.Tensor:
    """Normalised mean squared error ``(...)`` of ``pred`` vs ``target``, both ``(..., T, D)``.

    Args:
        pred: predictions.
        target: ground truth, same shape.
        normaliser: ``(D,)`` per-dimension variances of the whole data set; ``None`` takes
            ``nmse_normaliser(target)`` (right when ``target`` is the whole data set).

    Returns:
        Dimensionless nMSE per leading index (a scalar for ``(T, D)`` inputs).

    Raises:
        ValueError: if shapes differ or ``normaliser`` is not ``(D,)`` and positive.

    Example:
        >>> y = torch.tensor([[0.0], [2.0]])
        >>> float(nmse(torch.zeros(2, 1), y))  # MSE 2 / variance 1
        2.0
    """
    if pred.shape != target.shape or pred.ndim < 2:
        raise ValueError(
            f"pred and target must have one shape (..., T, D); got {tuple(pred.shape)} and "
            f"{tuple(target.shape)}"
        )
    if normaliser is None:
        normaliser = nmse_normaliser(target)
    if normaliser.shape != pred.shape[-1:] or not bool((normaliser > 0).all()):
        raise ValueError(
            f"normaliser must be ({pred.shape[-1]},) positive variances, got "
            f"{tuple(normaliser.shape)}"
        )
    return ((pred - target) ** 2).mean(dim=-2).div(normaliser).mean(dim=-1)


def neighbour_preservation(
    Y: torch.Tensor, Z: torch.Tensor, num_data_neighbours: int = 5, num_latent_neighbours: int = 10
) -> torch.Tensor:
    """Fraction of each point's nearest data neighbours kept among its nearest latent ones.

    For every point ``n``: of its ``num_data_neighbours`` nearest neighbours in data space
    ``Y (N, D)``, the fraction that is among its ``num_latent_neighbours`` nearest in latent
    space ``Z (N, q)`` (the point itself excluded).

    Returns:
        ``(N,)`` fractions in ``[0, 1]``.

    Raises:
        ValueError: if ``Y`` and ``Z`` have different ``N`` or the counts are not in ``[1, N)``.
    """
    num_data = Y.shape[0]
    if Z.shape[0] != num_data:
        raise ValueError(f"Y and Z must have the same N, got {Y.shape[0]} and {Z.shape[0]}")
    for name, k in (
        ("num_data_neighbours", num_data_neighbours),
        ("num_latent_neighbours", num_latent_neighbours),
    ):
        if not 1 <= k < num_data:
            raise ValueError(f"{name} must be in [1, {num_data}), got {k}")

    def nearest(X: torch.Tensor, k: int) -> torch.Tensor:
        dist = torch.cdist(X, X)
        dist.fill_diagonal_(float("inf"))
        return dist.topk(k, dim=1, largest=False).indices

    in_latent = torch.zeros(num_data, num_data, dtype=torch.bool, device=Z.device)
    in_latent.scatter_(1, nearest(Z, num_latent_neighbours), True)
    data_neighbours = nearest(Y, num_data_neighbours).to(Z.device)
    return in_latent.gather(1, data_neighbours).to(Z.dtype).mean(dim=1)
