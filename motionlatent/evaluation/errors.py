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

# The measure itself lives with the models (the GPLVM tests use it too); this module adds
# the reporting conventions.
from motionlatent.gplvm.metrics import nmse, nmse_normaliser

__all__ = ["NMSE_NORMALISER", "NMSE_UNITS", "nmse", "nmse_normaliser", "summarise"]

NMSE_UNITS = 1e-3
NMSE_NORMALISER = (
    "per-dimension variance of the whole data set in that space (all movements, all samples); "
    "constant dimensions use the mean variance of the space; nMSE averaged over dimensions; "
    "mean and std over the evaluated movements; values in units of 1e-3"
)


def summarise(errors: torch.Tensor | None) -> dict[str, float | None]:
    """``{"mean": .., "std": ..}`` of per-movement nMSEs in units of 1e-3 (None if absent).

    The std is the population std over movements (0 for a single movement).
    """
    if errors is None or errors.numel() == 0:
        return {"mean": None, "std": None}
    scaled = errors.detach().double().reshape(-1) / NMSE_UNITS
    return {"mean": float(scaled.mean()), "std": float(scaled.std(unbiased=False))}
