"""Seed control: one call seeds Python, numpy and torch."""

from __future__ import annotations

import logging
import random

import numpy as np
import torch

__all__ = ["seed_everything"]

log = logging.getLogger(__name__)


def seed_everything(seed: int) -> int:
    """Seed ``random``, ``numpy`` and ``torch`` (all devices) with ``seed``; returns it.

    Raises:
        ValueError: if ``seed`` is not an int in ``[0, 2**32)``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an int in [0, 2**32), got {seed!r}")
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    log.debug("seeded random, numpy and torch with %d", seed)
    return seed
