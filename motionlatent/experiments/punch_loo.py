"""Punches, leave-one-out: every detected punch of a take synthesised from the others.

For each punch ``h`` of a take (all that :class:`~motionlatent.data.PunchDetector` finds,
ordered by peak hand height in the task space), the others train a latent space and ``h`` is synthesised at
its own *target*: its start and goal poses (the rest before and after, joint space) and its
peak hand height. The synthesis is scored against the capture by nMSE in joint space (the
punch representation ``Y``, root position relative to the punch's first frame) and task
space (the punching hand's path relative to the root's start); normalisers over all
punches of the take. Methods (:data:`LOO_METHODS`):

==================  ========================================================================
``phase_height``    the default (:mod:`motionlatent.experiments.punch_policy`): a GPLVM whose
                    latents are each frame's (registered phase, scaled peak hand height), fitted
                    to all training punches; the height axis' scale chosen by leave-one-punch-out
                    among the training punches; the punch decoded along its height's line, the
                    latent height solved through the decoder for the asked peak hand height
``paper``           the paper's method (named reference): GPLVM; discrete CP (``s = 1``, as ``run_punch``) fitted on the training
                    punch nearest in height, start and goal averaged in latent space from
                    the two punches bracketing the asked height (weights by height)
``conditioned``     GPLVM; the CP fitted to the time-normalised latent blend of the two
                    bracketing punches, start/goal the projections of the asked poses, and the
                    blend weight solved through the decoder so that the peak hand height is
                    the asked one (bisection on the weight)
``blend``           baseline: the time-normalised joint-space blend of the two bracketing
                    punches, weights by height (extrapolating beyond the lowest/highest)
==================  ========================================================================

Punches at *new* heights (midway between neighbouring captured ones; no ground truth) are
generated from all punches and checked for plausibility (:func:`plausibility`): extension at
the peak >= 95 % of the captured mean, peak hand height within 2 cm of the asked one, bone
lengths kept, peak hand speed within the captured range, no frame repeating the previous.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from motionlatent import threads
from motionlatent.data.punches import MatrixRotations, PunchSet, load_punches
from motionlatent.dmp import DiscreteDMP
from motionlatent.evaluation.baselines import blend
from motionlatent.evaluation.errors import NMSE_UNITS, nmse, nmse_normaliser
from motionlatent.experiments.punch import align_turns
from motionlatent.experiments.punch_policy import (
    PhaseHeightSpace,
    cross_validated_scale,
    full_extension_time,
)
from motionlatent.gplvm import GPLVM
from motionlatent.pipeline import decode
from motionlatent.training import fit_latent_space

__all__ = ["DEFAULT_METHOD", "LOO_METHODS", "PunchLOOResult", "load_all_punches",
           "plausibility", "run_punch_loo"]

log = logging.getLogger(__name__)

LOO_METHODS = ("phase_height", "paper", "conditioned", "blend")
#: The method the punch experiment recommends (it beats the blend baseline; see the results).
DEFAULT_METHOD = "phase_height"
LOO_LABELS = {
    "phase_height": "GPLVM on (registered phase, height) latents of all punches, height "
                    "solved through the decoder (default)",
    "paper": "GPLVM+CP on the nearest punch, latent averaging (paper)",
    "conditioned": "GPLVM, neighbour-conditioned CP, height solved through the decoder",
    "blend": "time-normalised blend of the bracketing punches (baseline)",
}


def load_all_punches(path: str | os.PathLike, hand: str = "right", **options: Any) -> PunchSet:
    """Every punch the detector finds in a take (not only the three most different)."""
    first = load_punches(path, hand=hand, select=1, **options)
    return load_punches(path, hand=hand, frame_ranges=[p.frame_range for p in first.detected],
                        **{k: v for k, v in options.items() if k != "detector"})


@dataclass
class _Take:
    """A take's punches in (task) height order, turn-aligned and root-relative, with task
    paths.

    A take's punches are thrown at different places in the room: each punch's root
    position channels are taken relative to its first frame (``Y``), so that a latent
    space and a blend model the punch, not where it happened. The task space is the
    punching hand's position relative to the root's position at the punch's start
    (:meth:`hand`), metres; ``heights`` are peak hand heights in it (above the root's start
    height).
    """

    punches: PunchSet
    Y: list[torch.Tensor]
    x: list[torch.Tensor]
    heights: np.ndarray
    up: torch.Tensor
    position_dims: list[int]

    @classmethod
    def from_punches(cls, punches: PunchSet) -> _Take:
        rotation_dims = np.flatnonzero(punches.skeleton.bvh.rotation_mask[punches.channels])
        position_dims = [k for k, c in enumerate(punches.channels)
                         if punches.skeleton.bvh.position_mask[c]]
        up = torch.as_tensor(punches.features.up)

        def relative(Y_list: list[torch.Tensor]) -> list[torch.Tensor]:
            out = []
            for Y_m in Y_list:
                Y_m = Y_m.clone()
                Y_m[:, position_dims] -= Y_m[0, position_dims].clone()
                out.append(Y_m)
            return out

        # Ordered by the task's height (above the root's start), not the detector's world
        # height: on the Bandai take the two differ in the order of the two highest punches
        # (a new height "between neighbours" would otherwise straddle a captured one).
        # Whole turns do not change the heights, so they are aligned after ordering.
        unordered = cls(punches, relative(punches.Y_list), [], np.zeros(0), up, position_dims)
        order = np.argsort([unordered.peak_height(Y_m) for Y_m in unordered.Y], kind="stable")
        Y, _ = align_turns([punches.Y_list[i] for i in order], rotation_dims)
        take = cls(punches, relative(Y), [], np.zeros(0), up, position_dims)
        take.x = [take.hand(Y_m) for Y_m in take.Y]
        take.heights = np.array([take.peak_height(Y_m) for Y_m in take.Y])
        return take

    def hand(self, Y: torch.Tensor) -> torch.Tensor:
        """``(T, 3)`` hand path (m) of a root-relative movement ``Y``."""
        return self.punches.hand_positions(Y)

    def peak_height(self, Y: torch.Tensor) -> float:
        """Hand height (m) at full extension (largest reach) of a movement ``Y``."""
        return float(self.hand_path_at_peak(Y)[1])

    @property
    def peak_frames(self) -> list[float]:
        """Per punch the time (frames, fractional) of full extension, the ``phase_height``
        registration's landmark: :func:`~motionlatent.experiments.punch_policy.
        full_extension_time` of its reach (the heights and checks use the frame of the
        largest reach, :meth:`hand_path_at_peak`)."""
        return [full_extension_time(self.reach(Y_m)) for Y_m in self.Y]

    def reach(self, Y: torch.Tensor) -> torch.Tensor:
        """``(T,)`` hand-to-shoulder distance over the arm's length of a movement ``Y``."""
        return self._reach(self.punches.joint_positions(Y))

    def _reach(self, positions: torch.Tensor) -> torch.Tensor:
        arm = self.punches.arm
        length = arm.length * self.punches.skeleton.units_to_metres
        return (positions[:, arm.hand] - positions[:, arm.shoulder]).norm(dim=-1) / length

    def hand_path_at_peak(self, Y: torch.Tensor) -> tuple[int, float, float]:
        """``(peak frame, hand height, reach)`` of ``Y`` at its largest reach (over the
        arm's length)."""
        positions = self.punches.joint_positions(Y)
        reach = self._reach(positions)
        peak = int(reach.argmax())
        return (peak, float(positions[peak, self.punches.arm.hand] @ self.up),
                float(reach[peak]))


def _bracket(heights: np.ndarray, height: float, candidates: Sequence[int]
             ) -> tuple[int, int, float]:
    """The two candidates bracketing ``height`` (the nearest two when outside the range)
    and the weight of the second: ``height = (1 - w) h_a + w h_b``."""
    cands = sorted(candidates, key=lambda m: heights[m])
    below = [m for m in cands if heights[m] <= height]
    above = [m for m in cands if heights[m] > height]
    if below and above:
        a, b = below[-1], above[0]
    elif below:
        a, b = cands[-2], cands[-1]
    else:
        a, b = cands[0], cands[1]
    span = heights[b] - heights[a]
    # Punches of one height (a straight and a side-on one) are blended half and half.
    w = 0.5 if abs(span) < 1e-9 else (height - heights[a]) / span
    return a, b, float(w)


def _fit(Y: list[torch.Tensor], seed: int, max_steps: int) -> GPLVM:
    return fit_latent_space(torch.cat(Y), 2, sequence_lengths=[len(y) for y in Y],
                            scale_data=True, seed=seed, max_steps=max_steps)


def _phase_height_space(take: _Take, train: list[int], **options: Any) -> PhaseHeightSpace:
    """The ``phase_height`` model of the ``train`` punches, its height scale chosen by
    leave-one-punch-out among them (joint plus task nMSE, normalisers of ``train`` only:
    a held-out punch never informs the choice). The GPLVM regresses the joints' rotation
    matrices (:class:`~motionlatent.data.punches.MatrixRotations`), not their Euler angles,
    which wind through whole turns near gimbal lock in some punches and not in others."""
    options.setdefault("representation", MatrixRotations(take.punches))
    Y = [take.Y[m] for m in train]
    x = [take.x[m] for m in train]
    norm_joint, norm_task = nmse_normaliser(torch.cat(Y)), nmse_normaliser(torch.cat(x))

    def error(Y_new: torch.Tensor, j: int) -> float:
        return float(nmse(Y_new, Y[j], norm_joint) + nmse(take.hand(Y_new), x[j], norm_task))

    heights = [float(take.heights[m]) for m in train]
    peaks = [take.peak_frames[m] for m in train]
    scale, _ = cross_validated_scale(Y, heights, peaks, error, take.peak_height, **options)
    return PhaseHeightSpace(Y, heights, peaks, height_scale=scale, **options)


def _synthesise(method: str, take: _Take, model: GPLVM | PhaseHeightSpace | None,
                train: list[int], height: float, start: torch.Tensor, goal: torch.Tensor,
                num_steps: int, dt: float) -> torch.Tensor:
    """A punch ``(num_steps, D)`` at the asked start/goal poses and peak hand height.

    ``model``: the :class:`PhaseHeightSpace` of ``train`` for ``phase_height``, their GPLVM
    for ``paper`` and ``conditioned``, unused by ``blend``.
    """
    a, b, w = _bracket(take.heights, height, train)
    if method == "phase_height":
        return model.synthesise(height, num_steps, take.peak_height)
    if method == "blend":
        return blend([take.Y[a], take.Y[b]], [1 - w, w], num_steps)
    Z = dict(zip(train, model.Z.detach().split([len(take.Y[m]) for m in train])))
    if method == "paper":
        rep = min(train, key=lambda m: abs(take.heights[m] - height))
        policy = DiscreteDMP(scale_forcing=False).fit(Z[rep][None], dt=dt)
        z0 = (1 - w) * Z[a][0] + w * Z[b][0]
        g = (1 - w) * Z[a][-1] + w * Z[b][-1]
        tau = (num_steps - 1) / (len(Z[rep]) - 1)
        out = policy.modulate(z0=z0[None], g=g[None], tau=tau).rollout(num_steps=num_steps)
        return decode(model, out[0][0].detach()).detach()
    if method != "conditioned":
        raise ValueError(f"unknown method {method!r}; choose from {LOO_METHODS}")
    z_ends = model.project(torch.stack([start, goal])).detach()

    def generate(weight: float) -> torch.Tensor:
        demo = blend([Z[a], Z[b]], [1 - weight, weight], num_steps)
        policy = DiscreteDMP(scale_forcing=False).fit(demo[None], dt=dt)
        out = policy.modulate(z0=z_ends[:1], g=z_ends[1:]).rollout(num_steps=num_steps)
        return decode(model, out[0][0].detach()).detach()

    # Solve through the decoder: the peak hand height as a function of the blend weight,
    # bisected on a bracket around the linear guess (monotone near it in practice; the
    # best weight seen is kept if the bracket does not straddle the asked height).
    low, high = w - 0.5, w + 0.5
    best = (abs(take.peak_height(generate(w)) - height), w)
    f_low = take.peak_height(generate(low)) - height
    f_high = take.peak_height(generate(high)) - height
    best = min(best, (abs(f_low), low), (abs(f_high), high))
    if f_low * f_high < 0:
        for _ in range(12):
            mid = 0.5 * (low + high)
            f_mid = take.peak_height(generate(mid)) - height
            best = min(best, (abs(f_mid), mid))
            if (f_mid < 0) == (f_low < 0):
                low, f_low = mid, f_mid
            else:
                high = mid
    return generate(best[1])


def plausibility(take: _Take, Y: torch.Tensor, asked_height: float) -> dict[str, Any]:
    """The issue's checks of a generated punch ``Y (T, D)`` against the take's captures.

    Returns ``{check: {"value", "limit", "passed"}}`` for ``extension`` (reach at the peak
    over the captured mean), ``peak_height_error`` (m), ``bone_length_error`` (m, max over
    bones and frames), ``peak_hand_speed`` (m/s, within the captured min-max) and
    ``repeated_frames`` (frames equal to the previous one).
    """
    captured = [take.hand_path_at_peak(Y_m) for Y_m in take.Y]
    mean_reach = float(np.mean([c[2] for c in captured]))
    _, height, reach = take.hand_path_at_peak(Y)
    dt = take.punches.frame_time

    def peak_speed(path: torch.Tensor) -> float:
        return float((path[1:] - path[:-1]).norm(dim=-1).max() / dt)

    speeds = [peak_speed(x) for x in take.x]
    speed = peak_speed(take.hand(Y))
    positions = take.punches.joint_positions(Y)
    bvh = take.punches.skeleton.bvh
    rest = take.punches.joint_positions(take.Y[0][:1])[0]
    # A joint with position channels (the pelvis under a dummy root) is not a rigid bone.
    translated = set(bvh.channel_joint[bvh.position_mask].tolist())
    bone_error = 0.0
    for j, joint in enumerate(bvh.joints):
        if joint.parent >= 0 and j not in translated:
            length = (positions[:, j] - positions[:, joint.parent]).norm(dim=-1)
            at_rest = (rest[j] - rest[joint.parent]).norm()
            bone_error = max(bone_error, float((length - at_rest).abs().max()))
    repeated = int(((Y[1:] - Y[:-1]).abs().amax(dim=-1) <= 1e-12).sum())
    return {
        "extension": {"value": reach / mean_reach, "limit": ">= 0.95",
                      "passed": reach >= 0.95 * mean_reach},
        "peak_height_error": {"value": abs(height - asked_height), "limit": "<= 0.02 m",
                              "passed": abs(height - asked_height) <= 0.02},
        "bone_length_error": {"value": bone_error, "limit": "<= 1e-6 m",
                              "passed": bone_error <= 1e-6},
        # Three decimals: a speed a few mm/s outside the range must not print as its end.
        "peak_hand_speed": {"value": speed, "limit": f"[{min(speeds):.3f}, {max(speeds):.3f}]"
                            " m/s", "passed": min(speeds) <= speed <= max(speeds)},
        "repeated_frames": {"value": repeated, "limit": "0", "passed": repeated == 0},
    }


@dataclass
class PunchLOOResult:
    """Leave-one-out scores and plausibility checks of one take.

    Attributes:
        name: the take.
        heights: captured peak hand heights (m), ascending (the punches' order).
        scores: ``{method: [{"joint", "task"} per held-out punch]}`` (nMSE, 1e-3).
        new_heights: the heights asked for without ground truth.
        checks: ``{method: [plausibility(...) per new height]}``.
        generated: ``{method: [Y per new height]}``.
        height_scales: the ``phase_height`` height scale chosen per fold, then the one of
            the model of all punches (the new heights'); empty without that method.
    """

    name: str
    heights: list[float]
    scores: dict[str, list[dict[str, float]]]
    new_heights: list[float]
    checks: dict[str, list[dict[str, Any]]]
    generated: dict[str, list[torch.Tensor]]
    height_scales: list[float] = field(default_factory=list)

    def metrics(self) -> dict[str, Any]:
        """JSON-ready: per-punch scores, their means, the winner per space, the checks."""
        summary = {m: {s: float(np.mean([r[s] for r in rows])) for s in ("joint", "task")}
                   for m, rows in self.scores.items()}
        # Interior punches: the held-out height lies between two training punches' (the
        # lowest and highest held out ask every method to extrapolate).
        inner = [i for i in range(len(self.heights))
                 if min(self.heights) < self.heights[i] < max(self.heights)]
        interior = {m: {s: float(np.mean([rows[i][s] for i in inner])) for s in
                        ("joint", "task")} for m, rows in self.scores.items()} if inner else {}
        return {"take": self.name, "heights": self.heights, "units": "1e-3 (nMSE)",
                "per_punch": self.scores, "mean": summary, "mean_interior": interior,
                "winner": {s: min(summary, key=lambda m: summary[m][s]) for s in
                           ("joint", "task")},
                "new_heights": self.new_heights, "height_scales": self.height_scales,
                "checks": {m: [{k: {kk: (vv if not isinstance(vv, (np.floating, np.bool_))
                                         else vv.item()) for kk, vv in v.items()}
                                for k, v in c.items()} for c in rows]
                           for m, rows in self.checks.items()}}

    def markdown(self) -> str:
        """The leave-one-out table and the plausibility table with pass/miss marks."""
        m = self.metrics()
        methods = list(self.scores)
        lines = [f"### {self.name}: leave-one-out (nMSE 1e-3)", "",
                 "| held-out punch (peak hand height) | " + " | ".join(
                     f"{LOO_LABELS[k]} joint / task" for k in methods) + " |",
                 "| --- |" + " --- |" * len(methods)]
        for i, h in enumerate(self.heights):
            lines.append(f"| {i} ({h:.3f} m) | " + " | ".join(
                f"{self.scores[k][i]['joint']:.4g} / {self.scores[k][i]['task']:.4g}"
                for k in methods) + " |")
        lines.append("| **mean** | " + " | ".join(
            f"{m['mean'][k]['joint']:.4g} / {m['mean'][k]['task']:.4g}" for k in methods)
            + " |")
        if m["mean_interior"]:
            lines.append("| **mean, interior punches** | " + " | ".join(
                f"{m['mean_interior'][k]['joint']:.4g} / {m['mean_interior'][k]['task']:.4g}"
                for k in methods) + " |")
        lines.append("")
        for k in [k for k in methods if k != "blend"]:
            if "blend" in methods:
                for s in ("joint", "task"):
                    ok = m["mean"][k][s] < m["mean"]["blend"][s]
                    inner = m["mean_interior"]
                    ok_inner = bool(inner) and inner[k][s] < inner["blend"][s]
                    lines.append(f"- target: `{k}` beats the blend baseline in {s} space: "
                                 f"mean {'pass' if ok else 'MISS'}, interior punches "
                                 f"{'pass' if ok_inner else 'MISS'}")
        lines += ["", f"### {self.name}: punches at new heights (plausibility)", "",
                  "| method | asked height | extension (>= 0.95) | height error (<= 0.02 m) | "
                  "bone length error (m) | peak hand speed (m/s) | repeated frames |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for k, rows in self.checks.items():
            for h, c in zip(self.new_heights, rows):
                def cell(name: str, fmt: str) -> str:
                    mark = "pass" if c[name]["passed"] else "MISS"
                    return f"{format(c[name]['value'], fmt)} {mark}"
                lines.append(
                    f"| {LOO_LABELS[k]} | {h:.3f} | {cell('extension', '.3f')} | "
                    f"{cell('peak_height_error', '.3f')} | {cell('bone_length_error', '.1e')} | "
                    f"{cell('peak_hand_speed', '.3f')} ({c['peak_hand_speed']['limit']}) | "
                    f"{cell('repeated_frames', 'd')} |")
        lines.append("")
        for k, rows in self.checks.items():
            passed = sum(all(c["passed"] for c in row.values()) for row in rows)
            lines.append(f"- `{k}`: {passed} of {len(rows)} punches at new heights pass every "
                         "check")
        if self.height_scales:
            lines.append(f"- `phase_height` height scale per fold, then for the new heights: "
                         f"{', '.join(f'{c:g}' for c in self.height_scales)}")
        return "\n".join(lines)


def run_punch_loo(
    punches: PunchSet,
    methods: Sequence[str] = LOO_METHODS,
    *,
    name: str = "take",
    max_steps: int = 60,
    seed: int = 0,
    num_threads: int | None = 1,
    progress: Callable[[str], None] | None = None,
) -> PunchLOOResult:
    """Leave each punch out in turn, synthesise it, score it; then new heights.

    Args:
        punches: every punch of a take (:func:`load_all_punches`), at least three.
        methods: any of :data:`LOO_METHODS`.
        name: the take's name for reports.
        max_steps: trainer steps per GPLVM fit (``scale_data=True``, PCA init).
        seed: seeds every fit.
        num_threads: torch/BLAS threads during the run (``None``: unchanged).
        progress: called with a line per finished fold (default: the module logger).

    Raises:
        ValueError: fewer than three punches, or an unknown method.
    """
    if len(punches.punches) < 3:
        raise ValueError(f"leave-one-out needs >= 3 punches, the take has "
                         f"{len(punches.punches)}")
    for method in methods:
        if method not in LOO_METHODS:
            raise ValueError(f"unknown method {method!r}; choose from {LOO_METHODS}")
    report = progress or log.info
    take = _Take.from_punches(punches)
    dt = punches.frame_time
    norm_joint = nmse_normaliser(torch.cat(take.Y))
    norm_task = nmse_normaliser(torch.cat(take.x))
    scores: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    num = len(take.Y)
    height_scales: list[float] = []

    def models(train: list[int]) -> dict[str, Any]:
        """Per method its model of the ``train`` punches (fitted once, shared)."""
        out: dict[str, Any] = {"blend": None}
        if {"paper", "conditioned"} & set(methods):
            out["paper"] = out["conditioned"] = _fit([take.Y[m] for m in train], seed,
                                                     max_steps)
        if "phase_height" in methods:
            out["phase_height"] = _phase_height_space(take, train)
            height_scales.append(out["phase_height"].height_scale)
        return out

    with threads.num_threads(num_threads):
        for h in range(num):
            train = [m for m in range(num) if m != h]
            fitted = models(train)
            target = take.Y[h]
            for method in methods:
                Y_new = _synthesise(method, take, fitted[method], train,
                                    float(take.heights[h]), target[0], target[-1],
                                    len(target), dt)
                x_new = take.hand(Y_new)
                scores[method].append({
                    "joint": float(nmse(Y_new, target, norm_joint)) / NMSE_UNITS,
                    "task": float(nmse(x_new, take.x[h], norm_task)) / NMSE_UNITS})
            report(f"{name}: punch {h} ({take.heights[h]:.3f} m) held out: " + ", ".join(
                f"{m} {scores[m][-1]['joint']:.4g}/{scores[m][-1]['task']:.4g}"
                for m in methods))
        everything = list(range(num))
        fitted = models(everything)
        new_heights = [float(0.5 * (take.heights[i] + take.heights[i + 1]))
                       for i in range(num - 1)]
        checks: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
        generated: dict[str, list[torch.Tensor]] = {m: [] for m in methods}
        for height in new_heights:
            a, b, w = _bracket(take.heights, height, everything)
            steps = round((1 - w) * len(take.Y[a]) + w * len(take.Y[b]))
            start = (1 - w) * take.Y[a][0] + w * take.Y[b][0]
            goal = (1 - w) * take.Y[a][-1] + w * take.Y[b][-1]
            for method in methods:
                Y_new = _synthesise(method, take, fitted[method], everything, height, start,
                                    goal, steps, dt)
                generated[method].append(Y_new)
                checks[method].append(plausibility(take, Y_new, height))
    return PunchLOOResult(name=name, heights=[float(v) for v in take.heights], scores=scores,
                          new_heights=new_heights, checks=checks, generated=generated,
                          height_scales=height_scales)


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry ``motionlatent-punch-loo TAKE.bvh ... --out DIR``."""
    import argparse

    from motionlatent._io import write_json, write_text
    from motionlatent.data.captures import mocap_file

    parser = argparse.ArgumentParser(prog="motionlatent-punch-loo",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("takes", nargs="*", help="BVH files (default: the CMU excerpt and the "
                        "Bandai take, from $MOTIONLATENT_MOCAP_DIR or the shipped captures)")
    parser.add_argument("--out", required=True, help="output folder (JSON, Markdown)")
    parser.add_argument("--max-steps", type=int, default=60)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    takes = [Path(t) for t in args.takes]
    if not takes:
        for name in ("cmu_14_03_excerpt.bvh", "dataset-1_punch_normal_002.bvh"):
            try:
                takes.append(mocap_file(name))
            except FileNotFoundError as err:
                log.warning("skipping %s: %s", name, err)
    out, texts = {}, []
    for path in takes:
        if not path.is_file():
            raise FileNotFoundError(f"motion capture {path} not found (set "
                                    "MOTIONLATENT_MOCAP_DIR or pass the file)")
        stem = path.name.removesuffix(".gz").removesuffix(".bvh")
        result = run_punch_loo(load_all_punches(path), name=stem, max_steps=args.max_steps)
        out[stem] = result.metrics()
        texts.append(result.markdown())
    write_json(Path(args.out) / "punch_loo.json", out)
    write_text(Path(args.out) / "punch_loo.md", "\n\n".join(texts) + "\n")
    log.info("punch leave-one-out in %s\n%s", args.out, "\n\n".join(texts))
