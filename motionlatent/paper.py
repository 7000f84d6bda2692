"""Alias of :mod:`motionlatent.evaluation.paper` (the paper's numbers) and of
:func:`motionlatent.evaluation.table.comparison_table`, kept for existing imports."""

from __future__ import annotations

from motionlatent.evaluation.paper import DECIMALS, TABLES, at_or_below_paper
from motionlatent.evaluation.table import comparison_table

__all__ = ["DECIMALS", "TABLES", "at_or_below_paper", "comparison_table"]
