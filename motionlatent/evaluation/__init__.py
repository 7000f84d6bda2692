"""Every measure of motionlatent, in one home.

=============  =============================================================================
``errors``     the paper's normalised mean squared error (nMSE), its normaliser and the
               reporting conventions (units of 1e-3, mean and std over movements)
``topology``   latent grids, neighbourhoods and sequences: folds, tears, order; one Spearman
``table``      the results schema (``COLUMNS`` x ``SPACES``), summaries, pooling over seeds,
               Markdown tables beside the paper's numbers
``paper``      the paper's published numbers (``TABLES``) and the precision it prints
=============  =============================================================================

Nothing here imports the pipeline or training: measures take tensors and return numbers.
"""

from __future__ import annotations

from motionlatent.evaluation.errors import (
    NMSE_NORMALISER,
    NMSE_UNITS,
    capture_noise_floor,
    nmse,
    nmse_normaliser,
    summarise,
)
from motionlatent.evaluation.paper import DECIMALS, TABLES, at_or_below_paper
from motionlatent.evaluation.table import (
    CELLS,
    COLUMNS,
    SPACES,
    comparison_table,
    misses,
    per_movement,
    pool_seeds,
    summarise_cells,
    sweep_table,
)
from motionlatent.evaluation.topology import (
    grid_topology,
    neighbour_preservation,
    sequence_topology,
    spearman,
)

__all__ = [
    "CELLS",
    "COLUMNS",
    "DECIMALS",
    "NMSE_NORMALISER",
    "NMSE_UNITS",
    "SPACES",
    "TABLES",
    "at_or_below_paper",
    "capture_noise_floor",
    "comparison_table",
    "grid_topology",
    "misses",
    "neighbour_preservation",
    "nmse",
    "nmse_normaliser",
    "per_movement",
    "pool_seeds",
    "sequence_topology",
    "spearman",
    "summarise",
    "summarise_cells",
    "sweep_table",
]
