"""Positive hyperparameters stored unconstrained (the GPyTorch ``raw_<name>`` idiom).

A positive quantity ``theta`` is stored as ``raw_theta`` with ``theta = softplus(raw_theta)``
(plus an optional floor), so an optimizer can move ``raw_theta`` freely over the reals.
:func:`positive_parameter` makes such a parameter; the GPLVM's kernel hyperparameters and
the dynamics prior's are built with it.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

__all__ = [
    "POSITIVE_FLOOR",
    "inverse_softplus",
    "positive_parameter",
    "softplus",
    "softplus_with_slope",
]

#: Smallest value :func:`softplus` returns. A line-search trial can push ``raw`` to -1e3,
#: where the softplus underflows to 0 and ``1 / lengthscale^2`` or ``log(variance)`` would
#: turn the loss into NaN; at the floor they stay finite (the loss is merely bad), so the
#: line search backs off.
POSITIVE_FLOOR = 1e-30


def softplus(raw: torch.Tensor) -> torch.Tensor:
    """``max(log(1 + exp(raw)), POSITIVE_FLOOR)``: the reals onto the positive reals, elementwise.

    Example:
        >>> float(softplus(torch.tensor(0.0, dtype=torch.float64)))  # log 2
        0.6931471805599453
    """
    return F.softplus(raw).clamp_min(POSITIVE_FLOOR)


def softplus_with_slope(raw: float) -> tuple[float, float]:
    """:func:`softplus` of a Python float and its derivative (0 where the floor is active).

    The same formula as ``F.softplus`` (``raw`` itself above 20), in plain floats: code that
    fuses a gradient in closed form (``rbf_gaussian_nll``) applies the chain rule with it
    instead of recording autograd nodes. The slope ``exp(raw - softplus(raw))`` cannot
    overflow, whatever ``raw``.
    """
    value = raw if raw > 20.0 else math.log1p(math.exp(raw))
    if value < POSITIVE_FLOOR:
        return POSITIVE_FLOOR, 0.0
    return value, math.exp(raw - value)


def inverse_softplus(value: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`softplus` for ``value > 0``: ``value + log(-expm1(-value))``.

    Written with ``expm1`` so that small values (1e-10) and large ones (1e3) both round-trip
    to full precision.

    Raises:
        ValueError: if any entry is not positive and finite.
    """
    if not bool(((value > 0) & torch.isfinite(value)).all()):
        raise ValueError(f"softplus is only invertible on positive finite values, got {value}")
    return value + torch.log(-torch.expm1(-value))


def positive_parameter(value: float, dtype: torch.dtype = torch.float64,
                       device: torch.device | str | None = None) -> nn.Parameter:
    """The ``raw`` parameter of a positive quantity: ``softplus(raw) == value``.

    Args:
        value: the initial positive value (checked by :func:`inverse_softplus`).
        dtype: the parameter's floating dtype.
        device: its device (``None``: the default device).
    """
    return nn.Parameter(inverse_softplus(torch.tensor(value, dtype=dtype, device=device)))
