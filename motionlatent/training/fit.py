"""One-call GPLVM fits: defaults for the Python API, the pipeline and the paper's staged recipe.

- ``fit_gplvm(model, ...)``: train an existing GPLVM (L-BFGS until the NLL plateaus);
  ``coarse_stride=k`` first fits a copy on every ``k``-th point of each sequence and starts
  from it (``coarse_copy``, ``initialise_from_coarse``); ``coarse_stride=(50, 10)`` does so
  over several levels, coarsest first.
- ``fit_latent_space(Y, latent_dim, ...)``: build a GPLVM (PCA init) and fit it.
- ``fit_staged(Y, subset_dims, ...)``: eigenmap on a subset of the data dimensions ->
  GPLVM on that subset -> GPLVM on all dimensions initialised from it (optionally with the
  sequences re-ordered along a latent axis), as the paper did for the punches.
- ``LatentSpaceFitter``: a callable ``(Y, sequence_lengths=None) -> GPLVM`` assembled from
  config pieces (model partial, init partial, trainer options, seed).
- ``fit_options(trainer)``: the ``fit_gplvm`` keyword arguments of a trainer choice (a
  mapping, or a ``functools.partial`` of ``fit_gplvm``: what ``conf/trainer/`` builds).
"""

from __future__ import annotations

import functools
import logging
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from motionlatent import devices, threads
from motionlatent._checks import as_matrix, check_count
from motionlatent.gplvm.init import check_laplacian_options, init_laplacian, order_sequences
from motionlatent.gplvm.kernels import squared_distances
from motionlatent.gplvm.model import GPLVM
from motionlatent.gplvm.priors import sequence_slices
from motionlatent.gplvm.sparse import SparseGPLVM, StochasticSparseGPLVM
from motionlatent.training.callbacks import (
    Callback,
    EarlyStopping,
    ProgressLog,
    Timer,
    TQDMProgressBar,
    interactive_output,
)
from motionlatent.training.gplvm_module import (
    GPLVMLitModule,
    OptimizerFactory,
    default_optimizer,
)
from motionlatent.training.loggers import Logger
from motionlatent.training.seed import seed_everything
from motionlatent.training.trainer import Trainer

__all__ = [
    "COARSE_OPTIMIZER",
    "LatentSpaceFitter",
    "check_fitter",
    "coarse_copy",
    "fit_gplvm",
    "fit_latent_space",
    "fit_options",
    "fit_staged",
    "initialise_from_coarse",
]

log = logging.getLogger(__name__)

#: The coarse levels' optimizer under ``fit_gplvm(coarse_stride=..., optimizer=None)``: the
#: default L-BFGS with ``inverse_hessian="auto"``, i.e. the dense inverse Hessian on levels of
#: at most ``lbfgs.DENSE_MAX_PARAMETERS_PER_PAIR`` parameters per history pair (the stride-50
#: level of the ``coarse_to_fine`` benchmark: 603 parameters, 600 pairs), the compact one
#: above. Measured on that benchmark in three interleaved pairs of runs: the coarse levels
#: took 0.7, 2.2 and 4.0 s less CPU (of 38-44 s; 45 fewer evaluations in the stride-50
#: level) and the full fit's bound at 50 s of CPU was better; the full fit keeps the compact
#: default, which the dense form did not beat on the exact N = 256 fit
#: (scripts/benchmarks/NOTES.md).
COARSE_OPTIMIZER: OptimizerFactory = functools.partial(default_optimizer, inverse_hessian="auto")


