"""Error measures of the paper: normalised mean squared errors (nMSE).

nMSE of a prediction ``(..., T, D)`` against a target of the same shape is
``mean_d( mean_t (pred - target)^2 / var_d )``: the squared error per dimension divided by
the variance ``var_d`` of that dimension over the *whole data set* in that space (latent,
joint or task), then averaged over dimensions. A dimension that is constant over the data
set (e.g. z of movements in the plane z = 0) would divide by zero; it is normalised by the
mean variance of the space instead, so its errors still count. Reported in units of 1e-3
(``NMSE_UNITS``), as mean and std over the evaluated movements (``summarise``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = [
    "NMSE_NORMALISER",
    "NMSE_UNITS",
    "capture_noise_floor",
    "nmse",
    "nmse_normaliser",
    "summarise",
]

NMSE_UNITS = 1e-3
NMSE_NORMALISER = (
    "per-dimension variance of the whole data set in that space (all movements, all samples); "
    "constant dimensions use the mean variance of the space; nMSE averaged over dimensions; "
    "mean and std over the evaluated movements; values in units of 1e-3"
)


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
        ValueError: if shapes differ, ``T`` or ``D`` is 0, or ``normaliser`` is not
            ``(D,)`` and positive.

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
    if pred.shape[-2] == 0 or pred.shape[-1] == 0:  # the mean over no samples would be NaN
        raise ValueError(f"nMSE of movements with no samples or dimensions: pred has shape "
                         f"{tuple(pred.shape)} (..., T, D)")
    if normaliser is None:
        normaliser = nmse_normaliser(target)
    if normaliser.shape != pred.shape[-1:] or not bool((normaliser > 0).all()):
        raise ValueError(
            f"normaliser must be ({pred.shape[-1]},) positive variances, got "
            f"{tuple(normaliser.shape)}"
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


def capture_noise_floor(Y_list: Sequence[torch.Tensor], normaliser: torch.Tensor) -> float:
    """Upper bound of the capture's white-noise level as an nMSE (dimensionless).

    White noise of variance ``s^2`` gives second differences ``y_{t+1} - 2 y_t + y_{t-1}``
    of variance ``6 s^2``; at motion-capture rates the movement itself adds little to them,
    so ``var(second differences) / 6`` bounds ``s^2`` from above. Returned as
    ``mean_d(s_d^2 / normaliser_d)``: a reconstruction whose nMSE is below it reproduces
    the noise too.

    Args:
        Y_list: movements ``(T_m, D)``, ``T_m >= 3``.
        normaliser: ``(D,)`` per-dimension variances (``nmse_normaliser``).
    """
    second = torch.cat([Y[2:] - 2 * Y[1:-1] + Y[:-2] for Y in Y_list])
    return float((second.var(dim=0, correction=0) / 6 / normaliser).mean())
