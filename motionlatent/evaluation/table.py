"""The results table: one column x space schema, its summaries and its Markdown forms.

Every run reports nMSE cells ``{column: {space: {"mean", "std"}}}`` in units of 1e-3
(``motionlatent.evaluation.errors``), the schema of the paper's Table 2:

=================  ===========================================================================
``COLUMNS``        ``reconstruction`` (GPLVM mean at the training latents), ``fitted`` (the
                   CP's rollout for the movement it was fitted to), ``modulated`` (the CP
                   modulated to the other movements), ``interpolated`` (a new movement from
                   two neighbours' averaged CP parameters, against a held-out one)
``SPACES``         ``latent``, ``joint``, ``task``
=================  ===========================================================================

``summarise_cells`` turns per-movement errors into that schema, ``pool_seeds`` pools runs of
several seeds, ``comparison_table`` and ``sweep_table`` write it as Markdown, the first beside
the paper's numbers (``motionlatent.evaluation.paper``) with misses marked.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from motionlatent.evaluation.errors import NMSE_UNITS, summarise
from motionlatent.evaluation.paper import TABLES, at_or_below_paper

__all__ = [
    "CELLS",
    "COLUMNS",
    "SPACES",
    "comparison_table",
    "misses",
    "per_movement",
    "pool_seeds",
    "summarise_cells",
    "sweep_table",
]

COLUMNS = ("reconstruction", "fitted", "modulated", "interpolated")
SPACES = ("latent", "joint", "task")
#: Every ``(column, space)`` cell, row-major.
CELLS = tuple((column, space) for column in COLUMNS for space in SPACES)

Errors = Mapping[str, Mapping[str, torch.Tensor | None]]


def summarise_cells(errors: Errors, columns: Sequence[str] = COLUMNS) -> dict[str, Any]:
    """``{column: {space: {"mean", "std"}}}`` (1e-3) of per-movement errors ``(K,)`` or None."""
    return {column: {space: summarise(errors[column][space]) for space in SPACES}
            for column in columns}


def per_movement(errors: Errors) -> dict[str, dict[str, list[float] | None]]:
    """The per-movement errors in units of 1e-3, as plain lists (``None`` where absent)."""
    return {column: {space: None if e is None else (e / NMSE_UNITS).tolist()
                     for space, e in spaces.items()}
            for column, spaces in errors.items()}


def pool_seeds(per_seed: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Pool several seeds' metrics (the ``metrics.json`` schema) into one.

    A cell is the mean and population std over every evaluated movement of every seed where
    the runs report per-movement errors, else over the runs' own means. ``units``,
    ``nmse_normaliser`` and ``policy`` come from the first run, ``topology`` figures are
    averaged over seeds, ``seeds`` counts them.
    """
    pooled: dict[str, Any] = {}
    for column in (c for c in COLUMNS if c in per_seed[0]):
        pooled[column] = {}
        for space in SPACES:
            values = [v for m in per_seed
                      for v in (m.get("per_movement", {}).get(column, {}).get(space) or [])]
            if not values:
                values = [m[column][space]["mean"] for m in per_seed
                          if m[column][space]["mean"] is not None]
            pooled[column][space] = (
                {"mean": statistics.fmean(values), "std": statistics.pstdev(values)}
                if values else {"mean": None, "std": None}
            )
    for key in ("units", "nmse_normaliser", "policy"):
        if key in per_seed[0]:
            pooled[key] = per_seed[0][key]
    if "topology" in per_seed[0]:
        pooled["topology"] = {
            name: statistics.fmean(m["topology"][name] for m in per_seed)
            for name in per_seed[0]["topology"]
        }
    pooled["seeds"] = len(per_seed)
    return pooled


def misses(metrics: Mapping[str, Any], experiment: str | None) -> list[str]:
    """Cells whose mean is above the paper's mean (at the paper's printed precision)."""
    out = []
    for column, spaces in TABLES.get(experiment or "", {}).items():
        for space, ref in spaces.items():
            ours = metrics.get(column, {}).get(space, {}).get("mean")
            if ref is not None and ours is not None and not at_or_below_paper(ours, ref[0], column):
                out.append(f"{column}/{space}: {ours:.4g} > paper {ref[0]:g}")
    return out


def _fmt(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.4g} +- {std:.2g}"


def comparison_table(metrics: Mapping[str, Any], experiment: str | None) -> str:
    """Markdown table of ``metrics`` (the schema above) beside the paper's numbers.

    A cell reads ``ours (paper m +- s)`` and is marked **above paper** where our mean, at the
    paper's printed precision, exceeds the paper's mean, so misses are never hidden.
    ``experiment`` names the paper's table (``TABLES``); ``None`` or an unknown name gives
    our numbers alone.
    """
    paper = TABLES.get(experiment or "", {})
    columns = [c for c in COLUMNS if c in metrics]
    lines = ["| space | " + " | ".join(columns) + " |",
             "| --- |" + " --- |" * len(columns)]
    for space in SPACES:
        cells = []
        for column in columns:
            ours = metrics[column][space]
            cell = _fmt(ours["mean"], ours["std"])
            ref = paper.get(column, {}).get(space)
            if ref is not None:
                cell += f" (paper {ref[0]:g} +- {ref[1]:g})"
                if ours["mean"] is not None and not at_or_below_paper(ours["mean"], ref[0],
                                                                      column):
                    cell += " **above paper**"
            cells.append(cell)
        lines.append(f"| {space} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sweep_table(groups: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: one row per group of runs, one column per cell present in any group.

    ``groups[name]`` holds ``num_seeds`` and ``"column/space": {"mean", "std"}`` entries
    (``scripts/aggregate_sweep.py``).
    """
    cells = [f"{c}/{s}" for c, s in CELLS if any(f"{c}/{s}" in row for row in groups.values())]
    lines = ["| runs | seeds | " + " | ".join(cells) + " |",
             "| --- | --- |" + " --- |" * len(cells)]
    for key, row in groups.items():
        values = [f"{row[c]['mean']:.4g} +- {row[c]['std']:.2g}" if c in row else "-"
                  for c in cells]
        lines.append(f"| {key} | {row['num_seeds']} | " + " | ".join(values) + " |")
    return "\n".join(lines)
