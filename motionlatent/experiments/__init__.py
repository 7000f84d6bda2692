"""Experiment runners for what the generic pipeline does not cover: the paper's punches.

Notation (as in ``motionlatent.pipeline`` and ``motionlatent.data``):

=====================  =====================================================================
``Y``                  a punch's joint data ``(T_m, D)``: the moving BVH channels, radians
                       and metres (``PunchSet.Y_list``), stacked in hand-height order
``x``                  the right hand's path ``(T_m, 3)``, metres (``robot.fk(to_q(Y))``)
``Z``                  latents ``(N, q)`` of the stacked punches, ``N = sum T_m``
``u``                  normalised time ``t / (T_m - 1)`` in ``[0, 1]``
shape                  a latent sequence resampled at common ``u``, mean removed
nMSE                   ``motionlatent.evaluation``; reported in units of 1e-3
=====================  =====================================================================

Modules: ``punch`` (``run_punch``, ``PunchResult``), ``motionlatent.gplvm.shape_alignment`` (the prior that
makes punches share one latent shape, and its initialisation), ``punch_plots`` (figures); the
topology measures (``sequence_topology``, re-exported here) live in
``motionlatent.evaluation.topology``.
"""

from __future__ import annotations

from motionlatent.experiments.punch import (
    PAPER_LABELS,
    VARIANTS,
    PunchResult,
    align_turns,
    capture_noise_floor,
    mocap_file,
    run_punch,
)
from motionlatent.experiments.punch_plots import plot_hand_paths, plot_latent_topology, plot_punches
from motionlatent.evaluation.topology import sequence_topology, spearman

__all__ = [
    "PAPER_LABELS",
    "VARIANTS",
    "PunchResult",
    "align_turns",
    "capture_noise_floor",
    "mocap_file",
    "plot_hand_paths",
    "plot_latent_topology",
    "plot_punches",
    "run_punch",
    "sequence_topology",
    "spearman",
]
