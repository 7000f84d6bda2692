"""The generalisation benchmark: movements nobody demonstrated, scored against ground truth.

Each *case* is one seeded data set of a *family* (a class of movements in one placement)
under one *variation* (noise, per-demonstration velocity profiles or durations, a held-out
movement off the middle of its neighbours). One movement is held out of everything a method
sees; the method gets the other demonstrations and the held-out movement's *task
parameters* (start and goal of a reach; amplitude and centre of a figure-8; its duration)
and synthesises it. The generator knows the ground truth.

Methods (:data:`METHODS`; all run on the same cases by the same code):

========================  ==================================================================
``paper``                 GPLVM, discrete/periodic CP fitted to the representative's latent
                          path, start/goal (amplitude/baseline) of the new movement *averaged
                          in latent space* from its two neighbours, weighted by where its
                          task parameters lie between theirs (the paper's reading; the
                          plain average when it is midway)
``default``               what the library's default gives a user: computed by
                          ``motionlatent.pipeline.run_latent_pipeline`` itself (its own GPLVM
                          fit, :func:`~motionlatent.pipeline.default_policy`, time
                          registration of reaches, the conditioned interpolation; the same
                          reading as ``registered``, by the library's code path)
``task_ends``             the library default before issue 12: as ``paper``, but start and
                          goal from the *task-space endpoints* (IK, then
                          ``GPLVM.project``); periodic families have no endpoints (n/a)
``similarity``            as ``task_ends``, but the representative's CP is carried to the
                          task-space endpoints by a similarity (rotation and uniform scale,
                          :func:`similarity_transfer`) instead of the per-axis scaled forcing
``conditioned``           GPLVM; the CP is fitted to the time-normalised blend of the two
                          neighbours' latent paths (the policy is conditioned on the task
                          parameters instead of one representative) and carried to the
                          task-space endpoints by the same similarity (the per-axis scaled
                          forcing blows up where the blend barely moves along one latent
                          axis) (discrete), or rolled out as fitted (periodic)
``registered``            ``conditioned`` on time-registered demonstrations: each reach's joint
                          path replayed along the *common phase* (the mean of the training
                          reaches' task-space progress, ``motionlatent.registration``)
                          before the GPLVM and the CP;
                          the new movement comes out with that common timing (periodic
                          families: as ``conditioned``)
``pca``                   ``conditioned`` with a 2-D PCA instead of the GPLVM
``task_dmp_ik``           a DMP in task space fitted to the representative, modulated to the
                          new start/goal (amplitude/centre), then IK
``joint_dmp``             a DMP in joint space fitted to the representative, modulated to the
                          IK of the new start/goal (periodic: amplitude ratio, baseline
                          averaged from the neighbours)
``blend``                 the time-normalised weighted blend of the two neighbours (joint)
``nearest``               the neighbour with the larger weight, resampled to the duration
========================  ==================================================================

Scores (nMSE in 1e-3, ``motionlatent.evaluation.errors``; normalisers from the whole data
set of the case, every movement): ``interpolated`` is the held-out movement (joint, task,
and ``task_plane``: task error over the two in-plane coordinates the task varies in);
``modulated`` the other training movements reproduced from the representative's CP
(:data:`MODULATED_METHODS`; the latent methods share it within one latent space, so
``paper`` and ``task_ends`` share the scaled forcing's, ``similarity`` and ``conditioned``
the similarity's; ``pca`` is the similarity's in its PCA space, ``registered`` in its
registered GPLVM, each movement replayed along its own progress; ``default``'s is
``run_latent_pipeline``'s default ``modulation``, the same as ``registered``'s). Noise cells
also score against the noise-free movement
(``*_clean``); velocity-profile cells add the *timing floor* (the true path replayed with
the timing a method can know: the representative's, the neighbours' blended progress, or
the mean progress of the training reaches)
and a *registered* nMSE (after a monotone time alignment, DTW, to the ground truth).

``run_generalisation`` runs a grid of cells x seeds and returns a
:class:`GeneralisationReport` (records, summary with mean, std, 95 % t-interval, winners,
targets of issue 12 with pass/miss, Markdown tables, one PNG per family).
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from motionlatent._io import save_figure, write_json, write_text
from motionlatent.data.synthetic import (
    TrajectoryDataset,
    figure8,
    minimum_jerk,
    parallel_reaches,
    reach_path,
    star,
)
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.evaluation.baselines import (
    blend,
    dmp_transfer,
    nearest,
    periodic_transfer,
    similarity_map,
    similarity_transfer,
)
from motionlatent.evaluation.errors import NMSE_NORMALISER, NMSE_UNITS, nmse, nmse_normaliser
from motionlatent.gplvm import PCA
from motionlatent.kinematics import Robot
from motionlatent.pipeline import (
    decode,
    default_policy,
    require_ik,
    run_latent_pipeline,
    segment_weight,
)
from motionlatent.registration import (
    TimeRegistration,
    common_phase,
    register_time,
    retime,
    task_progress,
)
from motionlatent.threads import set_num_threads
from motionlatent.training import fit_latent_space

__all__ = [
    "EXTRA_FAMILIES",
    "FAMILIES",
    "METHODS",
    "METHOD_LABELS",
    "VARIATIONS",
    "Case",
    "Family",
    "GeneralisationReport",
    "Variation",
    "common_phase",
    "compare_reports",
    "dtw_path",
    "load_report",
    "main",
    "make_case",
    "registered_nmse",
    "retime",
    "run_generalisation",
    "similarity_map",
    "similarity_transfer",
    "task_progress",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Family:
    """A class of movements in one placement.

    Attributes:
        name: key of :data:`FAMILIES`.
        generator: a ``motionlatent.data.synthetic`` generator.
        options: its keyword arguments (without ``seed`` and ``noise_std``).
        representative: the movement the single-demonstration CPs are fitted to.
        held_out: the movement synthesised from the others (an interior one).
        off_midway: generator options that move ``held_out`` off the middle of its
            neighbours (weight 0.3 towards the upper neighbour).
        description: one line for reports.
        straight: whether its reaches are straight: the timing variations (and their
            floors) replay a reach's straight path with another timing, so they apply to
            straight families only.
    """

    name: str
    generator: Callable[..., TrajectoryDataset]
    options: dict[str, Any]
    representative: int
    held_out: int
    off_midway: dict[str, Any]
    description: str
    straight: bool = True

    @property
    def periodic(self) -> bool:
        """Whether the family's movements are rhythmic."""
        return self.generator is figure8


@dataclass(frozen=True)
class Variation:
    """How a family's demonstrations deviate from identical, equally spaced, clean ones.

    Attributes:
        name: key of :data:`VARIATIONS`.
        noise_std: in-plane measurement noise (m, per in-plane axis and sample).
        profile_powers: ``(low, high)``: each reach gets a velocity profile ``s^p`` with
            ``p`` drawn uniformly from the range (discrete families only).
        durations: ``(low, high)`` s: each reach gets its own duration, same ``dt``.
        off_midway: hold out a movement that is not midway between its neighbours.
        description: one line for reports.
    """

    name: str
    noise_std: float = 0.0
    profile_powers: tuple[float, float] | None = None
    durations: tuple[float, float] | None = None
    off_midway: bool = False
    description: str = ""

    def applies_to(self, family: Family) -> bool:
        """Timing variations are defined for straight reaches only (a figure-8 has no
        profile; a bowed reach's path is not rebuilt from its endpoints)."""
        timing = bool(self.profile_powers or self.durations)
        return not (timing and (family.periodic or not family.straight))


_DT = 0.02  # 51 samples per 1 s reach: small GPLVM fits (4 x 51 training points)
_JITTER = dict(placement_jitter=0.02, rotation_jitter=0.1)
_VERTICAL = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: The parallel families' off_midway reach offsets (the held-out reach 0.3 of the way from
#: its neighbour at -0.075 to the one at 0.075); read only (copied into the options).
_PARALLEL_OFF_MIDWAY = dict(offsets=(-0.15, -0.075, -0.03, 0.075, 0.15))

