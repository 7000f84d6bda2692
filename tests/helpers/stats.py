"""Error and rank measures written out with numpy, independent of ``motionlatent.evaluation``."""

from __future__ import annotations

import numpy as np
import torch


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Rank correlation of two vectors without ties: Pearson's r of their ranks."""
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def nmse(prediction: torch.Tensor, data: torch.Tensor) -> float:
    """METHOD.md's nMSE of ``(B, T, D)`` tensors: the squared error over the per-dimension
    variance of ``data`` (over batch and time), averaged over dimensions."""
    p, d = prediction.detach().double().numpy(), data.detach().double().numpy()
    error = ((p - d) ** 2).mean(axis=(0, 1))
    return float((error / d.var(axis=(0, 1))).mean())
