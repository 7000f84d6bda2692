"""Alias of :mod:`motionlatent.evaluation.topology`, kept for existing imports."""

from __future__ import annotations

from motionlatent.evaluation.topology import sequence_topology, spearman

__all__ = ["sequence_topology", "spearman"]