FAMILIES: dict[str, Family] = {
    family.name: family for family in (
        Family("parallel_vertical", parallel_reaches,
               dict(num_reaches=5, spacing=0.075, length=0.3, num_steps=51,
                    centre=(0.62, 0.0, -0.05), plane_axes=_VERTICAL, **_JITTER),
               0, 2, _PARALLEL_OFF_MIDWAY,
               "today's preset: 0.3 m lateral reaches stacked vertically in the plane x = 0.62"),
        Family("parallel_radial", parallel_reaches,
               dict(num_reaches=5, spacing=0.075, length=0.25, num_steps=51,
                    centre=(0.625, 0.0, 0.0), plane_axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
                    **_JITTER),
               0, 2, _PARALLEL_OFF_MIDWAY,
               "horizontal plane z = 0: 0.25 m reaches radially away from the base (along "
               "x), 0.075 m apart along y"),
        Family("parallel_long", parallel_reaches,
               dict(num_reaches=5, spacing=0.075, length=0.5, num_steps=51,
                    centre=(0.62, 0.0, -0.1), plane_axes=_VERTICAL, **_JITTER),
               0, 2, _PARALLEL_OFF_MIDWAY,
               "long 0.5 m lateral reaches in the plane x = 0.62"),
        Family("star", star,
               dict(num_reaches=5, num_steps=51, centre=(0.62, -0.15, -0.15),
                    plane_axes=_VERTICAL, **_JITTER),
               0, 2, dict(angles=(0.0, math.pi / 8, 0.2 * math.pi, 3 * math.pi / 8,
                                  math.pi / 2)),
               "the paper's star: 5 reaches from a quarter circle of 0.075 m to one of 0.3 m"),
        Family("figure8", figure8,
               dict(amplitudes=(0.1, 0.2, 0.3), scale=0.6, num_steps=100,
                    centre=(0.62, 0.0, -0.05), plane_axes=_VERTICAL, **_JITTER),
               2, 1, dict(amplitudes=(0.1, 0.16, 0.3)),
               "figure-8s of amplitude 0.06, 0.12, 0.18 m (one 2 s period, 100 samples)"),
    )
}
#: Families beyond issue 12's grid, reported on their own (``run_generalisation`` runs
#: :data:`FAMILIES` unless told otherwise).
EXTRA_FAMILIES: dict[str, Family] = {
    family.name: family for family in (
        Family("parallel_curved", parallel_reaches,
               dict(num_reaches=5, spacing=0.075, length=0.3, num_steps=51,
                    centre=(0.62, 0.0, -0.05), plane_axes=_VERTICAL, bulge=0.02,
                    bulge_growth=2.0, **_JITTER),
               0, 2, _PARALLEL_OFF_MIDWAY,
               "parallel_vertical's reaches bowed sideways by 0.02 + 2 v^2 m (v: the "
               "reach's offset; 0.065 m at the outer reaches, 0.02 m at the middle one): "
               "not affine images of one reach", straight=False),
    )
}
_ALL_FAMILIES = {**FAMILIES, **EXTRA_FAMILIES}

VARIATIONS: dict[str, Variation] = {
    v.name: v for v in (
        Variation("clean", description="identical timing, equally spaced, no noise"),
        Variation("noise_1mm", noise_std=0.001, description="1 mm in-plane noise"),
        Variation("noise_3mm", noise_std=0.003, description="3 mm in-plane noise"),
        Variation("velocity_profiles", profile_powers=(0.8, 1.25),
                  description="each reach its own velocity profile s^p, p in [0.8, 1.25]"),
        Variation("durations", durations=(0.8, 1.2),
                  description="each reach its own duration, 0.8-1.2 s"),
        Variation("off_midway", off_midway=True,
                  description="held-out movement at 0.3 of the way between its neighbours"),
    )
}

METHODS = ("paper", "default", "task_ends", "similarity", "conditioned", "registered", "pca",
           "task_dmp_ik", "joint_dmp", "blend", "nearest")
#: Report labels; every table names the interpolation reading of the latent methods.
METHOD_LABELS = {
    "paper": "GPLVM+CP, latent averaging (paper)",
    "default": "library default (run_pipeline: registered, conditioned, similarity)",
    "task_ends": "GPLVM+CP, task-space endpoints (library default before issue 12)",
    "similarity": "GPLVM+CP, task-space endpoints, similarity modulation",
    "conditioned": "GPLVM, neighbour-conditioned CP, task-space endpoints",
    "registered": "time-registered GPLVM, neighbour-conditioned CP, task-space endpoints",
    "pca": "PCA, neighbour-conditioned CP, task-space endpoints",
    "task_dmp_ik": "DMP in task space + IK",
    "joint_dmp": "DMP in joint space",
    "blend": "time-normalised blend of neighbours",
    "nearest": "nearest demonstration",
}
BASELINES = ("pca", "task_dmp_ik", "joint_dmp", "blend", "nearest")
CANDIDATES = ("default", "task_ends", "similarity", "conditioned", "registered")
#: The timing floor each candidate is held to: the timing its held-out movement comes out
#: with (``rep_timing`` where not listed).
TIMINGS = {"default": "mean_timing", "conditioned": "neighbour_timing",
           "registered": "mean_timing"}
#: Methods with a modulated column: the representative's CP modulated to the other training
#: movements (the latent ones share it within one latent space; ``default``:
#: ``run_latent_pipeline``'s default ``modulation``).
MODULATED_METHODS = ("paper", "default", "task_ends", "similarity", "conditioned", "registered",
                     "pca", "joint_dmp")


@dataclass
class Case:
    """One seeded data set with a held-out movement and everything needed to score it.

    Lists hold one tensor per movement (``T_m`` may differ). ``x``/``q`` are what the
    methods may see (noisy if the variation adds noise); ``x_clean``/``q_clean`` the
    noise-free movements (the same tensors without noise). ``weight`` is where the held-out
    task parameters lie between the neighbours' (0: the first, 1: the second).
    ``target``: discrete ``start``/``goal`` (3,) and their IK ``q_ends`` (2, J); periodic
    ``amplitude`` (relative to the representative's) and ``centre`` (3,).
    """

    family: Family
    variation: Variation
    seed: int
    dt: float
    x: list[torch.Tensor]
    q: list[torch.Tensor]
    x_clean: list[torch.Tensor]
    q_clean: list[torch.Tensor]
    representative: int
    held_out: int
    neighbours: tuple[int, int]
    weight: float
    target: dict[str, torch.Tensor]
    plane: torch.Tensor  # (2, 3) in-plane axes of the task
    floors: dict[str, tuple[torch.Tensor, torch.Tensor]] = field(default_factory=dict)

    @property
    def periodic(self) -> bool:
        """Whether the movements are rhythmic."""
        return self.family.periodic

    @property
    def train(self) -> list[int]:
        """Movements a method may see."""
        return [m for m in range(len(self.x)) if m != self.held_out]

    @property
    def period(self) -> float | None:
        """Periodic families: the period (s), a known task parameter (each demonstration
        is one cycle); ``None`` for reaches."""
        return len(self.x[0]) * self.dt if self.periodic else None

    @property
    def num_steps(self) -> int:
        """Samples of the held-out movement (its duration is a task parameter)."""
        return len(self.x[self.held_out])

    def normalisers(self) -> dict[str, torch.Tensor]:
        """Per-dimension variances over the whole data set (every movement, as seen)."""
        x_all = torch.cat(self.x)
        return {"joint": nmse_normaliser(torch.cat(self.q)), "task": nmse_normaliser(x_all),
                "task_plane": nmse_normaliser(self.in_plane(x_all))}

    def in_plane(self, x: torch.Tensor) -> torch.Tensor:
        """In-plane coordinates ``(..., 2)`` (m) of task positions ``x (..., 3)``."""
        return x @ self.plane.T


def _draw(generator: torch.Generator, bounds: tuple[float, float], num: int) -> list[float]:
    low, high = bounds
    return (low + (high - low) * torch.rand(num, generator=generator, dtype=torch.float64)
            ).tolist()