def fit_gplvm(
    model: GPLVM,
    *,
    optimizer: OptimizerFactory | None = None,
    max_steps: int = 500,
    min_rel_delta: float = 1e-9,
    patience: int = 3,
    callbacks: Iterable[Callback] = (),
    logger: Logger | Sequence[Logger] | None = None,
    enable_progress_bar: bool | None = None,
    ckpt_path: str | None = None,
    seed: int | None = None,
    hyperparameter_scale: float = 1.0,
    num_threads: int | str | None = "auto",
    default_root_dir: str | Path = ".",
    name: str = "GPLVM fit",
    device: str | torch.device | None = None,
    coarse_stride: int | Sequence[int] | None = None,
    coarse_min_rel_delta: float | None = None,
    max_time_s: float | None = None,
) -> GPLVM:
    """Train ``model`` in place with a ``Trainer`` and early stopping; returns it.

    A fit that ends at ``max_steps`` or ``max_time_s`` before the plateau test passed warns
    (``UserWarning``, once per call site) and says so in its log line.

    Args:
        model: the GPLVM.
        optimizer: optimizer factory (default: full-batch L-BFGS with strong Wolfe).
        max_steps: trainer steps (each up to 20 L-BFGS iterations by default).
        min_rel_delta: relative NLL improvement below which a step counts as a plateau.
        patience: plateau steps in a row before stopping.
        callbacks: extra callbacks (``ModelCheckpoint``, ...).
        logger: loss-curve logger(s).
        enable_progress_bar: ``True``: a tqdm bar; ``False``: none; ``None`` (default): a
            bar in a terminal or notebook, else a :class:`ProgressLog` line every 10 s.
        ckpt_path: resume from this checkpoint.
        seed: seed the trainer (only matters for stochastic optimizers).
        hyperparameter_scale: preconditioning of the hyperparameters
            (``GPLVMLitModule``; 1: none).
        num_threads: intra-op threads during the fit (restored afterwards): an int,
            ``"auto"`` (:func:`motionlatent.threads.recommended_threads` for the size of this
            model's factorisations: ``N``, or ``M`` for a sparse model) or ``None`` (leave torch's and the BLAS's settings alone).
        default_root_dir: where ``ModelCheckpoint(dirpath=None)`` writes.
        name: what progress lines call this fit.
        device: fit on this device (e.g. ``"cuda"``; ``None``: the :func:`devices.using`
            block's, else where the model is). The model comes back on the device it came
            on (it is trained in place, and its caller holds it there). Off the CPU the
            likelihood makes no host synchronisation per evaluation
            (``gplvm.likelihood``); the L-BFGS line search makes a few per iteration
            (``training.lbfgs``) and Adam one per ``DEVICE_SYNC_INTERVAL`` steps
            (``training.trainer``).
        coarse_stride: ``k >= 2``: coarse-to-fine. First a copy of the model on every
            ``k``-th point of each sequence (:func:`coarse_copy`) is fitted with the same
            options (without ``callbacks``, ``logger``), then ``model`` starts from it
            (:func:`initialise_from_coarse`) and is fitted as usual. ``None`` (default):
            one fit from the model's own start. On the skeleton data of
            ``scripts/benchmarks/bench_sparse.py`` (``SparseGPLVM``, N = 10^4, D = 74,
            M = 100) ``k = 10`` reached the bound of a 240 s plain fit (144 s of CPU)
            after 45 s of CPU, coarse fit included, and ended lower (-3.99e5 against
            -3.77e5, nMSE 0.0170 against 0.0179; scripts/benchmarks/NOTES.md). At
            N = 10^5 of the same data the coarse fit alone (stopped by a 300 s CPU budget)
            copied to all points gave nMSE 0.019 and a bound of -3.96e6 where
            ``StochasticSparseGPLVM`` with Adam reached 0.036 and -1.55e6 in as much CPU
            (``scripts/benchmarks/bench_sparse_budget.py``; with natural-gradient steps
            for ``q(u)``, 0.034 and -1.82e6). A sequence ``(k_1, ...,
            k_L)``, decreasing, each a multiple of the next (e.g. ``(50, 10)``): several
            levels, the coarsest first, each fitted from the one before (the ``k_L`` copy
            is fitted with ``coarse_stride=(k_1 / k_L, ...)``), the full model last. On
            the benchmark above ``(50, 10)`` (the ``trainer=coarse_to_fine`` preset) found
            a better basin than ``10``: -4.41e5 against -3.94e5 after 150 s of CPU, nMSE
            0.0153 against 0.0173, with both coarse levels converged (1e-7) in 32 s of CPU
            against 40 for the single one (``(100, 10)``: -4.31e5; ``(20, 10)``: -4.04e5;
            ``(10, 2)`` spent 150 s in its stride-2 level). On two other draws of the
            data the stride-10 level again ended lower from the stride-50 one, but took
            1.4-1.8x the CPU (scripts/benchmarks/NOTES.md, fifth pass).
            With ``optimizer=None`` the coarse levels are fitted by :data:`COARSE_OPTIMIZER`
            (the default L-BFGS, with the dense inverse Hessian on small levels).
        coarse_min_rel_delta: the coarse fits' plateau test (``None``: ``min_rel_delta``).
            Looser is sooner but may leave a worse basin: on the benchmark above 1e-5
            (against 1e-7) reached -3.4e5 in 18 s of CPU instead of 45, then stalled at
            -3.82e5 where the 1e-7 start went on to -4.05e5.

        max_time_s: a wall-time budget in seconds for the whole call, coarse fit included
            (a :class:`Timer`; the fit overruns it by at most one trainer step); ``None``:
            none. The coarse fit may spend all of it, and the full fit then takes one step
            from the coarse start.

    Raises:
        ValueError: a bad ``device``, or one this machine lacks (before any work); a bad
            ``coarse_stride`` (see :func:`_coarse_levels`; a level that would keep fewer
            points than a sparse model's inducing inputs, before any fit), or one given with
            ``ckpt_path`` (a resumed fit has its start); a ``max_time_s`` that is not a
            positive number.
    """
    target = devices.requested(device)
    timer = None if max_time_s is None else Timer(max_time_s)
    started = time.monotonic()
    if coarse_stride is not None:
        strides = _coarse_levels(coarse_stride)
        if ckpt_path is not None:
            raise ValueError("coarse_stride and ckpt_path exclude each other: a resumed fit "
                             "continues from its checkpoint, not from a coarse fit")
        _coarse_rows(model, strides[0])  # the fewest points: fail before any fit
        stride = strides[-1]
        coarse, index = coarse_copy(model, stride)
        # The coarser levels, as strides of the coarse copy: its every (s / stride)-th point
        # is the model's every s-th (_coarse_levels checked that stride divides s).
        inner = tuple(s // stride for s in strides[:-1]) or None
        fit_gplvm(coarse, optimizer=COARSE_OPTIMIZER if optimizer is None else optimizer,
                  max_steps=max_steps,
                  min_rel_delta=min_rel_delta if coarse_min_rel_delta is None
                  else coarse_min_rel_delta, patience=patience,
                  enable_progress_bar=enable_progress_bar, seed=seed,
                  hyperparameter_scale=hyperparameter_scale, num_threads=num_threads,
                  default_root_dir=default_root_dir,
                  name=f"{name} (coarse: 1 point in {stride})", device=device,
                  coarse_stride=inner, coarse_min_rel_delta=coarse_min_rel_delta,
                  max_time_s=max_time_s)
        initialise_from_coarse(model, coarse, index)
        if timer is not None:  # what the coarse fit left of the budget (one step at least)
            timer = Timer(max(max_time_s - (time.monotonic() - started), 1e-9))
    stopping = EarlyStopping(min_rel_delta=min_rel_delta, patience=patience)
    extra = list(callbacks) + ([] if timer is None else [timer])
    if enable_progress_bar is None:
        if not any(isinstance(c, (TQDMProgressBar, ProgressLog)) for c in extra):
            extra.insert(0, TQDMProgressBar() if interactive_output() else ProgressLog(name=name))
        enable_progress_bar = False
    trainer = Trainer(
        max_steps=max_steps,
        callbacks=[stopping, *extra],
        logger=logger,
        enable_progress_bar=enable_progress_bar,
        seed=seed,
        default_root_dir=default_root_dir,
    )
    module = GPLVMLitModule(model, optimizer=optimizer, hyperparameter_scale=hyperparameter_scale)
    if num_threads == "auto":
        # Sized by the model's factorisations: N x N for the exact GPLVM, M x M for a sparse
        # one, whose (M, N) products are thin (two threads cost 5x the CPU per evaluation at
        # N = 10^4, M = 100 on a loaded 2-core machine: scripts/benchmarks/NOTES.md).
        num_threads = threads.recommended_threads(getattr(model, "num_inducing",
                                                          model.num_data))
    home = model.Y.device
    if target is not None:
        model.to(target)
    with threads.num_threads(num_threads):
        trainer.fit(module, ckpt_path=ckpt_path)
        with torch.no_grad():
            final = float(model.nll())
    model.to(home)
    capped = stopping.stopped_step is None and trainer.global_step >= max_steps
    timed_out = (stopping.stopped_step is None and not capped and timer is not None
                 and timer.stopped_step is not None)
    log.info(
        "GPLVM (N=%d, D=%d, q=%d): nll %.6g after %d steps, %d evaluations%s",
        model.num_data,
        model.data_dim,
        model.latent_dim,
        final,
        trainer.global_step,
        trainer.num_evaluations,
        " (stopped at max_steps, not converged)" if capped else
        f" (stopped at max_time_s={max_time_s:g}, not converged)" if timed_out else
        "" if stopping.stopped_step is None else " (converged)",
    )
    if timed_out:
        warnings.warn(
            f"{name} stopped at its time budget max_time_s={max_time_s:g} before its "
            f"relative NLL change stayed below min_rel_delta={min_rel_delta:g} for "
            f"{patience} steps", UserWarning, stacklevel=2,
        )
    if capped:
        warnings.warn(
            f"{name} stopped at max_steps={max_steps} before its relative NLL change stayed "
            f"below min_rel_delta={min_rel_delta:g} for {patience} steps; raise max_steps "
            "(trainer.max_steps) if the latents have not settled",
            UserWarning, stacklevel=2,
        )
    return model


def _coarse_levels(coarse_stride: int | Sequence[int]) -> tuple[int, ...]:
    """The strides of a ``fit_gplvm(coarse_stride=...)`` option, coarsest first.

    ``k`` is the one level ``(k,)``; a sequence ``(k_1, ..., k_L)`` must decrease strictly,
    each ``k_i >= 2`` a multiple of ``k_(i+1)``, so that every level's points are a subset
    of the next level's (every ``k_i``-th point of a sequence is every ``k_i / k_(i+1)``-th
    of the ``k_(i+1)``-level's points of it: :func:`coarse_copy` of a coarse copy).

    Raises:
        ValueError: an empty sequence, a stride that is not an integer >= 2, or levels that
            do not decrease or do not divide each other.
    """
    if isinstance(coarse_stride, (str, bytes)) or not isinstance(coarse_stride, Iterable):
        return (check_count(coarse_stride, "coarse_stride", 2),)
    strides = tuple(check_count(k, "coarse_stride", 2) for k in coarse_stride)
    if not strides:
        raise ValueError("coarse_stride must be an integer >= 2 or a non-empty sequence of them")
    for coarser, finer in zip(strides, strides[1:]):
        if coarser <= finer or coarser % finer:
            raise ValueError(
                f"coarse_stride levels must decrease, each a multiple of the next (so each "
                f"level's points are among the next one's), got {list(strides)}"
            )
    return strides


def _coarse_rows(model: GPLVM, stride: int) -> list[torch.Tensor]:
    """The rows of each sequence of ``model`` that :func:`coarse_copy` keeps (CPU indices),
    after checking that a copy on them can be made (its ``Raises``)."""
    stride = check_count(stride, "stride", 2)
    if type(model) not in (GPLVM, SparseGPLVM):
        raise ValueError(f"coarse-to-fine fits a GPLVM or SparseGPLVM, got {type(model).__name__}")
    if model.back_constraint is not None:
        raise ValueError("coarse-to-fine needs free latents, and this model is back-constrained")
    slices = sequence_slices(model.num_data, model.sequence_lengths)
    rows = [torch.arange(part.start, part.stop, stride) for part in slices]
    kept = sum(len(r) for r in rows)
    if isinstance(model, SparseGPLVM) and model.num_inducing > kept:
        raise ValueError(
            f"coarse_stride = {stride} keeps {kept} of {model.num_data} points, "
            f"fewer than the {model.num_inducing} inducing inputs: use a smaller stride"
        )
    if not 1 <= model.latent_dim < kept:
        raise ValueError(f"coarse_stride = {stride} keeps {kept} points, too few for "
                         f"latent_dim = {model.latent_dim}: use a smaller stride")
    return rows


def coarse_copy(model: GPLVM, stride: int) -> tuple[GPLVM, torch.Tensor]:
    """A copy of ``model`` on every ``stride``-th point of each of its sequences.

    The rows kept are ``0, stride, 2 stride, ...`` of each sequence of
    ``model.sequence_lengths`` (the whole data as one sequence if ``None``), so the copy
    has ``ceil(n / stride)`` points per sequence of ``n`` and its own
    ``sequence_lengths``. It starts from the model's present state: those rows' latents,
    the hyperparameters, the noise floor, the priors (copies, with their present
    parameters), for a :class:`SparseGPLVM` the inducing inputs and options. It sees the
    data in the model's own normalisation (not re-centred or re-scaled on the subset), so
    every parameter means the same in both and :func:`initialise_from_coarse` can copy
    them back.

    Args:
        model: a :class:`GPLVM` or :class:`SparseGPLVM` with free latents.
        stride: ``>= 2``.

    Returns:
        ``(coarse, index)``: the new model and the ``(n,)`` rows of ``model`` it holds.

    Raises:
        ValueError: ``stride`` not an integer >= 2, a model of another class or with a
            back-constraint, or a subset with fewer points than the latent dimension
            allows or than a sparse model's inducing inputs.
    """
    rows = _coarse_rows(model, stride)
    index = torch.cat(rows).to(model.Y.device)
    options: dict[str, Any] = {}
    if isinstance(model, SparseGPLVM):
        options = {**model.sparse_options, "inducing_init": model.inducing.detach()}
    with torch.no_grad():
        Y = model.Y[index]
        coarse = type(model)(
            Y * model.data_scale + model.data_mean, model.latent_dim,
            Z_init=model.Z[index], prior=list(model.priors),
            sequence_lengths=None if model.sequence_lengths is None else [
                len(r) for r in rows],
            scale_data=model.scale_data, signal_variance=float(model.signal_variance),
            lengthscale=float(model.lengthscale), noise_variance=float(model.noise_variance),
            min_noise_variance=float(model.min_noise_variance), dtype=model.Y.dtype, **options,
        )
        coarse.Y = Y.clone()  # the model's normalisation, not the subset's own
        coarse.data_mean.copy_(model.data_mean)
        coarse.data_scale.copy_(model.data_scale)
        for name, parameter in coarse.named_parameters():  # exact copies, not via softplus
            if name != "latents":
                parameter.copy_(model.get_parameter(name))
    return coarse, index


#: Rows of the data per block of the nearest-neighbour search in :func:`initialise_from_coarse`.
_NEAREST_BLOCK = 4096


@torch.no_grad()
def initialise_from_coarse(model: GPLVM, coarse: GPLVM, index: torch.Tensor) -> GPLVM:
    """Start ``model`` from a fitted :func:`coarse_copy` of it; returns ``model``.

    Every parameter of ``coarse`` but the latents (hyperparameters, inducing inputs, the
    priors' parameters) is copied into ``model``; the rows ``index`` take their fitted
    latents and every other point the latent of the coarse point nearest to it in the
    (normalised) data space. Interpolating the latents along each sequence instead started
    the skeleton benchmark's fit at a bound of +3.5e6 against -3.1e5 (latents of frames
    ten apart need not be close: the GPLVM keeps similar data close, not neighbours in
    time). Costs one ``N x n`` distance search, in blocks of 4096 rows.

    ``model`` may also be a :class:`StochasticSparseGPLVM` started from a fitted collapsed
    ``SparseGPLVM`` copy (``coarse_copy`` of a ``SparseGPLVM`` on the same data): it takes
    the same parameters and then its ``q(u)`` at the collapsed optimum
    (:meth:`~StochasticSparseGPLVM.optimal_q_`), so mini-batch training starts from the
    coarse fit and its ``reconstruct()`` is the collapsed model's at the same state
    (scripts/benchmarks/bench_sparse_budget.py, ``coarse_stochastic``).

    Raises:
        ValueError: ``coarse`` is not a model of the same class (or, for a
            ``StochasticSparseGPLVM``, a ``SparseGPLVM``) and latent dimension with
            ``index.numel()`` points of ``model``'s data dimension.
    """
    index = torch.as_tensor(index, device=model.Y.device).long()
    stochastic = type(model) is StochasticSparseGPLVM and type(coarse) is SparseGPLVM
    if ((type(coarse) is not type(model) and not stochastic)
            or coarse.latent_dim != model.latent_dim
            or coarse.data_dim != model.data_dim or index.shape != (coarse.num_data,)):
        raise ValueError(
            f"coarse must be a {type(model).__name__} of latent_dim {model.latent_dim} on "
            f"{index.numel()} rows of D = {model.data_dim}, got a {type(coarse).__name__} "
            f"of latent_dim {coarse.latent_dim} on {coarse.num_data} x {coarse.data_dim}"
        )
    for name, parameter in coarse.named_parameters():
        if name != "latents":
            model.get_parameter(name).copy_(parameter)
    Z_coarse = coarse.Z.detach().to(model.Y.device)
    nearest = torch.cat([
        squared_distances(model.Y[start:start + _NEAREST_BLOCK], coarse.Y.to(model.Y.device))
        .argmin(dim=1) for start in range(0, model.num_data, _NEAREST_BLOCK)
    ])
    Z = Z_coarse[nearest]
    Z[index] = Z_coarse
    model.latents.copy_(Z)
    if stochastic:
        model.optimal_q_()
    return model


def fit_latent_space(
    Y: Any,
    latent_dim: int = 2,
    *,
    init: Any = None,
    prior: Any = None,
    back_constraint: Any = None,
    sequence_lengths: Sequence[int] | None = None,
    scale_data: bool = False,
    seed: int = 0,
    device: str | torch.device | None = None,
    **training_options: Any,
) -> GPLVM:
    """Fit a GPLVM to ``Y (N, D)`` with sensible defaults and return it.

    PCA initialisation, full-batch L-BFGS (strong Wolfe) until the relative NLL change
    stays below 1e-9, float64.

    Args:
        Y: data in data units.
        latent_dim: ``q``.
        init: ``Z_init`` of ``GPLVM``: an ``(N, q)`` array or an ``init_*`` function
            (default ``init_pca``).
        prior: ``LatentPrior`` or list (``GaussianPrior``, ``DynamicsPrior``).
        back_constraint: a ``BackConstraint``.
        sequence_lengths: lengths of the stacked sequences (for the dynamics prior).
        scale_data: scale each data dimension to unit variance.
        seed: ``seed_everything(seed)`` before the model is built (random inits).
        device: build, initialise and fit the model on this device and return it there
            (``None``: the :func:`devices.using` block's, else ``Y``'s device). A bad
            device, or ``"cuda"`` without a GPU, raises ``ValueError`` before any work.
        **training_options: keyword arguments of :func:`fit_gplvm` (``max_steps``,
            ``optimizer``, ``callbacks``, ``logger``, ...).

    Example:
        >>> t = torch.linspace(0, 3, 30, dtype=torch.float64)
        >>> model = fit_latent_space(torch.stack([t.sin(), t.cos(), t], 1), latent_dim=1)
        >>> model.Z.shape
        torch.Size([30, 1])
    """
    target = devices.requested(device)
    if target is not None:
        Y = as_matrix(Y, "Y", device=target)
    seed_everything(seed)
    model = GPLVM(
        Y,
        latent_dim,
        Z_init=init,
        prior=prior,
        back_constraint=back_constraint,
        sequence_lengths=sequence_lengths,
        scale_data=scale_data,
    )
    return fit_gplvm(model, **training_options)


def fit_staged(
    Y: Any,
    subset_dims: Sequence[int],
    latent_dim: int = 2,
    order: Sequence[int] | None = None,
    *,
    sequence_lengths: Sequence[int] | None = None,
    num_neighbours: int = 10,
    axis: int = 0,
    model_options: Mapping[str, Any] | None = None,
    seed: int = 0,
    **training_options: Any,
) -> GPLVM:
    """The paper's staged fit (Sec. 3.3) for data whose full GPLVM scatters the movements.

    1. Laplacian eigenmap of the columns ``subset_dims`` (e.g. the punching arm);
    2. a GPLVM on those columns, initialised with the eigenmap;
    3. if ``order`` is given, its latents re-oriented / shifted so that the sequences'
       means increase along ``axis`` in that order (``order_sequences``: the paper found
       low and very-low punches swapped and biased the final fit towards the right order);
    4. a GPLVM on all columns, initialised with those latents.

    Args:
        Y: ``(N, D)`` data.
        subset_dims: columns of ``Y`` for stages 1-2.
        latent_dim: ``q``.
        order: sequence indices from lowest to highest along ``axis`` (needs
            ``sequence_lengths``).
        sequence_lengths: lengths of the stacked sequences.
        num_neighbours: ``k`` of the eigenmap's k-NN graph.
        axis: latent axis the order is imposed on.
        model_options: extra ``GPLVM`` keyword arguments for both stages (``prior``, ...).
        seed: seeds everything before stage 1.
        **training_options: keyword arguments of :func:`fit_gplvm`, for both fits.

    Returns:
        The full GPLVM (stage 4).

    Raises:
        ValueError: on bad ``subset_dims``, or ``order`` without ``sequence_lengths``.
    """
    Y = as_matrix(Y, "Y")
    subset = list(subset_dims)
    if not subset or any(not isinstance(d, int) or not 0 <= d < Y.shape[1] for d in subset):
        raise ValueError(f"subset_dims must be column indices in [0, {Y.shape[1]}), got {subset}")
    if order is not None and sequence_lengths is None:
        raise ValueError("order needs sequence_lengths (which rows belong to which sequence)")
    options = dict(model_options or {})
    seed_everything(seed)
    eigenmap = functools.partial(init_laplacian, num_neighbours=num_neighbours)
    partial_model = GPLVM(
        Y[:, subset], latent_dim, Z_init=eigenmap, sequence_lengths=sequence_lengths, **options
    )
    fit_gplvm(partial_model, **training_options)
    Z = partial_model.Z.detach()
    if order is not None:
        Z = order_sequences(Z, sequence_lengths, order, axis=axis)
    model = GPLVM(Y, latent_dim, Z_init=Z, sequence_lengths=sequence_lengths, **options)
    return fit_gplvm(model, **training_options)


def fit_options(trainer: Mapping[str, Any] | functools.partial | None) -> dict[str, Any]:
    """The :func:`fit_gplvm` keyword arguments of a trainer choice, as a new dict.

    Args:
        trainer: a mapping of them, a ``functools.partial(fit_gplvm, **options)`` (a Hydra
            ``_partial_: true`` config of ``motionlatent.training.fit_gplvm``), or ``None``
            for the defaults (``{}``).

    Raises:
        TypeError: for anything else (e.g. a partial of another function, or one with
            positional arguments).
    """
    if trainer is None:
        return {}
    if isinstance(trainer, Mapping):
        return dict(trainer)
    if isinstance(trainer, functools.partial) and trainer.func is fit_gplvm and not trainer.args:
        return dict(trainer.keywords)
    raise TypeError(
        "trainer must be a mapping of fit_gplvm options or a functools.partial of "
        f"motionlatent.training.fit_gplvm with keyword arguments only, got {trainer!r}"
    )


class LatentSpaceFitter:
    """``fitter(Y, sequence_lengths=None) -> GPLVM`` built from config pieces.

    Args:
        model: factory ``(Y, Z_init=..., sequence_lengths=...) -> GPLVM``: ``GPLVM`` itself
            or a partial of it with ``latent_dim``, ``prior``, ... (Hydra ``_partial_: true``).
        init: ``Z_init`` handed to the factory (an ``init_*`` partial); ``None``: PCA.
        trainer: keyword arguments of :func:`fit_gplvm` (``max_steps``, ``optimizer``,
            ``min_rel_delta``, ...) as accepted by :func:`fit_options`; stored as the dict
            ``self.trainer``.
        seed: ``seed_everything(seed)`` before each model is built.

    Raises:
        TypeError: if ``model`` is not callable or ``trainer`` is not a trainer choice.
    """

    def __init__(
        self,
        model: Callable[..., GPLVM] = GPLVM,
        init: Any = None,
        trainer: Mapping[str, Any] | functools.partial | None = None,
        seed: int = 0,
    ) -> None:
        if not callable(model):
            raise TypeError(f"model must be a GPLVM factory, got {model!r}")
        self.model = model
        self.init = init
        self.trainer = fit_options(trainer)
        self.seed = seed

    def __call__(self, Y: Any, sequence_lengths: Sequence[int] | None = None) -> GPLVM:
        """Build a GPLVM on ``Y (N, D)`` and fit it."""
        seed_everything(self.seed)
        model = self.model(Y, Z_init=self.init, sequence_lengths=sequence_lengths)
        if not isinstance(model, GPLVM):
            raise TypeError(f"the model factory returned a {type(model).__name__}, not a GPLVM")
        return fit_gplvm(model, **self.trainer)


def check_fitter(fitter: LatentSpaceFitter, num_data: int, data_dim: int) -> None:
    """Raise ``ValueError`` if ``fitter`` cannot fit ``num_data`` points of ``data_dim``
    dimensions: a latent dimension of at least ``N``, or eigenmap options (``init_laplacian``)
    that cannot work for ``N`` points. Cheap: a pipeline calls it before its IK runs."""
    model_options = fitter.model.keywords if isinstance(fitter.model, functools.partial) else {}
    latent_dim = model_options.get("latent_dim", 2)
    if not 1 <= latent_dim < num_data:
        raise ValueError(f"model.latent_dim must be in [1, {num_data}) for the {num_data} "
                         f"training points, got {latent_dim}")
    init = fitter.init
    if isinstance(init, functools.partial) and init.func is init_laplacian:
        options = {"num_neighbours": "auto", "dims": None, **init.keywords}
        try:
            check_laplacian_options(num_data, data_dim, latent_dim, options["num_neighbours"],
                                    options["dims"])
        except ValueError as err:
            raise ValueError(f"init (init_laplacian) for {num_data} training points: {err}"
                             ) from err
