"""The seven steps of the method (METHOD.md, Fig. 1) as stage functions and one runner.

1. ``require_ik``: task-space demonstrations ``x (M, T, 3)`` -> joint trajectories ``q (M, T, J)``.
2. ``fit_latent_space``: a GPLVM on the joint data of the training movements -> latents.
3. ``fit_policy``: one DMP per latent dimension fitted to a representative latent trajectory.
4. ``modulation_targets`` / ``interpolation_target``: CP parameters for the other movements
   (start/goal for discrete CPs, amplitude/baseline for periodic ones) and for a new movement
   between two neighbours.
5. ``rollout`` of the modulated policies -> new latent trajectories.
6. ``decode``: GPLVM posterior mean, latent -> joint space.
7. ``Robot.fk``: joint -> task space.

``run_pipeline`` chains them, evaluates nMSE (``motionlatent.evaluation``) in latent, joint
and task space and returns a ``PipelineResult`` holding every intermediate tensor.

How the new movement is made (``interpolation``; issue 12's generalisation benchmark,
``docs/results/generalisation.md``, chose the default):

- ``"conditioned"`` (default): a fresh copy of the policy is fitted to the time-normalised
  weighted blend of the two neighbours' latent paths (``evaluation.baselines.blend``) and
  carried to the new start and goal (discrete; with ``DiscreteDMP(scale_forcing=
  "similarity")`` by the rotation and uniform scale of the displacement) or rolled out as
  fitted (periodic: the blend's amplitude and baseline);
- ``"representative"`` (the paper's method): the representative's policy, modulated with
  the neighbours' CP parameters averaged.

How the other training movements are reproduced (``modulation``, the ``modulated`` column):

- ``"representative"`` (default, the paper's): the representative's policy modulated to each
  one's own CP parameters (latent start/goal, or amplitude/baseline);
- ``"conditioned"``: the interpolation's conditioned reading applied to each
  training movement ``m`` as if it were new: a fresh policy fitted to the blend of its two
  *conditioning neighbours* (:func:`conditioning_neighbours`: the two other training
  movements whose task-space start and goal lie nearest to ``m``'s; the blend weight from
  where ``m``'s endpoints lie between theirs, so at the edge of the set all on the nearest
  one), then modulated to ``m``'s own CP parameters. ``m`` itself is never seen by its
  policy. Issue 12's benchmark, parallel_radial/clean (seeds 0-9): modulated joint nMSE
  mean 0.050 / max 0.066 (1e-3), against 1.67 / 1.97 with the representative's shape, and
  lower on all 24 reach cells of both seed sets; but worse on every cell of the bowed
  ``parallel_curved`` family (joint 9.4 -> 14.5), whose edge reach the blend cannot
  extrapolate. The rule fixed before the runs asked for no worse cell on every discrete
  family, so it is not the default (scripts/benchmarks/NOTES.md).

``register_time`` (``motionlatent.registration``) first replays every training reach along
the common phase, the mean of the reaches' task-space progress; the latent space and the
policies are fitted to the registered joint paths, the reproduced training movements are
replayed back along their own progress, and the new movement comes out along the common
phase. The paper's method (Table 2) is ``interpolation="representative",
modulation="representative", register_time=False`` with ``DiscreteDMP()`` (the scaled
forcing), the app's ``pipeline=paper``.

Devices: given a ``device`` (or inside a ``devices.using`` block), the runners move their
inputs there, run IK, the fit, the DMPs, decoding, FK and the evaluation on it, and return
their result on the CPU, ready for plots and files (``motionlatent.devices`` says what runs
where and why). Without one they compute where their inputs are and return it there.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import torch
from torch import nn

from motionlatent import devices, threads
from motionlatent.data.synthetic import GridDataset, TrajectoryDataset
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.evaluation import (
    NMSE_NORMALISER,
    grid_topology,
    nmse,
    nmse_normaliser,
    per_movement,
    summarise,
    summarise_cells,
)
from motionlatent.evaluation.baselines import blend
from motionlatent.gplvm import GPLVM
from motionlatent.kinematics import Robot
from motionlatent.registration import TimeRegistration, register_time as time_registration

__all__ = [
    "INTERPOLATIONS",
    "MODULATIONS",
    "PERIODIC_NUM_BASIS",
    "GridResult",
    "PipelineResult",
    "decode",
    "conditioning_neighbours",
    "default_policy",
    "grid_topology",
    "run_grid",
    "run_latent_pipeline",
    "require_ik",
    "run_pipeline",
    "segment_weight",
    "solve_ik",
]

log = logging.getLogger(__name__)

#: How the new movement between two neighbours is made (module docstring); the first is
#: the default.
INTERPOLATIONS = ("conditioned", "representative")

#: How the other training movements are reproduced (the ``modulated`` column; module
#: docstring); the first is the default.
MODULATIONS = ("representative", "conditioned")

#: Below this mean mapping confidence (``GPLVM.confidence``, 1 - predictive variance / prior)
#: along the interpolated latents, ``run_latent_pipeline`` warns: the new movement lies where
#: no training latent reaches and the decoder returns (nearly) its prior mean, a near-constant
#: pose. Measured on ``experiment=punch``'s held-out check: the aligned variant's 2-punch fits
#: learn length-scales of 0.002-0.011 against neighbours ~0.5 apart, and decode the held-out
#: punch to one constant pose (confidence 0 to machine precision) on both takes.
LOW_CONFIDENCE = 0.5

#: Basis functions per cycle of :func:`default_policy`'s periodic DMP. The GPLVM passes a
#: demonstration's noise into its latent path, and ``PeriodicDMP``'s own default of 50 per
#: cycle (two samples each at 100 samples a cycle) reproduces it; 12 smooth it away and
#: still fit a smooth cycle (issue 12's figure-8s with 1 / 3 mm noise, seeds 0-9: the
#: held-out figure-8's joint nMSE 0.154 / 1.14e-3 with 12, 0.189 / 1.45e-3 with 50, against
#: task_dmp_ik's 0.160 / 1.44e-3; seeds 10-19, never used to choose: 0.149 / 1.12e-3 against
#: 0.154 / 1.38e-3; clean cells unchanged; docs/results/generalisation_heldout.md).
PERIODIC_NUM_BASIS = 12


def default_policy(periodic: bool) -> DiscreteDMP | PeriodicDMP:
    """The unfitted policy ``run_pipeline`` uses when given none:
    ``PeriodicDMP(num_basis=PERIODIC_NUM_BASIS)`` for rhythmic movements (smooth enough not
    to replay the demonstrations' noise), else ``DiscreteDMP(scale_forcing="similarity")``
    (the app's default ``policy`` group, ``discrete_similarity``): with the conditioned
    interpolation the per-axis scaled forcing can multiply a latent excursion many times
    over where the neighbours' blend barely moves along one latent axis; the similarity is
    axis-free."""
    return (PeriodicDMP(num_basis=PERIODIC_NUM_BASIS) if periodic
            else DiscreteDMP(scale_forcing="similarity"))


def segment_weight(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> float:
    """Where ``p`` lies on the segment ``a -> b`` (least squares over every entry), clamped
    to [0, 1]: 0 at ``a``, 1 at ``b`` (``a == b``: 0)."""
    d = (b - a).reshape(-1)
    length2 = d @ d
    if float(length2) == 0.0:
        return 0.0
    return float(((p - a).reshape(-1) @ d / length2).clamp(0.0, 1.0))


def conditioning_neighbours(ends: dict[int, torch.Tensor], m: int
                            ) -> tuple[tuple[int, int], float]:
    """The two movements a conditioned policy for movement ``m`` is fitted to, and where
    ``m`` lies between them.

    Args:
        ends: task parameters per movement, e.g. ``{k: (2, 3)}`` task-space start and goal,
            of ``m`` and the candidates (every other key).

    Returns:
        ``((a, b), weight)``: ``a`` and ``b`` the two candidates nearest ``m`` (Euclidean
        distance of the flattened task parameters; ties by the smaller index), ``a`` the
        nearer; ``weight`` = :func:`segment_weight` of ``m``'s parameters on ``a -> b``, so
        ``(1 - weight) a + weight b`` is the blend (``m`` beyond ``a``, at the edge of the
        set: 0, all on ``a``). With one candidate, ``((a, a), 0.0)``.

    Raises:
        ValueError: if ``m`` is not in ``ends`` or has no candidate.
    """
    if m not in ends or len(ends) < 2:
        raise ValueError(f"movement {m} needs its own and at least one other movement's task "
                         f"parameters, got those of {sorted(ends)}")
    own = ends[m].reshape(-1)
    others = sorted((float((ends[k].reshape(-1) - own).norm()), k) for k in ends if k != m)
    a = others[0][1]
    b = others[1][1] if len(others) > 1 else a
    return (a, b), segment_weight(ends[m], ends[a], ends[b])


def require_ik(
    robot: Robot, x: torch.Tensor, *, trajectory: bool, **ik_options: Any
) -> torch.Tensor:
    """Joint positions ``(..., J)`` for task-space positions ``x (..., 3)`` (trajectories
    ``(M, T, 3)``) that must all be reached: ``robot.ik(x, trajectory=..., **ik_options).q``.

    Raises:
        RuntimeError: if any target is not reached (with the count and the worst residual):
            an experiment on partly unreachable data would report meaningless errors.
    """
    result = robot.ik(x, trajectory=trajectory, **ik_options)
    if not bool(result.converged.all()):
        failed = int((~result.converged).sum())
        raise RuntimeError(
            f"IK failed for {failed} of {result.converged.numel()} targets of {robot.name} "
            f"(worst residual {float(result.residual.max()):.3g} m): move the data set into the "
            "reachable workspace (dataset.centre / dataset.scale)"
        )
    log.info("IK: %d targets, max residual %.2e m", result.converged.numel(),
             float(result.residual.max()))
    return result.q


#: The old name of :func:`require_ik` (not ``motionlatent.kinematics.solve_ik``, which
#: returns an ``IKResult`` and never raises for unreached targets).
solve_ik = require_ik


def _moved(value: Any, device: torch.device) -> Any:
    """``value`` with every tensor in it on ``device``: tensors, lists, tuples and dicts
    (new containers), modules (moved in place)."""
    if isinstance(value, (torch.Tensor, nn.Module)):
        return value.to(device)
    if isinstance(value, TimeRegistration):
        return TimeRegistration(_moved(value.progress, device), _moved(value.phase, device),
                                value.identity)
    if isinstance(value, (list, tuple)):
        return type(value)(_moved(item, device) for item in value)
    if isinstance(value, dict):
        return {key: _moved(item, device) for key, item in value.items()}
    return value


def decode(model: GPLVM, Z: torch.Tensor) -> torch.Tensor:
    """GPLVM posterior mean in data units for latents ``Z (..., T, q)`` -> ``(..., T, D)``."""
    flat = Z.reshape(-1, Z.shape[-1])
    mean, _ = model.predict(flat)
    return mean.reshape(*Z.shape[:-1], mean.shape[-1])


@dataclass
class PipelineResult:
    """Every intermediate of one run of the seven steps.

    Movement indices refer to the data set's movements ``0..M-1``; lists hold one tensor per
    movement, ``(T_m, .)``, so movements may differ in length (e.g. motion-capture punches).
    ``*_modulated`` lists follow the order of ``modulated``; ``*_reconstructed`` that of
    ``train``. With a ``registration`` the training latents ``Z`` and the generated
    ``Z_fitted``/``Z_modulated`` follow the common phase (the GPLVM saw the registered
    joint paths), while every joint and task path is in its movement's own timing (the
    generated ones replayed back along it); the interpolated movement follows the common
    phase.
    """

    name: str
    q: list[torch.Tensor]  # (T_m, J) joint data (IK of the demonstrations, or captured)
    x: list[torch.Tensor]  # (T_m, 3) task-space data
    train: list[int]
    representative: int
    held_out: int | None
    neighbours: tuple[int, int]
    modulated: list[int]
    model: GPLVM
    Z: list[torch.Tensor]  # (T_m, q) training latents; a held-out movement's are projected
    policy: DiscreteDMP | PeriodicDMP  # fitted to Z[representative]
    interpolation: str  # an INTERPOLATIONS entry: how Z_interpolated was made
    modulation: str  # a MODULATIONS entry: how Z_modulated were made
    #: ``"conditioned"`` modulation: per modulated movement (its order), the
    #: ``((a, b), weight)`` of :func:`conditioning_neighbours` its policy was fitted to;
    #: empty for ``"representative"``.
    modulation_sources: list[tuple[tuple[int, int], float]]
    Z_fitted: torch.Tensor
    Z_modulated: list[torch.Tensor]
    Z_interpolated: torch.Tensor
    q_reconstructed: list[torch.Tensor]
    q_fitted: torch.Tensor
    q_modulated: list[torch.Tensor]
    q_interpolated: torch.Tensor
    x_reconstructed: list[torch.Tensor]
    x_fitted: torch.Tensor
    x_modulated: list[torch.Tensor]
    x_interpolated: torch.Tensor
    errors: dict[str, dict[str, torch.Tensor | None]] = field(default_factory=dict)
    #: The training movements' timings (order of ``train``), or ``None`` unregistered.
    registration: TimeRegistration | None = None
    #: Mean ``model.confidence`` along ``Z_interpolated`` in [0, 1]: near 0 the decoder
    #: returns its prior mean there (see :data:`LOW_CONFIDENCE`).
    interpolated_confidence: float | None = None

    def to(self, device: torch.device | str) -> PipelineResult:
        """Every tensor, the model and the policy on ``device`` (the model and the policy
        are moved in place); returns ``self``."""
        for item in fields(self):
            setattr(self, item.name, _moved(getattr(self, item.name), torch.device(device)))
        return self

    def metrics(self) -> dict[str, Any]:
        """``{column: {space: {"mean", "std"}}}`` in units of 1e-3, plus units and normaliser."""
        out: dict[str, Any] = summarise_cells(self.errors)
        out["units"] = "1e-3 (nMSE)"
        out["nmse_normaliser"] = NMSE_NORMALISER
        out["per_movement"] = per_movement(self.errors)
        out["movements"] = {"representative": self.representative, "held_out": self.held_out,
                            "neighbours": list(self.neighbours), "modulated": self.modulated}
        out["policy"] = type(self.policy).__name__ + (
            f"(scale_forcing={self.policy.scale_forcing})"
            if isinstance(self.policy, DiscreteDMP)
            else ""
        )
        out["interpolation"] = self.interpolation
        out["modulation"] = self.modulation
        out["register_time"] = self.registration is not None
        out["interpolated_confidence"] = self.interpolated_confidence
        out["noise_variance"] = float(self.model.noise_variance.detach())
        return out


def run_pipeline(
    robot: Robot,
    dataset: TrajectoryDataset,
    *,
    fit_model: Callable[..., GPLVM],
    policy: DiscreteDMP | PeriodicDMP | None = None,
    representative: int,
    held_out: int,
    interpolation: str = "conditioned",
    modulation: str = MODULATIONS[0],
    register_time: bool | str = "auto",
    period: float | None = None,
    interpolate_in_task_space: bool = True,
    ik_options: dict[str, Any] | None = None,
    num_threads: int | str | None = "auto",
    device: torch.device | str | None = None,
) -> PipelineResult:
    """IK of task-space demonstrations, then ``run_latent_pipeline`` with FK as task map.

    The defaults are the method issue 12's generalisation benchmark found best (module
    docstring, with :func:`default_policy`); ``interpolation="representative",
    modulation="representative", register_time=False`` with ``policy=DiscreteDMP()`` is
    the paper's method.

    Args:
        robot: the robot whose IK/FK connect task and joint space.
        dataset: ``M`` movements ``(M, T, 3)``; discrete reaches or periodic figure-8s.
        fit_model: ``fit_model(Y, sequence_lengths=[...]) -> GPLVM`` (``run_latent_pipeline``).
        policy: see ``run_latent_pipeline``; its form must match ``dataset.periodic``;
            ``None``: :func:`default_policy`.
        representative: see ``run_latent_pipeline``.
        held_out: the movement left out of training; it is interpolated between its
            neighbours ``held_out - 1`` and ``held_out + 1``.
        interpolation: ``"conditioned"`` or ``"representative"`` (``run_latent_pipeline``).
        modulation: a :data:`MODULATIONS` entry (``run_latent_pipeline``).
        register_time: ``True``: register the training reaches' timing to their common phase
            (task-space progress along each reach's chord; discrete movements only),
            ``False``: fit them as recorded, ``"auto"``: register discrete reaches, not
            periodic movements (a cycle has no chord to progress along).
        period: see ``run_latent_pipeline``.
        interpolate_in_task_space: discrete CPs only. True: the new movement's start and goal
            are the neighbours' task-space starts and goals averaged, mapped to latent space by
            IK and ``GPLVM.project`` (a user asks for a reach between two task points). False:
            the neighbours' latent CP parameters are averaged (the paper's reading).
        ik_options: keyword arguments for ``Robot.ik`` (orientation, weights, ...).
        num_threads: intra-op threads for the whole run (restored afterwards): an int,
            ``"auto"`` (``threads.recommended_threads`` of the number of samples: one for
            the paper's data sets) or ``None`` to keep the current setting.
        device: run IK, the fit, the DMPs, decoding, FK and the evaluation there and return
            the result on the CPU (module docstring); ``None``: the ``devices.using``
            block's, else where ``dataset.x`` is.

    Raises:
        ValueError: a bad ``device`` or one this machine lacks, a policy of the wrong form,
            an unknown ``interpolation`` or ``modulation``, a ``register_time`` other than
            True, False and
            ``"auto"`` (or True for periodic movements), or bad movement roles (all before
            IK runs).
    """
    if policy is None:
        policy = default_policy(dataset.periodic)
    if register_time == "auto":
        register_time = not dataset.periodic
    elif not isinstance(register_time, bool):
        raise ValueError(f"register_time must be True, False or 'auto', got {register_time!r}")
    target = devices.requested(device)
    if num_threads == "auto":
        num_threads = threads.recommended_threads(dataset.x.shape[0] * dataset.x.shape[1])
    with threads.num_threads(num_threads), devices.using(target):
        result = _run_pipeline(robot, dataset, fit_model=fit_model, policy=policy,
                               representative=representative, held_out=held_out,
                               interpolation=interpolation, modulation=modulation,
                               register_time=register_time, period=period,
                               interpolate_in_task_space=interpolate_in_task_space,
                               ik_options=ik_options, device=target)
    return result


def _run_pipeline(
    robot: Robot,
    dataset: TrajectoryDataset,
    *,
    fit_model: Callable[..., GPLVM],
    policy: DiscreteDMP | PeriodicDMP,
    representative: int,
    held_out: int,
    interpolation: str,
    modulation: str,
    register_time: bool,
    period: float | None,
    interpolate_in_task_space: bool,
    ik_options: dict[str, Any] | None,
    device: torch.device | None,
) -> PipelineResult:
    if isinstance(policy, PeriodicDMP) != dataset.periodic:
        raise ValueError(
            f"policy {type(policy).__name__} does not match the data set {dataset.name!r} "
            f"({'periodic' if dataset.periodic else 'discrete'} movements)"
        )
    _check_options(interpolation, register_time, policy, modulation)
    if not 0 < held_out < dataset.x.shape[0] - 1:
        raise ValueError(
            "held_out must be an interior movement (it is interpolated between its two "
            f"neighbours): need 0 < held_out < {dataset.x.shape[0] - 1}, got {held_out}"
        )
    ik_options = dict(ik_options or {})
    if device is not None:
        ik_options = _moved(ik_options, device)
    x = dataset.x if device is None else dataset.x.to(device)
    q = require_ik(robot, x, trajectory=True, **ik_options)
    neighbours = (held_out - 1, held_out + 1)
    interpolation_ends = None
    if interpolate_in_task_space and not dataset.periodic:
        ends = x[list(neighbours)][:, [0, -1]].mean(dim=0)  # (2, 3): start, goal
        q_guess = q[list(neighbours)][:, [0, -1]].mean(dim=0)
        interpolation_ends = require_ik(robot, ends, trajectory=False, q0=q_guess, **ik_options)
    return run_latent_pipeline(
        list(q), list(x), dt=dataset.dt, to_task=robot.fk, fit_model=fit_model,
        policy=policy, representative=representative, held_out=held_out,
        neighbours=neighbours, interpolation=interpolation, modulation=modulation,
        register_time=register_time, period=period, interpolation_ends=interpolation_ends,
        name=dataset.name,
        device=device,
    )


def _check_options(interpolation: Any, register_time: Any, policy: Any,
                   modulation: Any) -> None:
    """The checks of the interpolation and modulation options, with the bad value named."""
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got "
                         f"{interpolation!r}")
    if modulation not in MODULATIONS:
        raise ValueError(f"modulation must be one of {MODULATIONS}, got {modulation!r}")
    if not isinstance(register_time, bool):
        raise ValueError(f"register_time must be True or False, got {register_time!r}")
    if register_time and isinstance(policy, PeriodicDMP):
        raise ValueError("register_time=True needs discrete reaches (progress along a "
                         "chord); the policy is a PeriodicDMP")


def run_latent_pipeline(
    q: list[torch.Tensor],
    x: list[torch.Tensor],
    *,
    dt: float,
    to_task: Callable[[torch.Tensor], torch.Tensor],
    fit_model: Callable[..., GPLVM] | None = None,
    model: GPLVM | None = None,
    policy: DiscreteDMP | PeriodicDMP,
    representative: int,
    held_out: int | None,
    neighbours: tuple[int, int],
    interpolation: str = "conditioned",
    modulation: str = MODULATIONS[0],
    weight: float = 0.5,
    register_time: bool = False,
    period: float | None = None,
    interpolation_ends: torch.Tensor | None = None,
    name: str = "movements",
    device: torch.device | str | None = None,
) -> PipelineResult:
    """Steps 2-7 on joint-space movements, evaluated by nMSE in latent, joint and task space.

    Args:
        q: ``M`` joint-space movements ``(T_m, J)`` sampled every ``dt``.
        x: their task-space counterparts ``(T_m, 3)``.
        dt: sample spacing (s).
        to_task: joint -> task map ``(..., J) -> (..., 3)`` (the robot's FK).
        fit_model: ``fit_model(Y, sequence_lengths=[...]) -> GPLVM``, called on the
            training movements' joint data stacked ``(sum T_m, J)`` (registered, with
            ``register_time``).
        model: instead of ``fit_model``, a GPLVM already fitted to exactly those data (the
            training movements stacked in order, with their ``sequence_lengths``).
        policy: an unfitted DMP (discrete: start/goal modulation; periodic:
            amplitude/baseline), fitted to the representative movement's latents; its
            configuration (``type(policy)(**policy.hparams)``) is also the conditioned
            interpolation's.
        representative: index of the movement the CP is fitted to.
        held_out: index of the movement left out of GPLVM training and compared with the
            interpolated movement, or ``None`` to train on all and not evaluate it.
        neighbours: the two movements the new one is made from.
        interpolation: ``"conditioned"``: a fresh policy fitted to the weighted
            time-normalised blend ``(1 - weight) Z_a + weight Z_b`` of the neighbours'
            latent paths, resampled to the new movement's length, then (discrete, with
            ``interpolation_ends``) modulated to the projected start and goal, else rolled
            out as fitted; ``"representative"``: the representative's policy modulated with
            the neighbours' CP parameters weighted the same way (the paper's method).
        modulation: how the other training movements (``modulated``) are reproduced:
            ``"representative"``: the representative's policy modulated to each one's CP
            parameters (``policy.estimate_modulation``; the paper's method);
            ``"conditioned"``: for each training movement ``m``, a fresh policy fitted to
            the time-normalised blend of its :func:`conditioning_neighbours` among the other
            training movements (by the task-space start and goal of ``x``; ``m`` itself
            never seen), resampled to ``m``'s length, then modulated to ``m``'s CP
            parameters the same way.
        weight: where the new movement lies between its neighbours, in [0, 1] (0: the
            first, 1: the second; 0.5: midway, the paper's average).
        register_time: discrete policies only: replay the training movements along their
            common phase before the fit (``motionlatent.registration``; progress along
            each ``x`` reach's chord) and the generated ones back along their own progress
            (``PipelineResult``); the new movement follows the common phase.
        period: periodic policies only: the movements' period (time units of ``dt``) when it
            is known (each demonstration one cycle), passed to every ``PeriodicDMP.fit``;
            ``None``: estimated from each fitted latent path (noisy paths can estimate a
            period longer than their cycle, which the fit refuses).
        interpolation_ends: discrete CPs only: optional ``(2, J)`` joint configurations of the
            new movement's start and goal, projected into the latent space (instead of
            averaging the neighbours' latent starts and goals).
        name: data set name for reports.
        device: move the movements and the model (in place) there, run steps 2-7 and the
            evaluation there (the policy is fitted on the latents' device) and return the
            result, the model and the policy on the CPU
            (``to_task`` must follow its input's device, as ``Robot.fk`` does); ``None``:
            the ``devices.using`` block's, else where the inputs are.

    Raises:
        ValueError: an unknown ``interpolation`` or ``modulation``, a ``weight`` outside
            [0, 1], a
            non-bool ``register_time`` (or True with a periodic policy), a ``period`` with
            a discrete policy, bad movement roles, or a ``model`` fitted to other data.
    """
    _check_options(interpolation, register_time, policy, modulation)
    if period is not None and not isinstance(policy, PeriodicDMP):
        raise ValueError(f"period={period!r} needs a PeriodicDMP policy, got "
                         f"{type(policy).__name__}")
    if not (isinstance(weight, (int, float)) and 0.0 <= weight <= 1.0):
        raise ValueError(f"weight must be a number in [0, 1], got {weight!r}")
    options = dict(dt=dt, to_task=to_task, fit_model=fit_model, policy=policy,
                   representative=representative, held_out=held_out, neighbours=neighbours,
                   interpolation=interpolation, modulation=modulation, weight=float(weight),
                   register_time=register_time, period=period, name=name)
    target = devices.requested(device)
    if target is None:
        return _run_latent_pipeline(q, x, model=model, interpolation_ends=interpolation_ends,
                                    **options)
    with devices.using(target):
        result = _run_latent_pipeline(
            _moved(list(q), target), _moved(list(x), target), model=_moved(model, target),
            interpolation_ends=_moved(interpolation_ends, target), **options)
    return result.to("cpu")


def _run_latent_pipeline(
    q: list[torch.Tensor],
    x: list[torch.Tensor],
    *,
    dt: float,
    to_task: Callable[[torch.Tensor], torch.Tensor],
    fit_model: Callable[..., GPLVM] | None,
    model: GPLVM | None,
    policy: DiscreteDMP | PeriodicDMP,
    representative: int,
    held_out: int | None,
    neighbours: tuple[int, int],
    interpolation: str,
    modulation: str,
    weight: float,
    register_time: bool,
    period: float | None,
    interpolation_ends: torch.Tensor | None,
    name: str,
) -> PipelineResult:
    num_movements = len(q)
    roles = (("representative", representative), ("held_out", held_out),
             ("neighbours[0]", neighbours[0]), ("neighbours[1]", neighbours[1]))
    for label, index in roles:
        if index is not None and not 0 <= index < num_movements:
            raise ValueError(f"{label} must be in [0, {num_movements}), got {index}")
    if representative == held_out:
        raise ValueError("representative and held_out must be different movements")
    if held_out in neighbours:
        raise ValueError(f"the held-out movement {held_out} cannot be its own neighbour")
    if (fit_model is None) == (model is None):
        raise ValueError("give exactly one of fit_model (a GPLVM factory) and model (a fitted "
                         "GPLVM)")

    # 2. GPLVM on the training movements (a held-out one is never seen), registered to
    # their common phase if asked.
    train = [m for m in range(num_movements) if m != held_out]
    registration = time_registration([x[m] for m in train]) if register_time else None
    slot = {m: k for k, m in enumerate(train)}

    def registered(m: int, Y: torch.Tensor) -> torch.Tensor:
        return Y if registration is None else registration.register(slot[m], Y)

    def own_timing(m: int, Y: torch.Tensor) -> torch.Tensor:
        return Y if registration is None else registration.unregister(slot[m], Y)

    lengths = [len(q[m]) for m in train]
    Y_train = torch.cat([registered(m, q[m]) for m in train])
    if model is None:
        model = fit_model(Y_train, sequence_lengths=lengths)
    elif model.sequence_lengths != lengths or model.Y.shape != Y_train.shape:
        raise ValueError(
            f"model was fitted to other data: {model.num_data} x {model.data_dim} points in "
            f"sequences {model.sequence_lengths}, but the training movements {train} are "
            f"{tuple(Y_train.shape)} in sequences {lengths}"
        )
    Z: list[torch.Tensor] = [torch.empty(0, device=Y_train.device)] * num_movements
    for m, Z_m in zip(train, model.Z.detach().split(lengths)):
        Z[m] = Z_m
    if held_out is not None:
        Z[held_out] = model.project(q[held_out]).detach()

    # 3. CP fitted to the representative latent trajectory.
    fresh_policy = type(policy)(**policy.hparams)  # unfitted, for the conditioned reading
    known = {} if period is None else {"period": period}
    policy = policy.fit(Z[representative][None], dt=dt, **known)
    Z_fitted = policy.rollout()[0][0].detach()

    # 4.-5. Modulate to every other training movement; interpolate a new one between two
    # neighbours (module docstring).
    def imitate(parameters: dict[str, Any], num_steps: int,
                source: DiscreteDMP | PeriodicDMP = policy) -> torch.Tensor:
        return source.modulate(**parameters).rollout(num_steps=num_steps)[0][0].detach()

    modulated = [m for m in train if m != representative]
    sources: list[tuple[tuple[int, int], float]] = []
    if modulation == "representative":
        Z_modulated = [imitate(policy.estimate_modulation(Z[m][None]), len(Z[m]))
                       for m in modulated]
    else:
        ends = {m: torch.stack([x[m][0], x[m][-1]]) for m in train}
        Z_modulated = []
        for m in modulated:
            (a, b), w = conditioning_neighbours(ends, m)
            sources.append(((a, b), w))
            demo = blend([Z[a], Z[b]], [1 - w, w], len(Z[m]))
            own = type(policy)(**policy.hparams).fit(demo[None], dt=dt, **known)
            Z_modulated.append(imitate(own.estimate_modulation(Z[m][None]), len(Z[m]), own))
    num_new = len(q[held_out]) if held_out is not None else round(
        (len(q[neighbours[0]]) + len(q[neighbours[1]])) / 2)
    if interpolation == "representative":
        first, second = (policy.estimate_modulation(Z[m][None]) for m in neighbours)
        parameters = {key: (1 - weight) * first[key] + weight * second[key] for key in first}
        source = policy
    else:
        demo = blend([Z[m] for m in neighbours], [1 - weight, weight], num_new)
        source = fresh_policy.fit(demo[None], dt=dt, **known)
        parameters = {}
    if interpolation_ends is not None:
        z_ends = model.project(interpolation_ends).detach()
        parameters.update(z0=z_ends[:1], g=z_ends[1:])
    Z_interpolated = imitate(parameters, num_new, source)
    with torch.no_grad():
        confidence = float(model.confidence(Z_interpolated).mean())
    if confidence < LOW_CONFIDENCE:
        warnings.warn(
            f"{name}: the interpolated movement's latents are far from the training latents "
            f"(mean mapping confidence {confidence:.3g} < {LOW_CONFIDENCE}; GPLVM "
            f"length-scale {float(model.lengthscale.detach()):.3g}): the decoder pulls the new "
            "movement towards its prior mean, the data mean (a constant pose where the "
            "confidence is 0). The latent space does not connect the two neighbours.",
            stacklevel=3)

    # 6.-7. Back to joint space (GPLVM mean), each movement's own timing, and task space
    # (FK).
    with torch.no_grad():
        q_reconstructed = [own_timing(m, decode(model, Z[m])) for m in train]
        q_fitted = own_timing(representative, decode(model, Z_fitted))
        q_modulated = [own_timing(m, decode(model, Z_m)) for m, Z_m in zip(modulated,
                                                                              Z_modulated)]
        q_interpolated = decode(model, Z_interpolated)
        result = PipelineResult(
            name=name, q=q, x=x, train=train, representative=representative,
            held_out=held_out, neighbours=tuple(neighbours), modulated=modulated, model=model,
            Z=Z, policy=policy, interpolation=interpolation, modulation=modulation,
            modulation_sources=sources, Z_fitted=Z_fitted,
            Z_modulated=Z_modulated, Z_interpolated=Z_interpolated,
            q_reconstructed=q_reconstructed, q_fitted=q_fitted,
            q_modulated=q_modulated, q_interpolated=q_interpolated,
            x_reconstructed=[to_task(v) for v in q_reconstructed], x_fitted=to_task(q_fitted),
            x_modulated=[to_task(v) for v in q_modulated],
            x_interpolated=to_task(q_interpolated), registration=registration,
            interpolated_confidence=confidence,
        )
    result.errors = _evaluate(result)
    return result


def _evaluate(r: PipelineResult) -> dict[str, dict[str, torch.Tensor | None]]:
    """Per-movement nMSEs ``{column: {space: (K,) or None}}``."""
    data = {"latent": r.Z, "joint": r.q, "task": r.x}
    norm = {
        "latent": nmse_normaliser(torch.cat([r.Z[m] for m in r.train])),
        "joint": nmse_normaliser(torch.cat(r.q)),
        "task": nmse_normaliser(torch.cat(r.x)),
    }
    held_out = [] if r.held_out is None else [r.held_out]
    generated = {
        "reconstruction": (r.train, {"latent": None, "joint": r.q_reconstructed,
                                     "task": r.x_reconstructed}),
        "fitted": ([r.representative], {"latent": [r.Z_fitted], "joint": [r.q_fitted],
                                        "task": [r.x_fitted]}),
        "modulated": (r.modulated, {"latent": r.Z_modulated, "joint": r.q_modulated,
                                    "task": r.x_modulated}),
        # The held-out movement's latents are only a projection, not data: no latent error
        # for the interpolated column (as in the paper's Table 2).
        "interpolated": (held_out, {"latent": None, "joint": [r.q_interpolated],
                                    "task": [r.x_interpolated]}),
    }
    errors: dict[str, dict[str, torch.Tensor | None]] = {}
    for column, (index, preds) in generated.items():
        errors[column] = {
            space: None if pred is None or not index else torch.stack(
                [nmse(p, data[space][m], norm[space]) for p, m in zip(pred, index)])
            for space, pred in preds.items()
        }
    return errors


@dataclass
class GridResult:
    """A latent space learnt from the IK of a task-space grid (the paper's Fig. 2)."""

    dataset: GridDataset
    q: torch.Tensor  # (N, J)
    model: GPLVM
    Z: torch.Tensor  # (N, q)
    q_reconstructed: torch.Tensor
    x_reconstructed: torch.Tensor
    topology: dict[str, float]

    def metrics(self) -> dict[str, Any]:
        """Reconstruction nMSE (1e-3) in joint and task space and the grid topology figures."""
        norm_q, norm_x = nmse_normaliser(self.q), nmse_normaliser(self.dataset.x)
        recon = {
            "latent": summarise(None),
            "joint": summarise(nmse(self.q_reconstructed[:, None], self.q[:, None], norm_q)),
            "task": summarise(
                nmse(self.x_reconstructed[:, None], self.dataset.x[:, None], norm_x)
            ),
        }
        return {
            "reconstruction": recon,
            "topology": self.topology,
            "units": "1e-3 (nMSE)",
            "nmse_normaliser": NMSE_NORMALISER,
            "noise_variance": float(self.model.noise_variance.detach()),
        }


def run_grid(
    robot: Robot,
    dataset: GridDataset,
    *,
    fit_model: Callable[..., GPLVM],
    ik_options: dict[str, Any] | None = None,
    num_threads: int | str | None = "auto",
    device: torch.device | str | None = None,
) -> GridResult:
    """IK of a task-space grid, a GPLVM on the joint data, and its reconstruction/topology.

    ``num_threads`` and ``device`` as in :func:`run_pipeline` (the result, its model
    included, comes back on the CPU when a device is given).
    """
    target = devices.requested(device)
    if num_threads == "auto":
        num_threads = threads.recommended_threads(dataset.x.reshape(-1, 3).shape[0])
    ik_options = dict(ik_options or {})
    x = dataset.x
    if target is not None:
        ik_options, x = _moved(ik_options, target), x.to(target)
    with threads.num_threads(num_threads), devices.using(target):
        q = require_ik(robot, x, trajectory=False, **ik_options)
        model = fit_model(q)
        Z = model.Z.detach()
        with torch.no_grad():
            q_rec = model.reconstruct()
            x_rec = robot.fk(q_rec)
    if target is not None:
        q, Z, q_rec, x_rec = (value.cpu() for value in (q, Z, q_rec, x_rec))
        model.cpu()
    return GridResult(
        dataset=dataset, q=q, model=model, Z=Z, q_reconstructed=q_rec, x_reconstructed=x_rec,
        topology=grid_topology(Z, dataset.shape),
    )