def make_case(family: Family | str, variation: Variation | str, seed: int, robot: Robot,
              ik_options: dict[str, Any] | None = None,
              ik_cache: dict[bytes, list[torch.Tensor]] | None = None) -> Case:
    """Generate, solve IK for and describe one case (no method has run yet).

    ``ik_cache``: joint paths of task paths solved before, keyed by the paths' bytes (one
    dict per robot and IK options): the noise cells' clean movements are the clean cell's,
    solved once. IK is deterministic, so the cache changes no result.

    Raises:
        ValueError: if the variation does not apply to the family.
        RuntimeError: if IK fails (``require_ik``).
    """
    family = _ALL_FAMILIES[family] if isinstance(family, str) else family
    variation = VARIATIONS[variation] if isinstance(variation, str) else variation
    if not variation.applies_to(family):
        raise ValueError(f"variation {variation.name!r} does not apply to {family.name!r}")
    ik_options = dict(ik_options or {})
    draws = torch.Generator().manual_seed(10_007 * int(seed) + 17)
    options = dict(family.options, seed=int(seed))
    if variation.off_midway:
        options.update(family.off_midway)
    num = (len(options["amplitudes"]) if family.periodic else options["num_reaches"])
    powers = (_draw(draws, variation.profile_powers, num) if variation.profile_powers
              else [1.0] * num)
    if variation.profile_powers:
        options["profile_powers"] = powers
    clean = family.generator(**options, noise_std=0.0)
    data = family.generator(**options, noise_std=variation.noise_std,
                            noise_in_plane=True) if variation.noise_std > 0 else clean
    dt = clean.dt
    if variation.durations:
        durations = _draw(draws, variation.durations, num)
        x_clean = [reach_path(clean.params["target_start"][m], clean.params["target_goal"][m],
                              duration=d, dt=dt, power=powers[m])
                   for m, d in enumerate(durations)]
        x = x_clean
    else:
        x_clean, x = list(clean.x), list(data.x)

    def solve(paths: list[torch.Tensor]) -> list[torch.Tensor]:
        if len({len(p) for p in paths}) == 1:
            return list(require_ik(robot, torch.stack(paths), trajectory=True, **ik_options))
        return [require_ik(robot, p, trajectory=True, **ik_options) for p in paths]

    def ik(paths: list[torch.Tensor]) -> list[torch.Tensor]:
        if ik_cache is None:
            return solve(paths)
        key = b"".join(p.numpy().tobytes() + bytes(str(p.shape), "ascii") for p in paths)
        if key not in ik_cache:
            ik_cache[key] = solve(paths)
        return ik_cache[key]

    q = ik(x)
    q_clean = ik(x_clean) if variation.noise_std > 0 else q
    h = family.held_out
    a, b = h - 1, h + 1
    if family.periodic:
        amps = clean.params["amplitude"]
        weight = segment_weight(amps[h:h + 1], amps[a:a + 1], amps[b:b + 1])
        target = {"amplitude": amps[h] / amps[family.representative],
                  "centre": clean.params["centre"][h]}
    else:
        ends = torch.stack([clean.params["target_start"], clean.params["target_goal"]], 1)
        weight = segment_weight(ends[h], ends[a], ends[b])
        q_guess = (1 - weight) * torch.stack([q[a][0], q[a][-1]]) + weight * torch.stack(
            [q[b][0], q[b][-1]])
        q_ends = require_ik(robot, ends[h], trajectory=False, q0=q_guess, **ik_options)
        target = {"start": ends[h, 0], "goal": ends[h, 1], "q_ends": q_ends}
    case = Case(family=family, variation=variation, seed=int(seed), dt=dt, x=x, q=q,
                x_clean=x_clean, q_clean=q_clean, representative=family.representative,
                held_out=h, neighbours=(a, b), weight=weight, target=target,
                plane=clean.params["plane"])
    if variation.profile_powers:
        steps = case.num_steps
        s = minimum_jerk(steps)
        known = {"rep_timing": s ** powers[family.representative],
                 "neighbour_timing": (1 - weight) * s ** powers[a] + weight * s ** powers[b],
                 "mean_timing": common_phase([task_progress(x[m]) for m in case.train],
                                             steps)}
        for name, progress in known.items():
            path = target["start"] + progress[:, None] * (target["goal"] - target["start"])
            case.floors[name] = (path, ik([path])[0])
    return case


# -- latent spaces ------------------------------------------------------------------------


@dataclass
class _Space:
    """A fitted latent space: training latents per movement, projection and decoding."""

    Z: dict[int, torch.Tensor]
    project: Callable[[torch.Tensor], torch.Tensor]
    decode: Callable[[torch.Tensor], torch.Tensor]


def _fit_space(case: Case, kind: str, max_steps: int,
               q: dict[int, torch.Tensor] | None = None) -> _Space:
    """``kind``: ``gplvm`` or ``pca``, fitted to the training movements' joint paths ``q``
    (default: as seen; the ``registered`` method passes them time-registered)."""
    train = case.train
    q = {m: case.q[m] for m in train} if q is None else q
    lengths = [len(q[m]) for m in train]
    Y = torch.cat([q[m] for m in train])
    if kind == "gplvm":
        model = fit_latent_space(Y, 2, sequence_lengths=lengths, seed=case.seed,
                                 max_steps=max_steps)
        Z = model.Z.detach()
        return _Space(dict(zip(train, Z.split(lengths))),
                      lambda q: model.project(q).detach(),
                      lambda Z_new: decode(model, Z_new).detach())
    pca = PCA(2).fit(Y)
    return _Space(dict(zip(train, pca.Z.split(lengths))), pca.project, pca.predict)


# -- time registration -------------------------------------------------------------------


def _registered(case: Case) -> TimeRegistration:
    """The training reaches' :class:`~motionlatent.registration.TimeRegistration`, indexed
    by position in ``case.train`` (``identity`` where every reach already follows the common
    phase: the unregistered GPLVM fit is then shared)."""
    return register_time([case.x[m] for m in case.train])


def _tau(case: Case, length: int, demo_length: int) -> float:
    return (length - 1) / (demo_length - 1)


def _modulated(case: Case, space: _Space, similarity: bool) -> dict[int, torch.Tensor]:
    """Joint paths of the training movements from the representative's latent CP, carried
    to each one's latent start and goal by the scaled forcing or (``similarity``, discrete
    families) by :func:`similarity_transfer`."""
    rep = case.representative
    policy = (PeriodicDMP().fit(space.Z[rep][None], dt=case.dt, period=case.period)
              if case.periodic else DiscreteDMP().fit(space.Z[rep][None], dt=case.dt))
    out = {}
    for m in case.train:
        if m == rep:
            continue
        if similarity and not case.periodic:
            Z_m = space.Z[m]
            out[m] = space.decode(similarity_transfer(space.Z[rep], case.dt, Z_m[0], Z_m[-1],
                                                      len(Z_m)))
            continue
        est = policy.estimate_modulation(space.Z[m][None])
        Z, _ = policy.modulate(**est).rollout(num_steps=len(space.Z[m]))
        out[m] = space.decode(Z[0].detach())
    return out


def _latent_held_out(case: Case, space: _Space, reading: str) -> torch.Tensor | None:
    """Joint path of the held-out movement; ``reading``: ``latent_average``,
    ``task_ends`` (representative CP, scaled forcing), ``similarity`` (representative CP,
    :func:`similarity_transfer`) or ``conditioned`` (neighbour-blend CP, similarity)."""
    rep, (a, b), w, steps = case.representative, case.neighbours, case.weight, case.num_steps
    if case.periodic:
        if reading in ("task_ends", "similarity"):
            return None  # no endpoints to ask for
        if reading == "conditioned":
            Z_blend = blend([space.Z[a], space.Z[b]], [1 - w, w], steps)
            policy = PeriodicDMP().fit(Z_blend[None], dt=case.dt, period=case.period)
            return space.decode(policy.rollout(num_steps=steps)[0][0].detach())
        policy = PeriodicDMP().fit(space.Z[rep][None], dt=case.dt, period=case.period)
        ea, eb = (policy.estimate_modulation(space.Z[m][None]) for m in (a, b))
        mixed = {k: (1 - w) * ea[k] + w * eb[k] for k in ea}
        return space.decode(policy.modulate(**mixed).rollout(num_steps=steps)[0][0].detach())
    if reading == "conditioned":
        demo = blend([space.Z[a], space.Z[b]], [1 - w, w], steps)
    else:
        demo = space.Z[rep]
    if reading == "latent_average":
        z0 = (1 - w) * space.Z[a][0] + w * space.Z[b][0]
        g = (1 - w) * space.Z[a][-1] + w * space.Z[b][-1]
    else:
        z0, g = space.project(case.target["q_ends"])
    tau = _tau(case, steps, len(demo))
    if reading in ("conditioned", "similarity"):
        return space.decode(similarity_transfer(demo, case.dt, z0, g, steps))
    policy = DiscreteDMP().fit(demo[None], dt=case.dt)
    Z, _ = policy.modulate(z0=z0[None], g=g[None], tau=tau).rollout(num_steps=steps)
    return space.decode(Z[0].detach())


