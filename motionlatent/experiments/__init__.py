"""Experiments: the runners the config names (``runners``) and the paper's punches.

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

Modules: ``runners`` (``grid_runner``, ``trajectory_runner``, ``punch_runner``: what
``conf/runner/`` names), ``punch`` (``run_punch``, ``PunchResult``, the latent variants),
``punch_plots`` (figures), ``generalisation`` (issue 12's benchmark: ``run_generalisation``,
held-out movements of synthetic families against ground truth, beside the baselines of
``motionlatent.evaluation.baselines``), ``punch_loo`` (``run_punch_loo``: every punch of a
take held out in turn, plausibility checks at new heights), ``punch_policy``
(``PhaseHeightSpace``: the leave-one-out's default, a GPLVM on each frame's registered phase
and peak hand height across all punches). The prior that makes punches
share one latent shape lives in ``motionlatent.gplvm.shape_alignment``, the topology
measures (``sequence_topology``, re-exported here) in ``motionlatent.evaluation.topology``.
"""

from __future__ import annotations

from motionlatent.experiments.punch import (
    PAPER_LABELS,
    VARIANTS,
    AlignedVariant,
    FitContext,
    LatentVariant,
    PlainVariant,
    PunchResult,
    StagedVariant,
    align_turns,
    capture_noise_floor,
    default_variants,
    mocap_file,
    run_punch,
)
from motionlatent.experiments.generalisation import GeneralisationReport, run_generalisation
from motionlatent.experiments.punch_loo import PunchLOOResult, load_all_punches, run_punch_loo
from motionlatent.experiments.punch_policy import PhaseHeightSpace
from motionlatent.experiments.punch_plots import plot_hand_paths, plot_latent_topology, plot_punches
from motionlatent.evaluation.topology import sequence_topology, spearman

__all__ = [
    "PAPER_LABELS",
    "VARIANTS",
    "AlignedVariant",
    "FitContext",
    "GeneralisationReport",
    "LatentVariant",
    "PhaseHeightSpace",
    "PlainVariant",
    "PunchLOOResult",
    "PunchResult",
    "StagedVariant",
    "align_turns",
    "capture_noise_floor",
    "default_variants",
    "load_all_punches",
    "mocap_file",
    "plot_hand_paths",
    "plot_latent_topology",
    "plot_punches",
    "run_generalisation",
    "run_punch",
    "run_punch_loo",
    "sequence_topology",
    "spearman",
]
