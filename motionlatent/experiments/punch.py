"""The paper's human-motion experiment (Sec. 3.3, Fig. 5): three punches at different heights.

``run_punch`` takes a :class:`~motionlatent.data.PunchSet` (e.g. the CMU boxing excerpt:
right-hand punches low / middle / high, which play the paper's very low / low / high) and

1. aligns whole turns between punches (:func:`align_turns`) and maps each punch to task
   space, the right hand's position ``punches.robot.fk(punches.to_q(Y))`` in metres;
2. reports the linear baseline: PCA reconstruction with 2 and 10 components;
3. fits the latent-space variants of :data:`VARIANTS` on the stacked punches and measures
   their topology (:func:`~motionlatent.evaluation.sequence_topology`);
4. runs steps 3-7 of the method (``motionlatent.pipeline.run_latent_pipeline``) on every
   variant: a discrete CP fitted on the representative punch, modulated (start and goal) to
   the others, and a new punch interpolated between two of them (no ground truth);
5. optionally checks interpolation against ground truth: the middle punch left out of the
   latent space and interpolated from the lowest and highest (``held_out_check``).

Variants (all share the ``model`` options, e.g. ``latent_dim`` and ``scale_data``) are
:class:`LatentVariant` objects, named in the punch runner's config (``conf/runner/punch.yaml``)
or by :func:`default_variants`:

====================  ========================================================================
``gplvm``             :class:`PlainVariant`: plain GPLVM, latents initialised by ``init`` (PCA)
``dynamics``          :class:`PlainVariant` with a GPDM ``DynamicsPrior``
``back_constrained``  :class:`PlainVariant` with a ``KernelBackConstraint``
``staged``            :class:`StagedVariant`: the paper's recipe (``fit_staged``)
``aligned``           :class:`AlignedVariant`: the staged latents with one shared punch shape,
                      then the ``model`` choice with its priors (``ShapeAlignmentPrior``)
====================  ========================================================================

The data preparation (``motionlatent.data``: ``align_turns``, ``mocap_file``) and the
measures (``motionlatent.evaluation``: nMSE, ``capture_noise_floor``, ``sequence_topology``)
live in their own packages and stay importable from here.

Movements are stacked in hand-height order (lowest first); indices in the pipeline result
refer to that order. Errors are nMSE (``motionlatent.evaluation``); the latent normaliser
is the per-dimension variance of the latents of the variant at hand.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from motionlatent import devices, threads
from motionlatent._io import path_within, unique_filenames
from motionlatent.data.punches import PunchSet, align_turns, mocap_file
from motionlatent.dmp import DiscreteDMP
from motionlatent.evaluation import (
    COLUMNS,
    NMSE_UNITS,
    SPACES,
    capture_noise_floor,
    nmse,
    nmse_normaliser,
    sequence_topology,
    summarise,
    summarise_cells,
)
from motionlatent.gplvm import GPLVM, PCA, DynamicsPrior, KernelBackConstraint, LatentPrior
from motionlatent.gplvm.shape_alignment import (
    ShapeAlignmentPrior,
    align_shapes,
    resample_sequence,
    shape_deviation,
)
from motionlatent.pipeline import PipelineResult, run_latent_pipeline
from motionlatent.training import (
    default_optimizer,
    fit_gplvm,
    fit_options,
    fit_staged,
    seed_everything,
)

__all__ = [
    "PAPER_LABELS",
    "VARIANTS",
    "AlignedVariant",
    "FitContext",
    "LatentVariant",
    "PlainVariant",
    "PunchResult",
    "StagedVariant",
    "align_turns",
    "capture_noise_floor",
    "default_variants",
    "mocap_file",
    "run_punch",
]

log = logging.getLogger(__name__)

#: Names of the variants of :func:`default_variants`, in fitting order.
VARIANTS = ("gplvm", "dynamics", "back_constrained", "staged", "aligned")

#: The CMU excerpt's height labels and the paper's names for the same roles.
PAPER_LABELS = {"low": "very low", "middle": "low", "high": "high"}


def _keep_contiguous(factory: Callable[..., torch.optim.Optimizer]) -> Callable[..., Any]:
    """Wrap an optimizer factory to make the parameters contiguous before it sees them.

    Workaround: a GPLVM keeps the memory layout of its initial latents, and the eigenmap
    (``eigh``) and the back-constraint's initial fit (``solve``) return column-major tensors,
    whose gradients ``torch.optim.LBFGS`` cannot ``view`` (it raises). Drop this when the
    GPLVM copies its parameters contiguously.
    """

    @functools.wraps(factory)
    def make(params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
        params = list(params)
        for parameter in params:
            parameter.data = parameter.data.contiguous()
        return factory(params)

    return make


def _gplvm_options(model: Callable[..., GPLVM]) -> dict[str, Any]:
    """Keyword arguments of ``model``: ``GPLVM`` itself or a ``functools.partial`` of it."""
    if model is GPLVM:
        return {}
    if isinstance(model, functools.partial) and model.func is GPLVM and not model.args:
        return dict(model.keywords)
    raise TypeError(
        "model must be GPLVM or a functools.partial of it with keyword arguments only (a "
        f"Hydra `_partial_: true` config of motionlatent.gplvm.GPLVM), got {model!r}"
    )


@dataclass
class FitContext:
    """What every variant's fit shares: the settings of one ``run_punch``.

    Attributes:
        options: ``GPLVM`` keyword arguments of the ``model`` choice (``latent_dim``,
            ``scale_data``, and its ``prior`` / ``back_constraint``, which only the
            ``aligned`` variant takes over; see :attr:`shared`).
        init: ``Z_init`` of the PCA-initialised (plain) variants.
        trainer: ``fit_gplvm`` keyword arguments of every fit.
        arm_dims: columns of the punching arm (the staged eigenmap's subset).
        num_neighbours: ``k`` of the staged eigenmap's graph.
        seed: seeds every fit.
    """

    options: dict[str, Any]
    init: Any
    trainer: dict[str, Any]
    arm_dims: list[int]
    num_neighbours: int
    seed: int

    @property
    def shared(self) -> dict[str, Any]:
        """:attr:`options` without the ``model`` choice's ``prior`` and ``back_constraint``."""
        return {k: v for k, v in self.options.items() if k not in ("prior", "back_constraint")}

    def fit(self, Y: torch.Tensor, lengths: list[int], **options: Any) -> GPLVM:
        """``fit_gplvm`` of a ``GPLVM(Y, sequence_lengths=lengths, **options)``, seeded."""
        seed_everything(self.seed)
        return fit_gplvm(GPLVM(Y, sequence_lengths=lengths, **options), **self.trainer)


class LatentVariant:
    """One way to learn the punches' latent space (a ``run_punch`` variant).

    Subclasses implement :meth:`fit`; the punch runner's config (``conf/runner/punch.yaml``)
    lists them by name with their options, and :func:`default_variants` gives the same set
    in Python.
    """

    def fit(self, context: FitContext, Y: torch.Tensor, lengths: list[int],
            fitted: Mapping[str, GPLVM]) -> GPLVM:
        """A GPLVM fitted to the stacked punches ``Y (N, D)`` in sequences ``lengths``.

        ``fitted`` holds the variants fitted before this one in the same run, by name.
        """
        raise NotImplementedError


@dataclass
class PlainVariant(LatentVariant):
    """The ``model`` choice's shared options, latents from ``init``, plus an optional latent
    ``prior`` (``dynamics``: GPDM) or ``back_constraint`` (``back_constrained``)."""

    prior: LatentPrior | Sequence[LatentPrior] | None = None
    back_constraint: KernelBackConstraint | None = None

    def fit(self, context: FitContext, Y: torch.Tensor, lengths: list[int],
            fitted: Mapping[str, GPLVM]) -> GPLVM:
        options = {**context.shared, "Z_init": context.init}
        if self.prior is not None:
            options["prior"] = self.prior
        if self.back_constraint is not None:
            options["back_constraint"] = self.back_constraint
        return context.fit(Y, lengths, **options)


@dataclass
class StagedVariant(LatentVariant):
    """The paper's recipe (``fit_staged``): a Laplacian eigenmap of the punching arm's
    channels, a GPLVM on those, re-ordered by hand height along latent axis 0, then a GPLVM
    on all channels initialised from it."""

    def fit(self, context: FitContext, Y: torch.Tensor, lengths: list[int],
            fitted: Mapping[str, GPLVM]) -> GPLVM:
        shared = context.shared
        latent_dim = shared.pop("latent_dim", 2)
        return fit_staged(
            Y, context.arm_dims, latent_dim, order=list(range(len(lengths))),
            sequence_lengths=lengths, num_neighbours=context.num_neighbours,
            model_options=shared, seed=context.seed, **context.trainer,
        )


@dataclass
class AlignedVariant(LatentVariant):
    """The staged latents with every punch replaced by one shared shape
    (:func:`align_shapes`, ``separation`` apart), then the ``model`` choice with its priors
    (by default a :class:`ShapeAlignmentPrior`: the paper's future work, one class of
    movements shares its shape in latent space, so start/goal modulation turns one punch into
    another).

    Args:
        separation: :func:`align_shapes` ``separation``.
        start: the variant whose latents are aligned, reused when it was fitted earlier in the
            run; otherwise a :class:`StagedVariant` is fitted first.
    """

    separation: float = 0.5
    start: str = "staged"

    def fit(self, context: FitContext, Y: torch.Tensor, lengths: list[int],
            fitted: Mapping[str, GPLVM]) -> GPLVM:
        staged = fitted.get(self.start)
        if staged is None:
            staged = StagedVariant().fit(context, Y, lengths, fitted)
        Z_init = align_shapes(staged.Z.detach(), lengths, separation=self.separation)
        return context.fit(Y, lengths, **{**context.options, "Z_init": Z_init})


def default_variants(
    dynamics: LatentPrior | None = None,
    back_constraint: KernelBackConstraint | None = None,
    separation: float = 0.5,
) -> dict[str, LatentVariant]:
    """The variants of :data:`VARIANTS`, in that order (``conf/runner/punch.yaml`` lists the
    same): ``dynamics`` defaults to ``DynamicsPrior()``, ``back_constraint`` to
    ``KernelBackConstraint()``."""
    return {
        "gplvm": PlainVariant(),
        "dynamics": PlainVariant(prior=DynamicsPrior() if dynamics is None else dynamics),
        "back_constrained": PlainVariant(
            back_constraint=KernelBackConstraint() if back_constraint is None
            else back_constraint),
        "staged": StagedVariant(),
        "aligned": AlignedVariant(separation=separation),
    }


@dataclass
class PunchResult:
    """Everything ``run_punch`` computed; ``metrics()`` is what the CLI writes.

    Attributes:
        punches: the input punch set.
        labels: labels of the punches used, lowest first (the pipeline's movement order).
        Y: per punch ``(T_m, D)`` the joint data after :func:`align_turns`.
        x: per punch ``(T_m, 3)`` the right hand's path, metres.
        turns: ``(M, D)`` whole turns removed per punch and channel.
        main: the variant whose pipeline run is reported in the paper's schema.
        runs: per variant, the pipeline run (model, latents, CPs, generated movements).
        topology: per variant, :func:`sequence_topology` of its latents.
        pca: per number of components, per-punch reconstruction nMSE ``(M,)``.
        noise_floor: :func:`capture_noise_floor` of the joint data.
        held_out: the held-out interpolation check (``None`` if not run).
    """

    punches: PunchSet
    labels: list[str]
    Y: list[torch.Tensor]
    x: list[torch.Tensor]
    turns: torch.Tensor
    main: str
    runs: dict[str, PipelineResult]
    topology: dict[str, dict[str, float]]
    pca: dict[int, torch.Tensor]
    noise_floor: float
    held_out: PipelineResult | None = None
    heights: list[float] = field(default_factory=list)

    @property
    def pipeline(self) -> PipelineResult:
        """The main variant's pipeline run."""
        return self.runs[self.main]

    @property
    def model(self) -> GPLVM:
        """The main variant's GPLVM (what the CLI exports)."""
        return self.pipeline.model

    def metrics(self) -> dict[str, Any]:
        """The main run in the pipeline's schema (1e-3), plus baselines, variants, topology.

        Extra keys: ``pca2`` / ``pca10`` / ``gplvm`` (reconstruction nMSE in joint space, mean
        and std over punches; ``gplvm`` is the plain variant, or the main one if the plain
        variant was not run), ``topology`` and ``variants`` (per variant), ``noise_floor``,
        ``noise_variance_relative`` (the GPLVM's noise over the mean variance of its
        normalised data, 1e-3), ``latent_normaliser``, ``punches``, ``turns`` and
        ``held_out_check`` (with ``blend_baseline``: the held-out punch against the average
        of its neighbours' joint trajectories, the reference for the interpolation).
        """
        out = self.pipeline.metrics()
        out["variant"] = self.main
        out["movements"]["labels"] = self.labels
        for k, errors in self.pca.items():
            out[f"pca{k}"] = summarise(errors)
        plain = self.runs.get("gplvm", self.pipeline)
        out["gplvm"] = {**_cell(plain, "reconstruction", "joint"),
                        "variant": "gplvm" if "gplvm" in self.runs else self.main}
        out["topology"] = self.topology
        out["variants"] = {name: _summary(run) for name, run in self.runs.items()}
        out["noise_floor"] = {
            "joint": self.noise_floor / NMSE_UNITS,
            "method": "upper bound of the white-noise nMSE from second differences "
                      "(var / 6) of the captured joint data, 1e-3",
        }
        out["noise_variance_relative"] = _relative_noise(self.model) / NMSE_UNITS
        latents = torch.cat([self.pipeline.Z[m] for m in self.pipeline.train])
        out["latent_normaliser"] = {
            "variance": nmse_normaliser(latents).tolist(),
            "lengthscale": float(self.model.lengthscale.detach()),
            "note": "latent nMSE divides by these per-dimension variances of the main "
                    "variant's training latents; joint and task errors do not depend on them",
        }
        out["punches"] = {
            label: {"frames": list(self.punches.punches[self.punches.labels.index(label)]
                                   .frame_range),
                    "hand_height": height, "paper_label": PAPER_LABELS.get(label, label)}
            for label, height in zip(self.labels, self.heights)
        }
        names = self.punches.channel_names
        out["turns"] = {
            label: {names[d]: int(k[d]) for d in torch.nonzero(k).flatten().tolist()}
            for label, k in zip(self.labels, self.turns)
        }
        out["held_out_check"] = None if self.held_out is None else {
            "held_out": self.labels[self.held_out.held_out],
            "representative": self.labels[self.held_out.representative],
            "neighbours": [self.labels[m] for m in self.held_out.neighbours],
            **summarise_cells(self.held_out.errors),
            "interpolated_confidence": self.held_out.interpolated_confidence,
            "blend_baseline": self._blend_baseline(),
        }
        return out

    def _blend_baseline(self) -> dict[str, float]:
        """nMSE (1e-3) of the held-out punch against the average of its two neighbours'
        joint trajectories at common normalised times: what blending them can achieve."""
        run = self.held_out
        target = self.Y[run.held_out]
        first, second = (resample_sequence(self.Y[m], len(target)) for m in run.neighbours)
        blend = 0.5 * (first + second)
        x_blend = self.punches.robot.fk(self.punches.to_q(blend))
        return {
            "joint": float(nmse(blend, target, nmse_normaliser(torch.cat(self.Y)))) / NMSE_UNITS,
            "task": float(nmse(x_blend, self.x[run.held_out], nmse_normaliser(torch.cat(self.x))))
            / NMSE_UNITS,
        }

    def generated(self) -> dict[str, torch.Tensor]:
        """The main run's generated punches ``(T, D)`` by name (``fitted_middle``, ...)."""
        run = self.pipeline
        labels = self.labels
        out = {f"fitted_{labels[run.representative]}": run.q_fitted}
        out.update({f"modulated_{labels[m]}": q for m, q in zip(run.modulated, run.q_modulated)})
        first, second = (labels[m] for m in run.neighbours)
        out[f"interpolated_{first}_{second}"] = run.q_interpolated
        return out

    def export_bvh(self, directory: str | os.PathLike) -> list[Path]:
        """Write the generated punches (``generated_<name>.bvh``) and the captured ones
        (``captured_<label>.bvh``) with the take's skeleton; returns the paths.

        Labels come from the data (keys of ``frame_ranges``): each becomes a file name only
        through :func:`~motionlatent._io.safe_filename` (``captured_../../x`` ->
        ``captured_.._.._x``), every
        file is placed with :func:`~motionlatent._io.path_within` ``directory``, and labels
        that would share a file name are refused (``ValueError``) before anything is written.
        """
        directory = Path(directory)
        generated = self.generated()
        names = unique_filenames(
            [f"generated_{name}" for name in generated]
            + [f"captured_{label}" for label in self.labels], "punch file name")
        targets = [path_within(directory, f"{name}.bvh") for name in names]
        movements = [*generated.values(), *self.Y]
        return [self.punches.to_bvh(Y, path) for Y, path in zip(movements, targets)]


def _cell(run: PipelineResult, column: str, space: str) -> dict[str, float | None]:
    """``{"mean", "std"}`` (1e-3) of one cell of a pipeline run."""
    return summarise(run.errors[column][space])


def _relative_noise(model: GPLVM) -> float:
    return float(model.noise_variance.detach() / model.Y.var(dim=0, correction=0).mean())


def _summary(run: PipelineResult) -> dict[str, Any]:
    """Mean errors (1e-3) of one variant's run, its noise and how far its shapes differ."""
    lengths = [len(run.Z[m]) for m in run.train]
    return {
        **{column: {space: _cell(run, column, space)["mean"] for space in SPACES}
           for column in COLUMNS},
        "noise_variance": float(run.model.noise_variance.detach()),
        "noise_variance_relative": _relative_noise(run.model) / NMSE_UNITS,
        "lengthscale": float(run.model.lengthscale.detach()),
        "shape_deviation": float(shape_deviation(run.model.Z.detach(), lengths)),
    }


def _index(labels: list[str], label: str, role: str) -> int:
    if label not in labels:
        raise ValueError(f"{role} {label!r} is not a punch label; the punches are {labels}")
    return labels.index(label)


def run_punch(
    punches: PunchSet,
    *,
    policy: DiscreteDMP | None = None,
    model: Callable[..., GPLVM] | None = None,
    init: Any = None,
    trainer: Mapping[str, Any] | None = None,
    variants: Sequence[str] | Mapping[str, LatentVariant] = VARIANTS,
    main: str = "aligned",
    representative: str = "middle",
    modulate_to: Sequence[str] = ("high", "low"),
    interpolate: Sequence[str] = ("middle", "high"),
    held_out_check: bool = True,
    dynamics: LatentPrior | None = None,
    back_constraint: KernelBackConstraint | None = None,
    num_neighbours: int = 10,
    separation: float = 0.5,
    whole_turns: bool = True,
    pca_components: Sequence[int] = (2, 10),
    seed: int = 0,
    num_threads: int | str | None = "auto",
    device: torch.device | str | None = None,
    interpolation: str = "representative",
) -> PunchResult:
    """Run the punch experiment (see the module docstring).

    Args:
        punches: the selected punches (``load_punches``).
        policy: an unfitted discrete DMP; ``None``: ``DiscreteDMP(scale_forcing=False)``.
            A punch runs from rest to rest, so its latent start and goal nearly coincide and
            the scaled form (``s = g - z0``) would divide by that small difference.
        model: ``GPLVM`` or a partial of it: the options every variant shares
            (``latent_dim``, ``scale_data``, ...); its ``prior`` / ``back_constraint`` are
            used by the ``aligned`` variant only. ``None``: ``scale_data=True`` (the nMSE
            weighs every channel alike, so does the fit) and ``ShapeAlignmentPrior()``.
        init: ``Z_init`` of the plain variants (``gplvm``, ``dynamics``,
            ``back_constrained``; ``None``: PCA).
        trainer: keyword arguments of ``fit_gplvm`` for every fit (``fit_options``);
            ``None``: 60 steps (the NLL keeps creeping down as the noise variance shrinks
            towards its floor; the latents have long settled).
        variants: the variants to fit: names among :data:`VARIANTS` (built by
            :func:`default_variants` from ``dynamics``, ``back_constraint`` and
            ``separation``; ``main`` is always fit), or a mapping of names to
            :class:`LatentVariant` objects (fit in its order; it must hold ``main``).
        main: the variant reported in the paper's schema and exported.
        representative: label of the punch the CP is fitted on (the paper's "low" punch is
            the CMU "middle").
        modulate_to: labels of the punches the CP is modulated to.
        interpolate: labels of the two punches whose CP parameters are averaged for the
            new punch.
        held_out_check: also run ``main`` with the middle punch (by height) left out of the
            latent space, the CP fitted on the lowest, modulated to the highest and a punch
            interpolated between them, compared with the left-out one (the interpolation's
            ground truth). Needs three punches.
        dynamics: prior of the named ``dynamics`` variant (``None``: ``DynamicsPrior()``).
        back_constraint: of the named ``back_constrained`` variant (``None``: the default
            ``KernelBackConstraint()``).
        num_neighbours: ``k`` of the staged eigenmap's graph and of the topology measures.
        separation: :func:`align_shapes` ``separation`` of the named ``aligned`` variant.
        whole_turns: apply :func:`align_turns` first.
        pca_components: numbers of PCA components for the linear baseline.
        seed: seeds every fit.
        num_threads: torch threads during the run (restored afterwards); ``None`` keeps
            torch's setting; ``"auto"`` (default): ``threads.recommended_threads`` of the
            number of frames, one for the CMU punches (``motionlatent.threads`` says why).
        interpolation: ``run_latent_pipeline``'s reading of the new punch; default the
            paper's ``"representative"``. Measured with the ``aligned`` variant on both
            shared takes, ``"conditioned"`` gives the same held-out check to the last digit:
            the 2-punch fit's length-scale (0.002-0.011) is far below the neighbours'
            separation, so either latent path decodes to one constant pose, the data mean
            (``interpolated_confidence`` 0, a warning says so). The punch leave-one-out
            (``run_punch_loo``) is the experiment whose new punches hold up.
        device: where the fits, DMPs, IK and decoding run (``motionlatent.devices``; e.g.
            ``"cuda"``); ``None``: the enclosing ``devices.using`` block's, else the CPU.
            A bad name or a missing GPU fails before any work.

    Returns:
        The :class:`PunchResult`.

    Raises:
        ValueError: on unknown labels or variants, or roles that do not fit together.
    """
    # `device`: the fits, the DMPs, IK and decoding run there; results come back to the CPU
    # (run_latent_pipeline returns at the boundary), so the scores below see CPU tensors.
    with devices.using(device):
        policy = DiscreteDMP(scale_forcing=False) if policy is None else policy
        if model is None:
            model = functools.partial(GPLVM, latent_dim=2, scale_data=True,
                                      prior=ShapeAlignmentPrior())
        options = _gplvm_options(model)
        chosen = _chosen_variants(variants, main, dynamics, back_constraint, separation)
        used = _used_punches(punches, representative, modulate_to, interpolate)
        labels = [punches.labels[i] for i in used]
        if held_out_check and len(labels) != 3:
            raise ValueError(f"held_out_check needs three punches, the roles name {labels}")
        heights = [punches.punches[i].hand_height for i in used]
        Y_list = [punches.Y_list[i] for i in used]
        if whole_turns:
            rotation_dims = np.flatnonzero(punches.skeleton.bvh.rotation_mask[punches.channels])
            Y_list, turns = align_turns(Y_list, rotation_dims)
            log.info("whole turns removed per punch: %s",
                     {label: int(k.abs().sum()) for label, k in zip(labels, turns)})
        else:
            turns = torch.zeros(len(Y_list), punches.dim, dtype=torch.long)

        def to_task(Y: torch.Tensor) -> torch.Tensor:
            return punches.robot.fk(punches.to_q(Y))

        x_list = [to_task(Y) for Y in Y_list]
        Y_train = torch.cat(Y_list)
        lengths = [len(Y) for Y in Y_list]
        normaliser = nmse_normaliser(Y_train)
        pca = {}
        for k in pca_components:
            reconstructed = PCA(k).fit(Y_train).reconstruct().split(lengths)
            pca[k] = torch.stack([nmse(r, Y, normaliser) for r, Y in zip(reconstructed, Y_list)])

        trainer = {"max_steps": 60, **fit_options(trainer)}
        trainer["optimizer"] = _keep_contiguous(trainer.get("optimizer") or default_optimizer)
        context = FitContext(options=options, init=init, trainer=trainer,
                             arm_dims=list(punches.arm_dims), num_neighbours=num_neighbours,
                             seed=seed)
        pipeline = functools.partial(run_latent_pipeline, Y_list, x_list, dt=punches.frame_time,
                                     to_task=to_task, policy=policy,
                                     interpolation=interpolation)
        models: dict[str, GPLVM] = {}
        runs: dict[str, PipelineResult] = {}
        topology: dict[str, dict[str, float]] = {}
        held_out = None
        if num_threads == "auto":
            num_threads = threads.recommended_threads(sum(lengths))
        with threads.num_threads(num_threads):
            for name, variant in chosen.items():
                models[name] = variant.fit(context, Y_train, lengths, models)
                runs[name] = pipeline(
                    model=models[name], held_out=None, name=f"punches ({name})",
                    representative=labels.index(representative),
                    neighbours=(labels.index(interpolate[0]), labels.index(interpolate[1])),
                )
                topology[name] = sequence_topology(list(models[name].Z.detach().split(lengths)),
                                                   Y_list, heights, num_neighbours=num_neighbours)
                log.info("variant %s: topology %s; modulated nMSE (1e-3) joint %.4g, task %.4g",
                         name, topology[name], _cell(runs[name], "modulated", "joint")["mean"],
                         _cell(runs[name], "modulated", "task")["mean"])
            if held_out_check:
                def fit_main(Y: torch.Tensor, sequence_lengths: Sequence[int]) -> GPLVM:
                    return chosen[main].fit(context, Y, list(sequence_lengths), {})

                held_out = pipeline(
                    fit_model=fit_main, representative=0, held_out=1, neighbours=(0, 2),
                    name=f"punches ({main}, middle held out)",
                )
        return PunchResult(
            punches=punches, labels=labels, Y=Y_list, x=x_list, turns=turns, main=main, runs=runs,
            topology=topology, pca=pca, noise_floor=capture_noise_floor(Y_list, normaliser),
            held_out=held_out, heights=heights,
        )


def _chosen_variants(
    variants: Sequence[str] | Mapping[str, LatentVariant], main: str,
    dynamics: LatentPrior | None, back_constraint: KernelBackConstraint | None,
    separation: float,
) -> dict[str, LatentVariant]:
    """The variants to fit, by name, in fitting order; checks them and ``main``."""
    if isinstance(variants, Mapping):
        chosen = dict(variants)
        bad = {name: type(v).__name__ for name, v in chosen.items()
               if not isinstance(v, LatentVariant)}
        if bad:
            raise ValueError(f"variants must map names to LatentVariant objects, got {bad}")
        if main not in chosen:
            raise ValueError(f"main {main!r} is not among the variants {list(chosen)}")
        return chosen
    if isinstance(variants, str) or main not in VARIANTS or any(
            v not in VARIANTS for v in variants):
        raise ValueError(f"variants and main must be among {VARIANTS}, got {variants!r} "
                         f"and {main!r}")
    defaults = default_variants(dynamics, back_constraint, separation)
    return {name: variant for name, variant in defaults.items()
            if name in variants or name == main}


def _used_punches(punches: PunchSet, representative: str, modulate_to: Sequence[str],
                  interpolate: Sequence[str]) -> list[int]:
    """Indices of the punches the roles name, lowest hand first; checks the roles."""
    labels = punches.labels
    used = {_index(labels, label, "role") for label in (representative, *modulate_to)}
    if len(interpolate) != 2 or interpolate[0] == interpolate[1]:
        raise ValueError(f"interpolate must name two different punches, got {interpolate}")
    if representative in modulate_to or not set(interpolate) <= {representative, *modulate_to}:
        raise ValueError(
            "the CP is modulated to every punch used except the representative: modulate_to "
            f"{list(modulate_to)} must exclude the representative {representative!r} and, "
            f"with it, include both punches of interpolate {list(interpolate)}"
        )
    if len(used) < 2:
        raise ValueError(f"the roles name fewer than two punches: {representative!r}, "
                         f"{list(modulate_to)}")
    return sorted(used, key=lambda i: punches.punches[i].hand_height)