# -- methods -------------------------------------------------------------------------------


@dataclass
class Prediction:
    """A method's joint paths: the held-out movement and the modulated training ones."""

    held_out: torch.Tensor | None  # (T_h, J) or None where the method does not apply
    modulated: dict[int, torch.Tensor] | None = None


class _Runner:
    """Runs every method on one case, sharing the fitted latent spaces."""

    def __init__(self, case: Case, robot: Robot, ik_options: dict[str, Any], max_steps: int):
        self.case, self.robot, self.ik_options, self.max_steps = case, robot, ik_options, max_steps
        self._spaces: dict[str, _Space] = {}
        self._modulated: dict[tuple[str, bool], dict[int, torch.Tensor]] = {}
        self._registration: TimeRegistration | None = None

    def space(self, kind: str) -> _Space:
        """``gplvm``, ``pca`` or ``registered`` (a GPLVM on the time-registered paths)."""
        if kind not in self._spaces:
            if kind == "registered":
                reg = self.registration()
                q = {m: reg.register(k, self.case.q[m]) for k, m in enumerate(self.case.train)}
                self._spaces[kind] = (self.space("gplvm") if reg.identity else
                                      _fit_space(self.case, "gplvm", self.max_steps, q))
            else:
                self._spaces[kind] = _fit_space(self.case, kind, self.max_steps)
        return self._spaces[kind]

    def registration(self) -> TimeRegistration:
        if self._registration is None:
            self._registration = _registered(self.case)
        return self._registration

    def modulated(self, kind: str, similarity: bool) -> dict[int, torch.Tensor]:
        if (kind, similarity) not in self._modulated:
            self._modulated[kind, similarity] = _modulated(self.case, self.space(kind),
                                                           similarity)
        return self._modulated[kind, similarity]

    def library_default(self) -> Prediction:
        """What a user of the library gets: ``run_latent_pipeline`` with its defaults (and
        ``run_pipeline``'s: :func:`~motionlatent.pipeline.default_policy`, time registration
        of discrete reaches) on the case's joint paths, its own GPLVM fit (the benchmark's
        fit settings), the case's weight, for figure-8s the known period (a task
        parameter, as every periodic method here gets) and, for reaches, the IK of the
        task-space start and goal (``interpolate_in_task_space``)."""
        c = self.case
        fit = functools.partial(fit_latent_space, latent_dim=2, seed=c.seed,
                                max_steps=self.max_steps)
        result = run_latent_pipeline(
            list(c.q), list(c.x), dt=c.dt, to_task=self.robot.fk, fit_model=fit,
            policy=default_policy(c.periodic), representative=c.representative,
            held_out=c.held_out, neighbours=c.neighbours, weight=c.weight,
            register_time=not c.periodic, period=c.period,
            interpolation_ends=None if c.periodic else c.target["q_ends"],
            name=f"{c.family.name}/{c.variation.name}")
        return Prediction(result.q_interpolated,
                          dict(zip(result.modulated, result.q_modulated)))

    def ik_path(self, x: torch.Tensor) -> torch.Tensor:
        return require_ik(self.robot, x, trajectory=True, **self.ik_options)

    def __call__(self, method: str) -> Prediction:
        c = self.case
        rep, (a, b), w, steps = c.representative, c.neighbours, c.weight, c.num_steps
        if method == "default":
            return self.library_default()
        if method == "registered" and not c.periodic:
            reg = self.registration()
            held = _latent_held_out(c, self.space("registered"), "conditioned")
            # The training movements' own timings are known: each modulated one is
            # replayed along its own progress.
            modulated = {m: reg.unregister(c.train.index(m), q_m)
                         for m, q_m in self.modulated("registered", True).items()}
            return Prediction(held, modulated)
        if method in ("paper", "task_ends", "similarity", "conditioned", "pca", "registered"):
            kind = "pca" if method == "pca" else "gplvm"
            reading = {"paper": "latent_average", "task_ends": "task_ends",
                       "similarity": "similarity"}.get(method, "conditioned")
            held = _latent_held_out(c, self.space(kind), reading)
            similarity = reading in ("similarity", "conditioned")
            return Prediction(held, self.modulated(kind, similarity)
                              if method in MODULATED_METHODS else None)
        if method == "blend":
            return Prediction(blend([c.q[a], c.q[b]], [1 - w, w], steps))
        if method == "nearest":
            return Prediction(nearest([c.q[a], c.q[b]], [1 - w, w], steps))
        if method == "task_dmp_ik":
            if c.periodic:
                x_new = periodic_transfer(c.x[rep], c.dt, c.target["amplitude"],
                                          c.target["centre"], steps, c.period)
            else:
                x_new = dmp_transfer(c.x[rep], c.dt, c.target["start"], c.target["goal"], steps)
            return Prediction(self.ik_path(x_new))
        if method == "joint_dmp":
            if c.periodic:
                policy = PeriodicDMP().fit(c.q[rep][None], dt=c.dt, period=c.period)
                ea, eb = (policy.estimate_modulation(c.q[m][None]) for m in (a, b))
                baseline = ((1 - w) * ea["z_m"] + w * eb["z_m"])[0]
                return Prediction(periodic_transfer(c.q[rep], c.dt, c.target["amplitude"],
                                                    baseline, steps, c.period))
            modulated = {m: dmp_transfer(c.q[rep], c.dt, c.q[m][0], c.q[m][-1], len(c.q[m]))
                         for m in c.train if m != rep}
            q_ends = c.target["q_ends"]
            return Prediction(dmp_transfer(c.q[rep], c.dt, q_ends[0], q_ends[1], steps),
                              modulated)
        raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


# -- scores --------------------------------------------------------------------------------


