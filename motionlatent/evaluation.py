"""Error measures of the paper: normalised mean squared errors (nMSE).

nMSE of a prediction ``(..., T, D)`` against a target of the same shape is
``mean_d( mean_t (pred - target)^2 / var_d )``: the squared error per dimension divided by
the variance ``var_d`` of that dimension over the *whole data set* in that space (latent,
joint or task), then averaged over dimensions. A dimension that is constant over the data
set (e.g. z of movements in the plane z = 0) would divide by zero; it is normalised by the
mean variance of the space instead, so its errors still count. Reported in units of 1e-3.
"""

from __future__ import annotations

import torch

__all__ = ["NMSE_NORMALISER", "NMSE_UNITS", "nmse", "nmse_normaliser", "summarise"]

NMSE_UNITS = 1e-3
NMSE_NORMALISER = (
    "per-dimension variance of the whole data set in that space (all movements, all samples); "
    "constant dimensions use the mean variance of the space; nMSE averaged over dimensions; "
    "mean and std over the evaluated movements; values in units of 1e-3"
)


def nmse_normaliser(data: torch.Tensor) -> torch.Tensor:
    """Per-dimension variances ``(D,)`` of a data set ``(..., D)`` (all leading dims pooled).

    Dimensions whose variance is below ``1e-12`` of the largest get the mean variance.
    """
    flat = data.reshape(-1, data.shape[-1])
    var = flat.var(dim=0, unbiased=False)
    if not bool(var.max() > 0):
        raise ValueError("cannot normalise errors: the data set has zero variance in every dim")
    constant = var < 1e-12 * var.max()
    return torch.where(constant, var[~constant].mean(), var)


def nmse(pred: torch.Tensor, target: torch.Tensor, normaliser: torch.Tensor) -> torch.Tensor:
    """nMSE per movement: ``pred``, ``target`` ``(..., T, D)`` -> ``(...)`` (dimensionless)."""
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ")
    if normaliser.shape != pred.shape[-1:]:
        raise ValueError(
            f"normaliser must have shape ({pred.shape[-1]},), got {tuple(normaliser.shape)}"
        )
    return ((pred - target) ** 2).mean(dim=-2).div(normaliser).mean(dim=-1)


def summarise(errors: torch.Tensor | None) -> dict[str, float | None]:
    """``{"mean": .., "std": ..}`` of per-movement nMSEs in units of 1e-3 (None if absent).

    The std is the population std over movements (0 for a single movement).
    """
    if errors is None or errors.numel() == 0:
        return {"mean": None, "std": None}
    scaled = errors.detach().double().reshape(-1) / NMSE_UNITS
    return {"mean": float(scaled.mean()), "std": float(scaled.std(unbiased=False))}
