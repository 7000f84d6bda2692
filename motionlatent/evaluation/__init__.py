"""Every measure of motionlatent, in one home.

``errors``: the paper's normalised mean squared error (nMSE), its normaliser and the
reporting conventions (units of 1e-3, mean and std over movements).
"""

from __future__ import annotations

from motionlatent.evaluation.errors import (
    NMSE_NORMALISER,
    NMSE_UNITS,
    nmse,
    nmse_normaliser,
    summarise,
)

__all__ = ["NMSE_NORMALISER", "NMSE_UNITS", "nmse", "nmse_normaliser", "summarise"]