def dtw_path(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Monotone alignment (dynamic time warping, squared Euclidean cost) of ``a (T, D)``
    and ``b (S, D)``: index arrays ``(i, j)`` of equal length, from ``(0, 0)`` to
    ``(T-1, S-1)``, each step advancing ``i``, ``j`` or both by one."""
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    T, S = cost.shape
    acc = np.full((T + 1, S + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, T + 1):
        row, prev = acc[i], acc[i - 1]
        for j in range(1, S + 1):
            row[j] = cost[i - 1, j - 1] + min(prev[j - 1], prev[j], row[j - 1])
    i, j = T, S
    path = [(T - 1, S - 1)]
    while (i, j) != (1, 1):
        steps = ((acc[i - 1, j - 1], i - 1, j - 1), (acc[i - 1, j], i - 1, j),
                 (acc[i, j - 1], i, j - 1))
        _, i, j = min(steps, key=lambda s: s[0])
        path.append((i - 1, j - 1))
    ii, jj = np.array(path[::-1]).T
    return ii, jj


def registered_nmse(pred: torch.Tensor, target: torch.Tensor, normaliser: torch.Tensor,
                    align: tuple[np.ndarray, np.ndarray]) -> torch.Tensor:
    """nMSE of ``pred`` against ``target`` along a monotone alignment ``(i, j)`` of their
    samples (``dtw_path``): timing differences do not count, path differences do."""
    i, j = (torch.as_tensor(k) for k in align)
    return nmse(pred[i], target[j], normaliser)


def _score(case: Case, q_pred: torch.Tensor, m: int, robot: Robot,
           norm: dict[str, torch.Tensor], extra: bool) -> dict[str, float]:
    x_pred = robot.fk(q_pred)
    out = {}
    truths = {"": (case.q[m], case.x[m])}
    if case.variation.noise_std > 0:
        truths["_clean"] = (case.q_clean[m], case.x_clean[m])
    for suffix, (q_true, x_true) in truths.items():
        out["joint" + suffix] = float(nmse(q_pred, q_true, norm["joint"])) / NMSE_UNITS
        out["task" + suffix] = float(nmse(x_pred, x_true, norm["task"])) / NMSE_UNITS
        out["task_plane" + suffix] = float(nmse(case.in_plane(x_pred), case.in_plane(x_true),
                                                norm["task_plane"])) / NMSE_UNITS
    if extra and case.variation.profile_powers:
        scale = norm["task_plane"].sqrt()
        align = dtw_path((case.in_plane(x_pred) / scale).numpy(),
                         (case.in_plane(case.x[m]) / scale).numpy())
        out["joint_registered"] = float(registered_nmse(q_pred, case.q[m], norm["joint"],
                                                        align)) / NMSE_UNITS
        out["task_registered"] = float(registered_nmse(x_pred, case.x[m], norm["task"],
                                                       align)) / NMSE_UNITS
    return out


def evaluate_case(case: Case, robot: Robot, methods: Sequence[str] = METHODS, *,
                  ik_options: dict[str, Any] | None = None, max_steps: int = 30
                  ) -> list[dict[str, Any]]:
    """Run ``methods`` on ``case``; one record per method with its scores (1e-3 nMSE).

    A record: ``family``, ``variation``, ``seed``, ``method``, ``weight``, ``interpolated``
    (``{space: value}`` or None where the method does not apply), ``modulated`` (mean over
    the modulated movements, or None), ``floor`` (velocity cells: ``{timing: {space}}``).
    A method that raises ``RuntimeError`` on the case (IK of its path failing) gets a record
    with no scores and ``failed`` (the message) instead of ending the run; the report lists
    such failures and its means leave them out.
    """
    ik_options = dict(ik_options or {})
    runner = _Runner(case, robot, ik_options, max_steps)
    norm = case.normalisers()
    floors = {name: {"joint": float(nmse(q, case.q[case.held_out], norm["joint"])) / NMSE_UNITS,
                     "task": float(nmse(x, case.x[case.held_out], norm["task"])) / NMSE_UNITS}
              for name, (x, q) in case.floors.items()}
    records = []
    for method in methods:
        try:
            pred = runner(method)
        except RuntimeError as error:  # e.g. require_ik: the method's path is out of reach
            log.warning("%s/%s seed %d: %s failed: %s", case.family.name, case.variation.name,
                        case.seed, method, error)
            records.append({"family": case.family.name, "variation": case.variation.name,
                            "seed": case.seed, "method": method, "weight": case.weight,
                            "interpolated": None, "modulated": None, "floor": floors,
                            "failed": str(error)})
            continue
        held = None if pred.held_out is None else _score(case, pred.held_out, case.held_out,
                                                         robot, norm, extra=True)
        modulated = None
        if pred.modulated:
            per = [_score(case, q_m, m, robot, norm, extra=False)
                   for m, q_m in pred.modulated.items()]
            modulated = {k: float(np.mean([p[k] for p in per])) for k in per[0]}
        records.append({"family": case.family.name, "variation": case.variation.name,
                        "seed": case.seed, "method": method, "weight": case.weight,
                        "interpolated": held, "modulated": modulated, "floor": floors})
    return records


# -- report --------------------------------------------------------------------------------


def _stats(values: Sequence[float]) -> dict[str, float]:
    """Mean, sample std, 95 % t-interval half-width, max, n."""
    v = np.asarray(values, dtype=np.float64)
    n = len(v)
    std = float(v.std(ddof=1)) if n > 1 else 0.0
    half = float(_t975(n - 1) * std / math.sqrt(n)) if n > 1 else float("nan")
    return {"mean": float(v.mean()), "std": std, "ci95": half, "max": float(v.max()), "n": n}


def _t975(dof: int) -> float:
    """Two-sided 95 % quantile of Student's t (table to 30 dof, then the normal's 1.96)."""
    table = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201,
             2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074,
             2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]
    return table[dof - 1] if 1 <= dof <= len(table) else 1.96


@dataclass
class GeneralisationReport:
    """Records of a benchmark run and everything derived from them.

    Attributes:
        records: one dict per (family, variation, seed, method), see :func:`evaluate_case`.
        settings: what was run (families, variations, seeds, methods, max_steps).
    """

    records: list[dict[str, Any]]
    settings: dict[str, Any]

    def cells(self) -> list[tuple[str, str]]:
        """(family, variation) pairs in run order."""
        seen: dict[tuple[str, str], None] = {}
        for r in self.records:
            seen[(r["family"], r["variation"])] = None
        return list(seen)

    def values(self, family: str, variation: str, method: str, column: str, space: str
               ) -> list[float]:
        """Per-seed values of one score (empty where the method does not apply)."""
        out = []
        for r in self.records:
            if (r["family"], r["variation"], r["method"]) == (family, variation, method):
                scores = r[column]
                if scores is not None and space in scores:
                    out.append(scores[space])
        return out

    def floor_values(self, family: str, variation: str, timing: str, space: str
                     ) -> list[float]:
        """Per-seed timing floors of a velocity-profile cell."""
        return [r["floor"][timing][space] for r in self.records
                if (r["family"], r["variation"]) == (family, variation)
                and r["method"] == self.settings["methods"][0] and timing in r["floor"]]

    def summary(self) -> dict[str, Any]:
        """``{family/variation: {method: {column: {space: stats}}}}`` plus winners."""
        out: dict[str, Any] = {}
        for family, variation in self.cells():
            cell: dict[str, Any] = {"methods": {}, "winner": {}}
            for method in self.settings["methods"]:
                cols = {}
                for column in ("interpolated", "modulated"):
                    spaces = {}
                    for space in _spaces_of(self.records, family, variation, column):
                        vals = self.values(family, variation, method, column, space)
                        if vals:
                            spaces[space] = _stats(vals)
                    cols[column] = spaces
                cell["methods"][method] = cols
            for space in ("joint", "task"):
                means = {m: s["interpolated"][space]["mean"]
                         for m, s in cell["methods"].items() if space in s["interpolated"]}
                cell["winner"][space] = min(means, key=means.get) if means else None
            floors = {}
            for timing in dict.fromkeys(("rep_timing", *TIMINGS.values())):
                for space in ("joint", "task"):
                    vals = self.floor_values(family, variation, timing, space)
                    if vals:
                        floors.setdefault(timing, {})[space] = _stats(vals)
            if floors:
                cell["floor"] = floors
            out[f"{family}/{variation}"] = cell
        return out

    def targets(self, candidate: str = "conditioned") -> list[dict[str, Any]]:
        """Issue 12's targets for one candidate method, each with ``passed`` True/False."""
        summary = self.summary()
        checks = []
        for key, cell in summary.items():
            family, variation = key.split("/")
            mine = cell["methods"].get(candidate, {}).get("interpolated", {})
            for space in ("joint", "task"):
                won = _won(cell, candidate, space)
                if won is None:
                    continue
                ours, best, theirs = won
                checks.append({
                    "target": f"{key}: mean {space} nMSE <= best baseline's",
                    "value": f"{ours:.3g} vs {best} {theirs:.3g}",
                    "passed": ours <= theirs})
            if family in ("parallel_radial", "parallel_long") and variation == "clean":
                for column in ("modulated", "interpolated"):
                    for space in ("joint", "task"):
                        vals = self.values(family, variation, candidate, column, space)
                        if not vals:
                            continue
                        mean = float(np.mean(vals))
                        checks.append({
                            "target": f"{key}: {column} {space} <= 1.0 on every seed, none "
                                      "above 2x the mean",
                            "value": f"max {max(vals):.3g}, mean {mean:.3g}",
                            "passed": max(vals) <= 1.0 and max(vals) <= 2 * mean})
            if variation == "velocity_profiles" and "floor" in cell:
                timing = TIMINGS.get(candidate, "rep_timing")
                for space in ("joint", "task"):
                    reg = self.values(family, variation, candidate, "interpolated",
                                      f"{space}_registered")
                    raw = mine.get(space, {}).get("mean")
                    floor = cell["floor"].get(timing, {}).get(space, {}).get("mean")
                    if reg:
                        checks.append({"target": f"{key}: registered {space} nMSE <= 2.0",
                                       "value": f"{np.mean(reg):.3g}",
                                       "passed": float(np.mean(reg)) <= 2.0})
                    if raw is not None and floor is not None:
                        checks.append({
                            "target": f"{key}: raw {space} nMSE within 1.2x the timing floor "
                                      f"({timing})",
                            "value": f"{raw:.3g} vs floor {floor:.3g}",
                            "passed": raw <= 1.2 * floor})
        return checks

    def _candidates(self) -> list[str]:
        """The :data:`CANDIDATES` this run has records of."""
        return [c for c in CANDIDATES if c in self.settings["methods"]]

    def overview(self) -> str:
        """One line per cell: interpolated joint / task nMSE (mean over seeds) of each latent
        method that was run (the paper's reading, the library default, the other
        candidates) and the best baseline, and the winner."""
        summary = self.summary()
        heads = {"paper": "paper (latent averaging)",
                 "default": "default (library, run_pipeline)",
                 "task_ends": "task_ends (default before issue 12)"}
        shown = [m for m in ("paper", *CANDIDATES) if m in self.settings["methods"]]
        lines = ["| cell | " + " | ".join(heads.get(m, m) for m in shown)
                 + " | best baseline | winner joint / task |",
                 "| --- |" + " --- |" * (len(shown) + 2)]
        for key, cell in summary.items():
            def pair(method: str) -> str:
                cols = cell["methods"].get(method, {}).get("interpolated", {})
                if "joint" not in cols:
                    return "n/a"
                return f"{cols['joint']['mean']:.3g} / {cols['task']['mean']:.3g}"
            best = (_best_baseline(cell, "joint") or (None,))[0]
            lines.append(f"| {key} | " + " | ".join(pair(m) for m in shown) + " | "
                         f"{'n/a' if best is None else best + ' ' + pair(best)} | "
                         f"{cell['winner']['joint']} / {cell['winner']['task']} |")
        return "\n".join(lines)

    def markdown(self) -> str:
        """Tables per family (interpolated and modulated, both readings labelled),
        winners, and the targets with pass/miss marks."""
        summary = self.summary()
        lines = [
            "# Generalisation benchmark",
            "",
            f"nMSE in units of 1e-3 ({NMSE_NORMALISER}). Each entry: mean +- std [95 % "
            "t-interval half-width] over seeds "
            f"({len(self.settings['seeds'])} per cell). *interpolated*: the held-out "
            "movement, synthesised from the other demonstrations and its own task "
            "parameters; *task (plane)*: task error over the two coordinates the task "
            "varies in; *modulated*: the other training movements from the representative's "
            "CP, carried to each one's latent endpoints by the scaled forcing (paper, "
            "task_ends) or the similarity (similarity, conditioned, registered, default, "
            "pca). GPLVM fits: "
            "L-BFGS, at most "
            f"{self.settings['max_steps']} steps.",
            "",
            "Read with care: the candidates beyond the paper, and the library default among "
            "them, were chosen on these cells' seeds "
            f"{_CHOSEN_ON[0]}-{_CHOSEN_ON[-1]} (no held-out split of families); "
            + ("this run's seeds are all held out (none was used to choose). "
               if not set(self.settings["seeds"]) & set(_CHOSEN_ON) else
               "this run is (partly) in-sample. ")
            + "The issue-12 families are affine images of one task-space "
            "movement solved by the same IK, so `task_dmp_ik` (a scaled DMP in task space, "
            "then that IK) reproduces their clean and off-midway cells exactly (~1e-13) by "
            "construction, and their duration cells up to the retimed integration's error "
            "(~2e-3): no latent method can win the former. "
            "`parallel_curved` (not affine) is the family where it is no oracle.",
            "",
            "## Overview (interpolated joint / task, mean over seeds)",
            "",
            self.overview(),
            "",
        ]
        by_family: dict[str, list[str]] = {}
        for key in summary:
            by_family.setdefault(key.split("/")[0], []).append(key)
        for family, keys in by_family.items():
            lines += [f"## {family}", "", _ALL_FAMILIES[family].description, ""]
            lines += ["| variation | method | interp. joint | interp. task | interp. task "
                      "(plane) | modulated joint | modulated task |",
                      "| --- | --- | --- | --- | --- | --- | --- |"]
            for key in keys:
                cell = summary[key]
                variation = key.split("/")[1]
                for method, cols in cell["methods"].items():
                    entries = []
                    for column, space in (("interpolated", "joint"), ("interpolated", "task"),
                                          ("interpolated", "task_plane"),
                                          ("modulated", "joint"), ("modulated", "task")):
                        s = cols[column].get(space)
                        text = "n/a" if s is None else _fmt(s)
                        if column == "interpolated" and space != "task_plane" and (
                                cell["winner"].get(space) == method):
                            text = f"**{text}**"
                        entries.append(text)
                    lines.append(f"| {variation} | {METHOD_LABELS[method]} | "
                                 + " | ".join(entries) + " |")
            lines.append("")
            extra = _extra_lines(summary, keys)
            if extra:
                lines += extra + [""]
        failed = [r for r in self.records if r.get("failed")]
        if failed:
            lines += [f"## Failed runs ({len(failed)}; left out of the means)", "",
                      "| cell | seed | method | error |", "| --- | --- | --- | --- |"]
            lines += [f"| {r['family']}/{r['variation']} | {r['seed']} | {r['method']} | "
                      f"{r['failed']} |" for r in failed]
            lines.append("")
        lines += ["## Winners (lowest mean interpolated nMSE)", "",
                  "| cell | joint | task |", "| --- | --- | --- |"]
        for key, cell in summary.items():
            lines.append(f"| {key} | {cell['winner']['joint']} | {cell['winner']['task']} |")
        lines.append("")
        for candidate in self._candidates():
            checks = self.targets(candidate)
            passed = sum(c["passed"] for c in checks)
            lines += [f"## Targets (issue 12) for `{candidate}`: {passed} of {len(checks)} "
                      "pass", "", "| target | value | mark |", "| --- | --- | --- |"]
            lines += [f"| {c['target']} | {c['value']} | {'pass' if c['passed'] else 'MISS'} |"
                      for c in checks]
            lines.append("")
        return "\n".join(lines)

    def plot(self, directory: str | Path, plot_format: str = "png") -> list[Path]:
        """One figure per family (``generalisation_<family>.<plot_format>``): interpolated
        joint and task nMSE per variation and method (mean, 95 % interval), log scale."""
        # Built without pyplot (as motionlatent.plotting): the user's backend is left alone.
        from matplotlib.figure import Figure

        summary = self.summary()
        paths = []
        families = sorted({k.split("/")[0] for k in summary}, key=list(_ALL_FAMILIES).index)
        methods = self.settings["methods"]
        for family in families:
            keys = [k for k in summary if k.startswith(family + "/")]
            fig = Figure(figsize=(12, 4.2))
            axes = fig.subplots(1, 2)
            for ax, space in zip(axes, ("joint", "task")):
                for k, method in enumerate(methods):
                    xs, ys, lo, hi = [], [], [], []
                    for i, key in enumerate(keys):
                        s = summary[key]["methods"][method]["interpolated"].get(space)
                        if s is None:
                            continue
                        half = 0.0 if math.isnan(s["ci95"]) else s["ci95"]
                        xs.append(i + (k - (len(methods) - 1) / 2) * 0.09)
                        ys.append(s["mean"])
                        lo.append(s["mean"] - max(s["mean"] - half, s["mean"] * 1e-2))
                        hi.append(half)
                    ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", ms=4, capsize=2,
                                label=METHOD_LABELS[method])
                ax.set_yscale("log")
                ax.set_xticks(range(len(keys)), [k.split("/")[1] for k in keys], rotation=20)
                ax.set_xlabel("variation")
                ax.set_ylabel(f"held-out {space} nMSE (1e-3, log scale)")
                ax.set_title(f"{family}: {space} space")
                ax.grid(True, which="both", alpha=0.3)
            axes[1].legend(fontsize=7, loc="best")
            fig.suptitle(f"{family}: mean and 95 % interval over seeds")
            fig.tight_layout()
            paths.append(save_figure(
                fig, Path(directory) / f"generalisation_{family}.{plot_format}", dpi=110))
        return paths

    def metrics(self) -> dict[str, Any]:
        """What was run, the units, the summary and every candidate's targets (the JSON
        report without the per-seed records; the Hydra app's ``metrics.json``)."""
        return {"settings": self.settings, "units": "1e-3 (nMSE)",
                "nmse_normaliser": NMSE_NORMALISER, "summary": self.summary(),
                "targets": {c: self.targets(c) for c in self._candidates()}}

    def save(self, directory: str | Path, plot_format: str = "png", plots: bool = True
             ) -> list[Path]:
        """Write ``generalisation.json`` (:meth:`metrics` and the records),
        ``generalisation.md`` and (``plots``) one figure per family into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        paths = [write_json(directory / "generalisation.json",
                            {**self.metrics(), "records": self.records}),
                 write_text(directory / "generalisation.md", self.markdown() + "\n")]
        return paths + (self.plot(directory, plot_format) if plots else [])


def load_report(*paths: str | Path) -> GeneralisationReport:
    """A report from one or more ``generalisation.json`` files (runs split over processes
    are merged: records joined, settings' families/variations/seeds/methods united). A
    record of a (family, variation, seed, method) that an earlier file already has replaces
    it (in its place): a rerun of some cells, e.g. of one method after a change, updates a
    finished run."""
    import json

    records: dict[tuple[str, str, int, str], dict[str, Any]] = {}
    settings: dict[str, Any] | None = None
    for path in paths:
        data = json.loads(Path(path).read_text())
        for r in data["records"]:
            records[(r["family"], r["variation"], r["seed"], r["method"])] = r
        if settings is None:
            settings = dict(data["settings"])
        else:
            for key in ("families", "variations", "seeds", "methods"):
                settings[key] = list(dict.fromkeys(settings[key] + data["settings"][key]))
    if settings is None:
        raise ValueError("load_report needs at least one generalisation.json")
    return GeneralisationReport(list(records.values()), settings)


def _seed_range(report: GeneralisationReport) -> str:
    seeds = sorted(report.settings["seeds"])
    contiguous = seeds == list(range(seeds[0], seeds[-1] + 1))
    return f"{seeds[0]}-{seeds[-1]}" if contiguous else ", ".join(map(str, seeds))


def _best_baseline(cell: dict[str, Any], space: str) -> tuple[str, float] | None:
    """``(name, mean)`` of the baseline with the lowest mean interpolated nMSE in ``space``
    of one summary cell (the first on ties), or ``None`` where no baseline ran."""
    base = {b: cell["methods"][b]["interpolated"][space]["mean"] for b in BASELINES
            if b in cell["methods"] and space in cell["methods"][b]["interpolated"]}
    if not base:
        return None
    best = min(base, key=base.get)
    return best, base[best]


def _won(cell: dict[str, Any], candidate: str, space: str) -> tuple[float, str, float] | None:
    """``(candidate's mean, best baseline, its mean)`` of one cell's interpolated nMSE in
    ``space``, or ``None`` where either is missing."""
    mine = cell["methods"].get(candidate, {}).get("interpolated", {}).get(space)
    best = _best_baseline(cell, space)
    if mine is None or best is None:
        return None
    return mine["mean"], *best


def compare_reports(reference: GeneralisationReport, other: GeneralisationReport,
                    candidate: str = "default") -> str:
    """Markdown: does ``other`` (e.g. held-out seeds) bear out ``reference``'s conclusions
    for ``candidate``? Targets passed, cells won per space (the candidate's mean
    interpolated nMSE at or below the best baseline's), per family the mean over its cells
    of the candidate's and of the best baseline's mean nMSE, each cell's win/loss in both,
    and every target whose pass/miss mark differs. Only cells both reports ran count.

    Raises:
        ValueError: if either report lacks ``candidate`` or the two share no cell.
    """
    for name, report in (("reference", reference), ("other", other)):
        if candidate not in report.settings["methods"]:
            raise ValueError(f"the {name} report has no {candidate!r} records "
                             f"(methods {report.settings['methods']})")
    ref_summary, other_summary = reference.summary(), other.summary()
    keys = [k for k in ref_summary if k in other_summary]
    if not keys:
        raise ValueError("the two reports share no family/variation cell")
    ref_seeds, other_seeds = _seed_range(reference), _seed_range(other)
    head = f"seeds {ref_seeds} | seeds {other_seeds}"
    summaries = (ref_summary, other_summary)
    targets = [{t["target"]: t for t in r.targets(candidate) if t["target"].split(":")[0] in keys}
               for r in (reference, other)]
    lines = [f"## `{candidate}` on seeds {other_seeds} against seeds {ref_seeds}", "",
             f"| | {head} |", "| --- | --- | --- |",
             "| targets passed | " + " | ".join(
                 f"{sum(t['passed'] for t in ts.values())} of {len(ts)}" for ts in targets)
             + " |"]
    lines.append("| failed runs (a method's IK failing; left out of the means) | " + " | ".join(
        str(sum(1 for r in report.records if r.get("failed")
                and f"{r['family']}/{r['variation']}" in keys))
        for report in (reference, other)) + " |")
    for space in ("joint", "task"):
        counts = []
        for summary in summaries:
            won = [_won(summary[k], candidate, space) for k in keys]
            won = [w for w in won if w is not None]
            counts.append(f"{sum(w[0] <= w[2] for w in won)} of {len(won)}")
        lines.append(f"| cells won, {space} (mean <= best baseline's) | " + " | ".join(counts)
                     + " |")
    lines += ["", f"Per family: mean over its cells of `{candidate}`'s and of the best "
              "baseline's mean interpolated nMSE (1e-3; the best baseline per cell), "
              "joint / task.", "",
              f"| family | {candidate}, seeds {ref_seeds} | best baseline, seeds {ref_seeds} "
              f"| {candidate}, seeds {other_seeds} | best baseline, seeds {other_seeds} |",
              "| --- | --- | --- | --- | --- |"]
    for family in dict.fromkeys(k.split("/")[0] for k in keys):
        row = []
        for summary in summaries:
            per = {space: [_won(summary[k], candidate, space) for k in keys
                           if k.split("/")[0] == family] for space in ("joint", "task")}
            mine = " / ".join(f"{np.mean([w[0] for w in per[s] if w]):.3g}" for s in per)
            best = " / ".join(f"{np.mean([w[2] for w in per[s] if w]):.3g}" for s in per)
            row += [mine, best]
        lines.append(f"| {family} | " + " | ".join(row) + " |")
    lines += ["", f"Per cell: `{candidate}`'s mean vs the best baseline's (joint / task; "
              "**won** where at or below it).", "",
              f"| cell | {head} |", "| --- | --- | --- |"]
    for key in keys:
        row = []
        for summary in summaries:
            parts = []
            for space in ("joint", "task"):
                w = _won(summary[key], candidate, space)
                parts.append("n/a" if w is None else
                             (f"**won** {w[0]:.3g} vs {w[1]} {w[2]:.3g}" if w[0] <= w[2]
                              else f"lost {w[0]:.3g} vs {w[1]} {w[2]:.3g}"))
            row.append(" / ".join(parts))
        lines.append(f"| {key} | " + " | ".join(row) + " |")
    flips = [name for name in targets[0] if name in targets[1]
             and targets[0][name]["passed"] != targets[1][name]["passed"]]
    lines += ["", f"Targets whose mark differs: {len(flips)}.", ""]
    if flips:
        lines += [f"| target | {head} |", "| --- | --- | --- |"]
        for name in flips:
            lines.append(f"| {name} | " + " | ".join(
                f"{ts[name]['value']} ({'pass' if ts[name]['passed'] else 'MISS'})"
                for ts in targets) + " |")
        lines.append("")
    return "\n".join(lines)


def _spaces_of(records: list[dict[str, Any]], family: str, variation: str, column: str
               ) -> list[str]:
    spaces: dict[str, None] = {}
    for r in records:
        if (r["family"], r["variation"]) == (family, variation) and r[column]:
            spaces.update(dict.fromkeys(r[column]))
    return list(spaces)


def _fmt(s: dict[str, float]) -> str:
    ci = "" if math.isnan(s["ci95"]) else f" [{s['ci95']:.2g}]"
    return f"{s['mean']:.3g} +- {s['std']:.2g}{ci}"


def _extra_lines(summary: dict[str, Any], keys: list[str]) -> list[str]:
    """Noise cells against the clean movement; velocity cells: registered nMSE and floors."""
    lines = []
    for key in keys:
        cell = summary[key]
        extra = {}
        for method, cols in cell["methods"].items():
            for space in ("joint_clean", "task_clean", "joint_registered", "task_registered"):
                if space in cols["interpolated"]:
                    extra.setdefault(space, {})[method] = cols["interpolated"][space]
        if not extra and "floor" not in cell:
            continue
        lines += [f"{key}, interpolated, further scores:", "",
                  "| score | " + " | ".join(cell["methods"]) + " |",
                  "| --- |" + " --- |" * len(cell["methods"])]
        for space, per in extra.items():
            label = space.replace("_clean", " vs clean").replace("_registered", " registered")
            lines.append(f"| {label} | " + " | ".join(
                _fmt(per[m]) if m in per else "n/a" for m in cell["methods"]) + " |")
        for timing, spaces in cell.get("floor", {}).items():
            lines.append(f"| timing floor ({timing.replace('_', ' ')}): joint / task | "
                         + f"{_fmt(spaces['joint'])} / {_fmt(spaces['task'])} |"
                         + " |" * (len(cell["methods"]) - 1))
        lines.append("")
    return lines


#: Seeds the library default and the other candidates were chosen on (in-sample); others,
#: e.g. ``--seed-offset 10``, are held out.
_CHOSEN_ON = range(10)

QUICK = dict(families=("parallel_vertical", "figure8"), variations=("clean", "off_midway"),
             seeds=(0, 1))


def run_generalisation(
    families: Iterable[str] = tuple(FAMILIES),
    variations: Iterable[str] = tuple(VARIATIONS),
    seeds: Iterable[int] = range(10),
    methods: Sequence[str] = METHODS,
    *,
    robot: Robot | None = None,
    ik_options: dict[str, Any] | None = None,
    max_steps: int = 30,
    threads: int | None = 1,
    out_dir: str | Path | None = None,
    plot_format: str = "png",
) -> GeneralisationReport:
    """Run every (family, variation) cell that applies, for every seed and method.

    Args:
        families, variations: keys of :data:`FAMILIES` (or :data:`EXTRA_FAMILIES`) and
            :data:`VARIATIONS`.
        seeds: data-set seeds (placement jitter, noise, drawn profiles and durations).
        methods: keys of :data:`METHODS`.
        robot: default ``Robot.load("puma560")``.
        ik_options: keyword arguments of ``Robot.ik``; default the robot's default
            end-effector rotation held fixed (``{"orientation": robot.default_rotation}``).
        max_steps: L-BFGS trainer steps per GPLVM fit (bounded for the benchmark's budget).
        threads: torch and BLAS threads (``motionlatent.threads``; one avoids the BLAS
            pool's oversubscription stalls: 4x faster fits on a loaded 2-core machine);
            ``None`` leaves the current setting (the Hydra app's ``threads`` key set it).
        out_dir: when given, the report so far is saved there after every cell (a long run
            that is stopped keeps its finished cells) and at the end.
        plot_format: file format of the figures (png, pdf, svg).

    Returns:
        The :class:`GeneralisationReport`.
    """
    families, variations, seeds = list(families), list(variations), list(seeds)
    for name in families:
        if name not in _ALL_FAMILIES:
            raise ValueError(f"unknown family {name!r}; choose from {list(_ALL_FAMILIES)}")
    for name in variations:
        if name not in VARIATIONS:
            raise ValueError(f"unknown variation {name!r}; choose from {list(VARIATIONS)}")
    for name in methods:
        if name not in METHODS:
            raise ValueError(f"unknown method {name!r}; choose from {list(METHODS)}")
    if threads is not None:
        set_num_threads(threads)
    robot = Robot.load("puma560") if robot is None else robot
    ik_options = ({"orientation": robot.default_rotation} if ik_options is None
                  else dict(ik_options))
    report = GeneralisationReport([], {"families": families, "variations": variations,
                                       "seeds": seeds, "methods": list(methods),
                                       "max_steps": max_steps, "robot": robot.name})
    cells = [(f, v) for f in families for v in variations
             if VARIATIONS[v].applies_to(_ALL_FAMILIES[f])]
    started = time.perf_counter()
    ik_cache: dict[bytes, list[torch.Tensor]] = {}  # a few MB for the full grid
    for k, (family, variation) in enumerate(cells):
        for seed in seeds:
            case = make_case(family, variation, seed, robot, ik_options, ik_cache)
            report.records += evaluate_case(case, robot, methods, ik_options=ik_options,
                                            max_steps=max_steps)
        log.info("cell %d/%d %s/%s done (%d seeds, %.0f s so far)", k + 1, len(cells), family,
                 variation, len(seeds), time.perf_counter() - started)
        if out_dir is not None:
            write_json(Path(out_dir) / "generalisation.json",
                       {"settings": report.settings, "records": report.records})
    if out_dir is not None:
        report.save(out_dir, plot_format)
    return report


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry ``motionlatent-generalisation``: run the benchmark, write the report."""
    parser = argparse.ArgumentParser(prog="motionlatent-generalisation",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="output folder (JSON, Markdown, PNGs)")
    parser.add_argument("--merge", nargs="+", metavar="JSON",
                        help="merge finished runs' generalisation.json files into --out "
                             "instead of running")
    parser.add_argument("--compare", metavar="JSON",
                        help="also write comparison.md: this run's (or the merged) report "
                             "against a reference generalisation.json (e.g. held-out seeds "
                             "against the in-sample run; compare_reports), then the report")
    parser.add_argument("--quick", action="store_true",
                        help="2 seeds, parallel_vertical and figure8, clean and off_midway")
    parser.add_argument("--families", nargs="+", choices=list(_ALL_FAMILIES))
    parser.add_argument("--variations", nargs="+", choices=list(VARIATIONS))
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(METHODS))
    parser.add_argument("--seeds", type=int, default=10,
                        help="number of seeds (default 10): OFFSET .. OFFSET+N-1")
    parser.add_argument("--seed-offset", type=int, default=0,
                        help="first seed (default 0, the in-sample seeds the defaults were "
                             "chosen on; e.g. 10 for held-out seeds 10..19)")
    parser.add_argument("--max-steps", type=int, default=30, help="L-BFGS steps per fit")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.merge:
        report = load_report(*args.merge)
        report.save(args.out)
        log.info("merged report in %s\n%s", args.out, report.markdown())
        _write_comparison(args.compare, report, args.out)
        return
    if args.seeds < 1 or args.seed_offset < 0:
        parser.error(f"--seeds must be >= 1 and --seed-offset >= 0, got {args.seeds} and "
                     f"{args.seed_offset}")
    seeds = tuple(range(args.seed_offset, args.seed_offset + args.seeds))
    chosen = (dict(QUICK, seeds=tuple(s + args.seed_offset for s in QUICK["seeds"]))
              if args.quick else {"seeds": seeds})
    if args.families:
        chosen["families"] = tuple(args.families)
    if args.variations:
        chosen["variations"] = tuple(args.variations)
    report = run_generalisation(**chosen, methods=args.methods, max_steps=args.max_steps,
                                threads=args.threads, out_dir=args.out)
    log.info("report in %s\n%s", args.out, report.markdown())
    _write_comparison(args.compare, report, args.out)


def _write_comparison(reference: str | None, report: GeneralisationReport,
                      out: str | Path) -> None:
    """``--compare``: ``comparison.md`` in ``out``, the comparison then the full report."""
    if reference is None:
        return
    text = compare_reports(load_report(reference), report)
    head = (f"# Generalisation benchmark against a reference run ({Path(reference).name})\n\n"
            "Protocol and provenance: scripts/benchmarks/NOTES.md. The full report of this "
            "run follows the comparison.\n\n")
    path = write_text(Path(out) / "comparison.md",
                      head + text + "\n\n" + report.markdown() + "\n")
    log.info("comparison in %s\n%s", path, text)
