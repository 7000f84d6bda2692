"""Punches from motion capture: detection, rest-to-rest cuts, selection by height, and the
joint-space representation ``Y`` of the paper's human-motion experiment.

A punch of the chosen hand is a stretch of frames in which the arm is nearly straight
(*reach*, shoulder-to-wrist distance over the arm's length, high), the hand is away from
the body's vertical axis (horizontally, in any direction: punches thrown straight, side-on
along the shoulder line, or rising all pass, an arm hanging at the side does not), not behind
the body (along its facing direction) and not low (its height relative to the pelvis above a
threshold), and the hand moved fast to get there. Its *peak* is the
frame of full extension; the punch is cut from the rest before the strike to the rest after
the retraction: speed minima around the strike and retraction speed peaks.

The representation keeps the channels that move during the selected punches: joint angles
in radians (unwrapped) and the root translation in metres; the paper had 60 + 3 = 63.

Notation: ``T_i`` frames of punch ``i``, ``D`` kept channels, ``C`` BVH channels, ``dof``
entries of the skeleton's joint vector ``q``. Frame ranges are half-open ``[start, end)``
frame indices of the take.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from motionlatent._io import unique_filenames
from motionlatent.data.bvh import BVH, euler_to_matrix, matrix_to_euler, read_bvh, write_bvh
from motionlatent.data.captures import MOCAP_DIR_ENV, mocap_dir, mocap_file  # re-exported
from motionlatent.data.skeleton import ArmJoints, Skeleton, arm_joints, find_hand
from motionlatent.kinematics import Robot

logger = logging.getLogger(__name__)

__all__ = ["Punch", "PunchDetector", "PunchSet", "load_punches", "select_punches",
           "punch_features", "PunchFeatures", "height_labels", "mocap_dir", "mocap_file",
           "align_turns", "MOCAP_DIR_ENV", "MatrixRotations"]

#: Fewest frames a take may have: hand speeds and accelerations are frame differences.
_MIN_TAKE_FRAMES = 3


def align_turns(
    Y_list: Sequence[torch.Tensor], rotation_dims: Sequence[int] | torch.Tensor
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Shift each movement's rotation channels by whole turns to lie near the first movement's.

    A take is unwrapped as a whole, so punches cut from different parts of it can sit whole
    turns apart in a channel (in the CMU excerpt ``RightArm`` Z and X wrap twice near gimbal
    lock between the high and the middle punch: -720 degrees). Forward kinematics does not
    see a whole turn; a GPLVM and the nMSE normaliser do. Each movement is shifted so that
    its first frame lies within half a turn of the first movement's first frame.

    Args:
        Y_list: movements ``(T_m, D)``, rotations in radians.
        rotation_dims: indices of the rotation channels in ``D``.

    Returns:
        The shifted movements and the turns subtracted, ``(M, D)`` integers (0 for
        non-rotation channels).
    """
    device = Y_list[0].device
    rotation = torch.zeros(Y_list[0].shape[-1], dtype=torch.bool, device=device)
    rotation[torch.as_tensor(rotation_dims, dtype=torch.long, device=device)] = True
    reference = Y_list[0][0]
    turns = torch.stack([
        torch.where(rotation, torch.round((Y[0] - reference) / (2 * math.pi)), 0.0)
        for Y in Y_list
    ])
    return [Y - 2 * math.pi * k.to(Y) for Y, k in zip(Y_list, turns)], turns.long()


