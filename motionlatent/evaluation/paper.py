"""The paper's published numbers (Bitzer et al. 2008; METHOD.md), for side-by-side reports.

``TABLES[experiment][column][space] = (mean, std)`` in units of 1e-3 (nMSE); ``None`` where
the paper reports no value. ``comparison_table``
(``motionlatent.evaluation.table``) sets a run beside them.
"""

from __future__ import annotations

__all__ = ["DECIMALS", "TABLES", "at_or_below_paper"]

Cell = tuple[float, float] | None

TABLES: dict[str, dict[str, dict[str, Cell]]] = {
    "parallel": {
        "reconstruction": {"latent": None, "joint": (0.006, 0.009), "task": (0.009, 0.013)},
        "fitted": {"latent": (0.14, 0.16), "joint": (0.13, 0.17), "task": (0.16, 0.21)},
        "modulated": {"latent": (4.12, 4.70), "joint": (4.14, 5.19), "task": (3.85, 4.95)},
        "interpolated": {"latent": None, "joint": (0.36, 0.41), "task": (0.31, 0.42)},
    },
    "figure8": {
        "reconstruction": {"latent": None, "joint": (0.000, 0.000), "task": (0.000, 0.000)},
        "fitted": {"latent": (2.14, 5.44), "joint": (1.81, 3.76), "task": (0.61, 1.36)},
        "modulated": {"latent": (2.52, 2.58), "joint": (2.83, 3.37), "task": (3.17, 3.18)},
        "interpolated": {"latent": None, "joint": (7.96, 15.71), "task": (4.98, 7.66)},
    },
    "punch": {
        "reconstruction": {"latent": None, "joint": (0.001, 0.002), "task": (0.000, 0.000)},
        "fitted": {"latent": (0.44, 0.81), "joint": (2.78, 5.00), "task": (0.67, 1.07)},
        "modulated": {"latent": (72.75, 65.56), "joint": (351.55, 510.42),
                      "task": (399.42, 657.52)},
    },
}

# Decimals the paper prints per column: a cell is compared at that precision (the paper's
# "0.000 +- 0.000" means below 0.0005e-3, not exactly zero).
DECIMALS = {"reconstruction": 3, "fitted": 2, "modulated": 2, "interpolated": 2}


def at_or_below_paper(ours: float, paper_mean: float, column: str) -> bool:
    """Whether our mean, rounded as the paper prints ``column``, is <= the paper's mean."""
    return round(ours, DECIMALS[column]) <= paper_mean