class MatrixRotations:
    """A movement's joint rotations as rotation matrices: ``Y (T, D) <-> F (T, D')``.

    Each joint whose three rotation channels are all among ``Y``'s columns is coded by its
    rotation matrix (9 entries, :func:`~motionlatent.data.bvh.euler_to_matrix`), every
    other column (positions, joints with one or two moving channels) as it is. Euler
    angles near gimbal lock swing through whole turns while the pose barely moves (in the
    CMU excerpt the two high punches wind ``RightArm`` X and Z by a turn during the
    strike, the low ones do not), so a regression or average over movements in Euler
    angles gives arm poses none of them had; matrices have no such singularity and no
    whole turns. :meth:`decode` maps back to continuous Euler angles
    (:func:`~motionlatent.data.bvh.matrix_to_euler`), so FK of ``decode(encode(Y))`` is
    FK of ``Y``.

    Args:
        punches: the :class:`PunchSet` whose representation ``Y`` is coded.

    Attributes:
        passthrough: indices of ``Y``'s columns kept as they are (first in ``F``).
        joints: per coded joint ``(Y column indices in file channel order, order)``, e.g.
            ``([12, 13, 14], "ZYX")``; its 9 matrix entries follow in ``F`` (row major).
    """

    def __init__(self, punches: PunchSet):
        bvh = punches.skeleton.bvh
        column = {int(c): k for k, c in enumerate(punches.channels)}
        coded: set[int] = set()
        self.joints: list[tuple[list[int], str]] = []
        for j, joint in enumerate(bvh.joints):
            start = bvh.channel_slice(j).start
            rotations = [(start + k, name[0]) for k, name in enumerate(joint.channels)
                         if name.endswith("rotation")]
            if len(rotations) == 3 and all(c in column for c, _ in rotations):
                dims = [column[c] for c, _ in rotations]
                self.joints.append((dims, "".join(axis for _, axis in rotations)))
                coded.update(dims)
        self.dim = punches.dim
        self.passthrough = [k for k in range(punches.dim) if k not in coded]

    @property
    def coded_dim(self) -> int:
        """D', the number of columns of ``F``."""
        return len(self.passthrough) + 9 * len(self.joints)

    def encode(self, Y: torch.Tensor) -> torch.Tensor:
        """``F (T, D')`` float64 of a movement ``Y (T, D)``."""
        if Y.ndim != 2 or Y.shape[1] != self.dim:
            raise ValueError(f"Y must have shape (T, {self.dim}), got {tuple(Y.shape)}")
        values = Y.detach().cpu().to(torch.float64).numpy()
        parts = [values[:, self.passthrough]] + [
            euler_to_matrix(values[:, dims], order).reshape(len(values), 9)
            for dims, order in self.joints]
        return torch.as_tensor(np.concatenate(parts, axis=1))

    def decode(self, F: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        """``Y (T, D)`` float64 of ``F (T, D')``, the angles continuous over frames and the
        first frame's nearest ``reference (D,)`` (a pose in ``Y``: which of the two Euler
        decompositions and which whole turns to start from)."""
        if F.ndim != 2 or F.shape[1] != self.coded_dim:
            raise ValueError(f"F must have shape (T, {self.coded_dim}), got {tuple(F.shape)}")
        values = F.detach().cpu().to(torch.float64).numpy()
        reference = reference.detach().cpu().to(torch.float64).numpy()
        Y = np.empty((len(values), self.dim))
        Y[:, self.passthrough] = values[:, :len(self.passthrough)]
        if self.joints:
            dims = [d for d, _ in self.joints]
            matrices = values[:, len(self.passthrough):].reshape(len(values), -1, 3, 3)
            angles = matrix_to_euler(matrices, [o for _, o in self.joints], reference[dims])
            Y[:, np.concatenate(dims)] = angles.reshape(len(values), -1)
        return torch.as_tensor(Y)


@dataclass(frozen=True)
class PunchFeatures:
    """Per-frame quantities of one arm that the detector looks at.

    Attributes:
        reach: (T,) shoulder-to-wrist distance over the arm's length (1 = straight arm).
        speed: (T,) hand speed, m/s.
        forward: (T,) hand position ahead of the shoulders' midpoint along the body's
            horizontal facing direction, in arm lengths.
        height_over_pelvis: (T,) hand height minus pelvis height, in arm lengths.
        hand_height: (T,) hand height above the world origin along the up axis, metres.
        elbow_flexion: (T,) 0 for a straight arm, radians.
        hand: (T, 3) hand position, metres.
        up: (3,) the world's up axis (a signed unit axis).
        facing: (T, 3) the body's horizontal facing direction (unit vectors).
        away: (T,) horizontal distance of the hand from the shoulders' midpoint, in arm
            lengths (a hand hanging at the side: about half the shoulder width, ~0.35).
    """

    reach: np.ndarray
    speed: np.ndarray
    forward: np.ndarray
    height_over_pelvis: np.ndarray
    hand_height: np.ndarray
    elbow_flexion: np.ndarray
    hand: np.ndarray
    up: np.ndarray
    facing: np.ndarray
    away: np.ndarray | None = None


def _pelvis(bvh: BVH) -> int:
    """The joint that carries the body's translation: the first with moving position
    channels (``Hips`` under Bandai's dummy root), else the root."""
    moving = bvh.position_mask & ~bvh.constant_channels()
    return int(bvh.channel_joint[np.flatnonzero(moving)[0]]) if moving.any() else 0


def punch_features(skeleton: Skeleton, arm: ArmJoints, other_arm: ArmJoints,
                   positions: np.ndarray, frame_time: float, side: str = "right"
                   ) -> PunchFeatures:
    """Compute :class:`PunchFeatures` from joint positions.

    Args:
        skeleton: the skeleton the positions belong to.
        arm: the punching arm.
        other_arm: the other arm (for the body's left-right axis).
        positions: (T, J, 3) joint positions, metres (:meth:`Skeleton.joint_positions`).
        frame_time: seconds per frame.
        side: ``"right"`` or ``"left"``: which of the person's arms ``arm`` is.
    """
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    hand = positions[:, arm.hand]
    shoulder = positions[:, arm.shoulder]
    elbow = positions[:, arm.elbow]
    other_shoulder = positions[:, other_arm.shoulder]
    pelvis = positions[:, _pelvis(skeleton.bvh)]
    arm_length = arm.length * skeleton.units_to_metres
    middle = 0.5 * (shoulder + other_shoulder)

    # Up: the signed world axis closest to the mean pelvis -> shoulders direction; a person
    # boxing is upright on average even when crouching or leaning into a punch.
    torso = (middle - pelvis).mean(axis=0)
    axis = int(np.argmax(np.abs(torso)))
    up = np.zeros(3)
    up[axis] = np.sign(torso[axis])
    # Facing = up x (body's right), with the body's right from the shoulders (right-handed
    # world axes, as BVH uses).
    right_sign = 1.0 if side == "right" else -1.0
    right = right_sign * (shoulder - other_shoulder)
    right -= (right @ up)[:, None] * up
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    facing = np.cross(up, right)

    upper = shoulder - elbow
    lower = hand - elbow
    cos = np.einsum("ti,ti->t", upper, lower) / (
        np.linalg.norm(upper, axis=1) * np.linalg.norm(lower, axis=1))
    offset = hand - middle
    horizontal = offset - (offset @ up)[:, None] * up
    speed = (np.linalg.norm(np.gradient(hand, frame_time, axis=0), axis=1)
             if len(hand) > 1 else np.zeros(len(hand)))
    return PunchFeatures(
        reach=np.linalg.norm(hand - shoulder, axis=1) / arm_length,
        speed=speed,
        forward=np.einsum("ti,ti->t", hand - middle, facing) / arm_length,
        height_over_pelvis=((hand - pelvis) @ up) / arm_length,
        hand_height=hand @ up,
        elbow_flexion=np.pi - np.arccos(np.clip(cos, -1.0, 1.0)),
        hand=hand,
        up=up,
        facing=facing,
        away=np.linalg.norm(horizontal, axis=1) / arm_length,
    )


@dataclass(frozen=True)
class Punch:
    """One detected (or given) punch.

    Attributes:
        start: first frame (the rest before the strike).
        peak: frame of full extension.
        end: one past the last frame (the rest after the retraction).
        hand_height: hand height at the peak, metres along the up axis.
        reach: reach at the peak.
        peak_speed: the strike's top hand speed, m/s.
        style: (4,) descriptor: elbow flexion at the peak (rad) and the unit direction of
            the hand's travel from start to peak in the body frame (forward, up, right).
        label: height label once selected (``"low"``, ``"middle"``, ``"high"``), else ``""``.
    """

    start: int
    peak: int
    end: int
    hand_height: float
    reach: float
    peak_speed: float
    style: np.ndarray = field(repr=False)
    label: str = ""

    @property
    def frame_range(self) -> tuple[int, int]:
        """``(start, end)``, half open."""
        return (self.start, self.end)


@dataclass
class PunchDetector:
    """Finds punches of one hand in a take. Thresholds are in arm lengths where relative.

    The defaults leave margin on both sides of what the two real captures show: punches
    reach 0.87-1.0 with the hand 0.6-0.9 ahead of the shoulders and strike at 4-9 m/s; a
    guard has reach <= 0.65; a hand hanging at the side or winding up is 0.2-0.4 arm
    lengths below the pelvis. A punch thrown side-on (along the shoulder line) has the hand
    ~0 ahead but ~1.3 arm lengths away from the body's axis; an arm hanging at the side is
    ~0.35 away.

    Args:
        reach_min: a punch straightens the arm to at least this reach.
        forward_min: the hand is at least this far ahead of the shoulders' midpoint along
            the facing direction (negative: it may be a little behind; a side-on punch has
            ~0).
        away_min: the hand is at least this far from the body's vertical axis through the
            shoulders' midpoint, horizontally (any direction).
        height_min: the hand is at least this high relative to the pelvis (a hand hanging
            at the side is ~0.2-0.5 arm lengths below it).
        speed_min: the strike's top hand speed is at least this, m/s.
        rest_fraction: a rest is where the hand speed is below this fraction of the
            strike's top speed and has settled; without one in reach, the lowest speed in
            the search window is taken.
        rest_settle: the speed has settled when it falls by less than this fraction of the
            strike's top speed per second.
        max_phase: seconds searched before the peak (strike) and after it (retraction).
        plateau: frames whose reach is within this of a region's maximum form the
            extension plateau (a post-processed capture may hold the arm straight for
            several frames); the peak is its middle frame.
        min_gap: candidate runs closer than this many seconds are one punch, and a peak
            must be the largest reach within this many seconds.
        reach_hysteresis: reach noise ignored when following the extension back from the
            peak and the retraction after it.
    """

    reach_min: float = 0.75
    forward_min: float = -0.2
    away_min: float = 0.5
    height_min: float = -0.15
    speed_min: float = 1.0
    rest_fraction: float = 0.15
    rest_settle: float = 0.5
    max_phase: float = 1.0
    plateau: float = 0.01
    min_gap: float = 0.2
    reach_hysteresis: float = 0.03

    def __post_init__(self) -> None:
        for name in ("reach_min", "speed_min", "rest_fraction", "rest_settle", "max_phase",
                     "plateau", "min_gap", "reach_hysteresis"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"PunchDetector.{name} must be a finite number >= 0, got "
                                 f"{value}")
        for name in ("forward_min", "away_min", "height_min"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"PunchDetector.{name} must be finite")

    def candidates(self, features: PunchFeatures) -> np.ndarray:
        """(T,) bool: frames where the hand is extended away from the body, not behind it."""
        away = features.away if features.away is not None else np.full_like(features.reach,
                                                                             np.inf)
        return ((features.reach >= self.reach_min) & (features.forward >= self.forward_min)
                & (away >= self.away_min) & (features.height_over_pelvis >= self.height_min))

    def peaks(self, features: PunchFeatures, frame_time: float) -> list[int]:
        """Frames of full extension in front of the body: one per run of candidate frames
        (runs closer than ``min_gap`` merge), the middle of its reach plateau, kept when it
        is a maximum of reach within ``min_gap``."""
        mask = self.candidates(features)
        runs = []
        for value, group in itertools.groupby(enumerate(mask), key=lambda item: item[1]):
            frames = [t for t, _ in group]
            if value:
                runs.append([frames[0], frames[-1] + 1])
        gap = max(1, round(self.min_gap / frame_time))
        merged: list[list[int]] = []
        for run in runs:
            if merged and run[0] - merged[-1][1] < gap:
                merged[-1][1] = run[1]
            else:
                merged.append(run)
        peaks = []
        for start, end in merged:
            reach = features.reach[start:end]
            plateau = np.flatnonzero(reach >= reach.max() - self.plateau) + start
            peak = int(plateau[len(plateau) // 2])
            # Full extension is a maximum of reach, not the moment the hand leaves the
            # region in front of the body on its way to full reach elsewhere (dropping the
            # guard to hang the arm, raising it sideways).
            around = features.reach[max(0, peak - gap):peak + gap + 1].max()
            if features.reach[peak] < around - self.plateau:
                logger.debug("frames %d-%d: reach keeps growing outside the front region "
                             "(%.2f -> %.2f): not a punch", start, end,
                             features.reach[peak], around)
                continue
            peaks.append(peak)
        return peaks

    def rejections(self, features: PunchFeatures, frame_time: float) -> dict[str, int]:
        """Why the take's extensions are not punches: each maximum of reach (largest within
        ``min_gap``, the arm at least half straight) is a candidate, counted under the first
        criterion it fails (``reach_min``, ``forward_min``, ``away_min``, ``height_min``,
        ``speed_min``:
        the top hand speed within ``max_phase`` before it), or ``passed``."""
        reach = features.reach
        gap = max(1, round(self.min_gap / frame_time))
        window = max(1, round(self.max_phase / frame_time))
        counts = dict.fromkeys(("reach_min", "forward_min", "away_min", "height_min",
                                "speed_min", "passed"), 0)
        for t in range(len(reach)):
            around = reach[max(0, t - gap):t + gap + 1]
            if reach[t] < 0.5 or reach[t] < around.max() or (
                    t > 0 and reach[t - 1] == reach[t]):
                continue
            if reach[t] < self.reach_min:
                counts["reach_min"] += 1
            elif features.forward[t] < self.forward_min:
                counts["forward_min"] += 1
            elif features.away is not None and features.away[t] < self.away_min:
                counts["away_min"] += 1
            elif features.height_over_pelvis[t] < self.height_min:
                counts["height_min"] += 1
            elif features.speed[max(0, t - window):t + 1].max() < self.speed_min:
                counts["speed_min"] += 1
            else:
                counts["passed"] += 1
        return counts

    def detect(self, features: PunchFeatures, frame_time: float) -> list[Punch]:
        """All punches in the take, in time order.

        Around each peak (:meth:`peaks`), the extension and retraction are the stretches
        over which reach grows into and shrinks out of the peak (up to
        ``reach_hysteresis`` of noise); the strike and the retraction are their top hand
        speeds, and the punch runs from the rest before the strike to the rest after the
        retraction (:func:`_rest`). A punch whose strike is slower than ``speed_min`` is
        dropped. Each punch searches at most ``max_phase`` seconds, and only up to halfway
        to its neighbours' peaks.

        Args:
            features: :func:`punch_features` of the punching arm.
            frame_time: seconds per frame.
        """
        speed, reach = features.speed, features.reach
        num_frames = len(speed)
        peaks = self.peaks(features, frame_time)
        window = max(1, round(self.max_phase / frame_time))
        punches = []
        for k, peak in enumerate(peaks):
            lo = max(0, peak - window, (peaks[k - 1] + peak) // 2 if k > 0 else 0)
            hi = min(num_frames, peak + window + 1,
                     (peak + peaks[k + 1]) // 2 + 1 if k + 1 < len(peaks) else num_frames)
            extension = _valley(reach, peak, lo - 1, -1, self.reach_hysteresis)
            retraction = _valley(reach, peak, hi, 1, self.reach_hysteresis)
            strike = extension + int(np.argmax(speed[extension:peak + 1]))
            retract = peak + int(np.argmax(speed[peak:retraction + 1]))
            if speed[strike] < self.speed_min:
                logger.debug("peak at frame %d: strike too slow (%.2f m/s < %.2f)", peak,
                             speed[strike], self.speed_min)
                continue
            threshold = self.rest_fraction * speed[strike]
            settle = self.rest_settle * speed[strike] * frame_time
            start = _rest(speed, strike, lo - 1, -1, threshold, settle)
            end = _rest(speed, retract, hi, 1, threshold, settle) + 1
            punches.append(_describe(features, start, peak, end))
        logger.info("detected %d punches, peaks at frames %s", len(punches),
                    [p.peak for p in punches])
        return punches


def _valley(signal: np.ndarray, begin: int, stop: int, step: int, hysteresis: float) -> int:
    """Walk from ``begin`` towards ``stop`` (exclusive, direction ``step``); the frame of the
    smallest value seen before the signal climbs more than ``hysteresis`` above it."""
    best = begin
    for t in range(begin, stop, step):
        if signal[t] < signal[best]:
            best = t
        elif signal[t] > signal[best] + hysteresis:
            break
    return best


def _rest(speed: np.ndarray, top: int, stop: int, step: int, threshold: float, settle: float
          ) -> int:
    """Walk from the speed peak ``top`` towards ``stop`` (exclusive, direction ``step``) to
    the first frame below ``threshold`` after which the speed falls by less than ``settle``
    per frame (it has settled: a minimum, or the slow drift of a body moving at rest); else
    the lowest speed seen."""
    frames = list(range(top, stop, step))
    for k in range(1, len(frames)):
        t = frames[k]
        after = frames[k + 1] if k + 1 < len(frames) else None
        if speed[t] < threshold and (after is None or speed[after] >= speed[t] - settle):
            return t
    return frames[int(np.argmin(speed[frames]))] if frames else top


def _describe(features: PunchFeatures, start: int, peak: int, end: int, label: str = ""
              ) -> Punch:
    facing = features.facing[peak]
    right = np.cross(facing, features.up)
    travel = features.hand[peak] - features.hand[start]
    body = np.array([travel @ facing, travel @ features.up, travel @ right])
    norm = np.linalg.norm(body)
    style = np.concatenate([[features.elbow_flexion[peak]],
                            body / norm if norm > 0 else body])
    strike = features.speed[start:peak + 1].max()
    return Punch(start, peak, end, float(features.hand_height[peak]),
                 float(features.reach[peak]), float(strike), style, label)


def height_labels(num: int) -> list[str]:
    """Labels from lowest to highest: ``low, middle, high`` for three, ``low, high`` for
    two, ``height0, height1, ...`` otherwise."""
    names = {1: ["middle"], 2: ["low", "high"], 3: ["low", "middle", "high"]}
    return names.get(num, [f"height{i}" for i in range(num)])


def select_punches(punches: Sequence[Punch], num: int = 3, style_tolerance: float = 0.1
                   ) -> list[Punch]:
    """Pick ``num`` punches that differ most in hand height, labelled by height.

    The subset maximising the smallest height difference between two of its punches wins;
    among subsets within ``style_tolerance`` (a fraction) of the best such difference, the
    one whose punches are most alike in style (:attr:`Punch.style`, summed pairwise
    distances) is preferred. The choice is logged.

    Returns:
        The chosen punches ordered from lowest to highest, with :func:`height_labels`.

    Raises:
        ValueError: if fewer than ``num`` punches are given.
    """
    if num < 1:
        raise ValueError(f"num must be >= 1, got {num}")
    if not 0.0 <= style_tolerance <= 1.0:
        raise ValueError(f"style_tolerance must be in [0, 1], got {style_tolerance}")
    if len(punches) < num:
        raise ValueError(f"asked for {num} punches but only {len(punches)} were detected "
                         f"(peaks at {[p.peak for p in punches]}); loosen the PunchDetector "
                         "thresholds or give frame_ranges explicitly")

    def spread(subset: Sequence[Punch]) -> float:
        heights = sorted(p.hand_height for p in subset)
        return min(np.diff(heights)) if len(heights) > 1 else 0.0

    def style_spread(subset: Sequence[Punch]) -> float:
        return sum(float(np.linalg.norm(a.style - b.style))
                   for a, b in itertools.combinations(subset, 2))

    subsets = list(itertools.combinations(punches, num))
    best = max(spread(s) for s in subsets)
    close = [s for s in subsets if spread(s) >= (1.0 - style_tolerance) * best]
    chosen = sorted(min(close, key=style_spread), key=lambda p: p.hand_height)
    labels = height_labels(num)
    chosen = [replace(p, label=label) for p, label in zip(chosen, labels)]
    logger.info("selected %d of %d punches (smallest height difference %.3f m): %s", num,
                len(punches), spread(chosen),
                "; ".join(f"{p.label}: frames {p.start}-{p.end} (peak {p.peak}, hand at "
                          f"{p.hand_height:.3f} m)" for p in chosen))
    return chosen


def _parse_frame_ranges(frame_ranges: Mapping[str, Sequence[int]] | Sequence[Sequence[int]],
                        num_frames: int) -> tuple[list[tuple[int, int]], list[str] | None]:
    if isinstance(frame_ranges, Mapping):
        labels: list[str] | None = [str(k) for k in frame_ranges]
        # Labels name the exported files (captured_<label>.bvh): refuse, before any work,
        # labels that give no file name or that two punches would share.
        unique_filenames(labels, "punch label")
        ranges = list(frame_ranges.values())
    else:
        labels, ranges = None, list(frame_ranges)
    out = []
    for r in ranges:
        if len(r) != 2:
            raise ValueError(f"frame range {r!r} must be (start, end)")
        start, end = int(r[0]), int(r[1])
        if not 0 <= start < end <= num_frames:
            raise ValueError(f"frame range ({start}, {end}) must satisfy 0 <= start < end <= "
                             f"{num_frames} (frames in the take)")
        out.append((start, end))
    return out, labels


class PunchSet:
    """Selected punches of one take and their joint-space representation.

    Attributes:
        Y_list: per punch a (T_i, D) float64 tensor: the kept channels, rotations in
            radians, positions in metres.
        labels: per punch its height label.
        punches: the selected :class:`Punch` records (same order).
        detected: every punch the detector found (empty when frame ranges were given).
        channels: (D,) BVH motion columns kept in ``Y``.
        channel_names: (D,) their names, ``"<joint>.<channel>"``.
        arm_dims: indices into ``Y``'s columns of the punching arm's channels (for the
            staged eigenmap initialisation).
        skeleton: the take's :class:`Skeleton` (``.robot`` for FK/IK).
        hand: the punching hand's joint name.
        arm: the punching arm's joints (:class:`ArmJoints`).
        features: the whole take's :class:`PunchFeatures` (reach, speed, hand path...).
        frame_time: seconds per frame.
    """

    def __init__(self, skeleton: Skeleton, punches: Sequence[Punch], detected: Sequence[Punch],
                 hand: str, arm: ArmJoints, features: PunchFeatures,
                 constant_tol: float = 1e-8):
        bvh = skeleton.bvh
        self.skeleton = skeleton
        self.punches = list(punches)
        self.detected = list(detected)
        self.hand = hand
        self.arm = arm
        self.features = features
        self.frame_time = bvh.frame_time
        frames = np.concatenate([np.arange(p.start, p.end) for p in self.punches])
        moving = ~bvh.constant_channels(constant_tol, frames=frames)
        self.channels = np.flatnonzero(moving)
        self.channel_names = [bvh.channel_names[c] for c in self.channels]
        arm_set = set(arm.joints)
        self.arm_dims = [k for k, c in enumerate(self.channels)
                         if bvh.channel_joint[c] in arm_set]
        # Y's columns inside q; the other entries of q are constant over the punches and
        # are filled from the first punch's first frame.
        q_of_channel = {int(c): k for k, c in enumerate(skeleton.q_channels)}
        self._q_index = torch.as_tensor([q_of_channel[int(c)] for c in self.channels])
        q_all = skeleton.bvh_to_q(bvh)
        self._q_template = q_all[self.punches[0].start].clone()
        self.Y_list = [q_all[p.start:p.end][:, self._q_index].clone() for p in self.punches]
        logger.info("punch representation: %d of %d channels move (%d rotations, %d "
                    "positions; %d in the punching arm)", len(self.channels), bvh.num_channels,
                    int(bvh.rotation_mask[self.channels].sum()),
                    int(bvh.position_mask[self.channels].sum()), len(self.arm_dims))

    @property
    def labels(self) -> list[str]:
        """Height label per punch."""
        return [p.label for p in self.punches]

    @property
    def frame_ranges(self) -> list[tuple[int, int]]:
        """Half-open ``(start, end)`` frames per punch in the take."""
        return [p.frame_range for p in self.punches]

    @property
    def dim(self) -> int:
        """D, the number of kept channels."""
        return len(self.channels)

    @property
    def robot(self) -> Robot:
        """The skeleton as a Robot: the chain from the root to the punching hand."""
        return self.skeleton.robot

    def _check_Y(self, Y: torch.Tensor) -> torch.Tensor:
        if not isinstance(Y, torch.Tensor):
            Y = torch.as_tensor(np.asarray(Y, dtype=np.float64))
        if Y.shape[-1:] != (self.dim,):
            raise ValueError(f"Y must have shape (..., T, {self.dim}), got {tuple(Y.shape)}")
        if not torch.isfinite(Y).all():
            raise ValueError("Y has NaN or inf entries")
        return Y

    def to_skeleton_q(self, Y: torch.Tensor) -> torch.Tensor:
        """The skeleton's whole joint vector for a movement in the representation.

        Args:
            Y: (..., T, D) kept channels (radians, metres).

        Returns:
            (..., T, skeleton.dof) joint vector of :attr:`skeleton` (every joint; metres,
            radians), same dtype/device as Y; channels outside Y take their (constant)
            value during the punches.
        """
        Y = self._check_Y(Y)
        q = self._q_template.to(dtype=Y.dtype, device=Y.device).expand(*Y.shape[:-1], -1)
        index = self._q_index.to(Y.device).expand(*Y.shape[:-1], -1)
        return q.scatter(-1, index, Y)

    def to_q(self, Y: torch.Tensor) -> torch.Tensor:
        """The :attr:`robot`'s joint vector (root to punching hand) for a movement.

        Args:
            Y: (..., T, D) kept channels.

        Returns:
            (..., T, robot dof) in the Robot's joint order: ``robot.fk(to_q(Y))`` is the
            hand's path in metres.
        """
        return self.skeleton.robot_q(self.to_skeleton_q(Y))

    def joint_map(self) -> dict:
        """How a movement ``Y (T, D)`` becomes the skeleton's ``q``, as plain data: ``q`` is
        ``q_template`` with the entries ``q_index`` replaced by ``Y``'s columns. With
        :meth:`Skeleton.to_dict` it is what an exported latent space needs to reach the hand
        (``motionlatent.export.TaskSpace``)."""
        return {"q_index": self._q_index.tolist(), "q_template": self._q_template.tolist(),
                "channel_names": list(self.channel_names)}

    def to_bvh_motion(self, Y: torch.Tensor) -> np.ndarray:
        """(T, C) BVH motion (radians, file units) of a movement ``Y`` (T, D)."""
        return self.skeleton.q_to_bvh_motion(self.to_skeleton_q(Y))

    def to_bvh(self, Y: torch.Tensor, path: str | os.PathLike) -> Path:
        """Write a movement ``Y`` (T, D) as a BVH file with the take's hierarchy."""
        return write_bvh(self.skeleton.bvh.with_motion(self.to_bvh_motion(Y)), path)

    def joint_positions(self, Y: torch.Tensor) -> torch.Tensor:
        """(..., T, J, 3) world positions of all joints, metres."""
        return self.skeleton.joint_positions(self.to_skeleton_q(Y))

    def hand_positions(self, Y: torch.Tensor) -> torch.Tensor:
        """(..., T, 3) world position of the punching hand, metres (the task space)."""
        index = self.skeleton.bvh.joint_index(self.hand)
        return self.joint_positions(Y)[..., index, :]


def load_punches(path: str | os.PathLike | BVH, hand: str = "right", select: int = 3,
                 frame_ranges: Mapping[str, Sequence[int]] | Sequence[Sequence[int]]
                 | None = None, *, detector: PunchDetector | None = None,
                 units_to_metres: float | None = None, style_tolerance: float = 0.1,
                 constant_tol: float = 1e-8, hand_joint: str | None = None,
                 other_hand_joint: str | None = None) -> PunchSet:
    """Load a take and extract punches of one hand: the experiment's entry point.

    Args:
        path: a BVH file, or an already read :class:`BVH`.
        hand: the punching hand, ``"right"`` or ``"left"``.
        select: how many punches to keep (those that differ most in hand height).
        frame_ranges: skip detection (and ``select``) and use these half-open
            ``(start, end)`` ranges: a mapping ``label -> (start, end)``, or a sequence
            labelled by height.
        detector: detection thresholds (defaults of :class:`PunchDetector`).
        units_to_metres: metres per file unit (guessed from the skeleton when ``None``).
        style_tolerance: see :func:`select_punches`.
        constant_tol: channels whose range over the selected punches is at most this
            (radians / file units) are dropped from ``Y``.
        hand_joint, other_hand_joint: the BVH joints of the punching and the other hand,
            for skeletons whose names :func:`find_hand` does not recognise.

    Returns:
        The :class:`PunchSet`.

    Raises:
        ValueError: on a bad ``hand``, frame range or label (labels must give distinct
            file names), a take of fewer than 3 frames, or when fewer than ``select``
            punches are detected (the message lists the peaks found and how many candidates
            each criterion rejected, :meth:`PunchDetector.rejections`).
    """
    if hand not in ("right", "left"):
        raise ValueError(f"hand must be 'right' or 'left', got {hand!r}")
    bvh = path if isinstance(path, BVH) else read_bvh(path)
    if bvh.num_frames < _MIN_TAKE_FRAMES:
        raise ValueError(f"motion capture {'<BVH>' if isinstance(path, BVH) else path} has "
                         f"{bvh.num_frames} frame(s); finding punches needs at least "
                         f"{_MIN_TAKE_FRAMES} (hand speeds are differences of frames)")
    ranges, labels = (_parse_frame_ranges(frame_ranges, bvh.num_frames)
                      if frame_ranges is not None else (None, None))
    hand_name = hand_joint or find_hand(bvh, hand)
    other_name = other_hand_joint or find_hand(bvh, "left" if hand == "right" else "right")
    skeleton = Skeleton(bvh, end_effector=hand_name, units_to_metres=units_to_metres,
                        constant_tol=constant_tol)
    arm = arm_joints(bvh, hand_name, other_name)
    other_arm = arm_joints(bvh, other_name, hand_name)
    positions = skeleton.joint_positions(skeleton.bvh_to_q(bvh)).numpy()
    features = punch_features(skeleton, arm, other_arm, positions, bvh.frame_time, hand)

    if ranges is not None:
        given = []
        for start, end in ranges:
            peak = start + int(np.argmax(features.reach[start:end]))
            given.append(_describe(features, start, peak, end))
        if labels is None:
            given.sort(key=lambda p: p.hand_height)
            labels = height_labels(len(given))
        chosen = [replace(p, label=label) for p, label in zip(given, labels)]
        logger.info("punches given by frame_ranges: %s",
                    "; ".join(f"{p.label}: frames {p.start}-{p.end}" for p in chosen))
        return PunchSet(skeleton, chosen, [], hand_name, arm, features, constant_tol)

    detector = detector or PunchDetector()
    detected = detector.detect(features, bvh.frame_time)
    source = "the take" if isinstance(path, BVH) else str(path)
    if len(detected) < select:
        counts = detector.rejections(features, bvh.frame_time)
        total = sum(counts.values())
        reasons = ", ".join(f"{counts[k]} by {k} ({getattr(detector, k):g})"
                            for k in ("reach_min", "forward_min", "away_min", "height_min",
                                      "speed_min"))
        raise ValueError(
            f"asked for {select} {hand}-hand punches but only {len(detected)} were detected "
            f"(peaks at {[p.peak for p in detected]}) in "
            f"{source}: of {total} extensions (maxima of reach), rejected {reasons}; "
            f"{counts['passed']} passed those criteria; loosen the PunchDetector thresholds "
            "or give frame_ranges explicitly")
    chosen = select_punches(detected, select, style_tolerance)
    return PunchSet(skeleton, chosen, detected, hand_name, arm, features, constant_tol)
