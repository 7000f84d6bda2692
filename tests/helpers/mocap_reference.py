"""Test-side references: direct BVH forward kinematics and a synthetic boxing take.

Nothing here uses motionlatent's skeleton or punch code: the FK multiplies elementary
rotation matrices in the channel order (BVH's intrinsic convention, position channels
replacing the offset), and the take is built from joint angles whose hand path is known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionlatent.data.bvh import BVH, BVHJoint


def rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) elementary rotation about the x, y or z axis."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    rows = {
        "X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
        "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
        "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]],
    }[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def reference_fk(bvh: BVH) -> np.ndarray:
    """(T, J, 3) world joint positions in file units, straight from the BVH definition."""
    num_frames = bvh.num_frames
    world_r, world_p = [], []
    column = 0
    for joint in bvh.joints:
        translation = np.repeat(joint.offset[None], num_frames, axis=0)
        local = np.repeat(np.eye(3)[None], num_frames, axis=0)
        for channel in joint.channels:
            values = bvh.motion[:, column]
            column += 1
            if channel.endswith("position"):
                translation[:, "XYZ".index(channel[0])] = values
            else:
                local = local @ rotation(channel[0], values)
        if joint.parent < 0:
            world_r.append(local)
            world_p.append(translation)
        else:
            parent_r = world_r[joint.parent]
            world_p.append(world_p[joint.parent] + np.einsum("tij,tj->ti", parent_r,
                                                             translation))
            world_r.append(parent_r @ local)
    return np.stack(world_p, axis=1)


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0 -> 1 for tau in [0, 1] (clipped outside)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


@dataclass
class SyntheticTake:
    """A boxing take with known right-hand punches.

    Attributes:
        bvh: the take (centimetres, 60 fps).
        peaks: frames of full extension of the right-hand punches.
        starts / ends: their rest frames (first frame of the strike, frame after the
            retraction settles): [start, end) is the punch rest to rest.
        thetas: shoulder pitch of each punch (0 = shoulder height, > 0 lower).
        left_peaks: frames of the left-hand punches.
        side_on_peak: frame of full extension of the side-on punch (the arm thrown out
            along the shoulder line, hand at shoulder height); not in ``peaks``.
        shoulder_height / arm_length: centimetres.
    """

    bvh: BVH
    peaks: list[int]
    starts: list[int]
    ends: list[int]
    thetas: list[float]
    left_peaks: list[int]
    side_on_peak: int
    shoulder_height: float
    arm_length: float


def synthetic_take(turn: float = 0.0, mirrored: bool = False) -> SyntheticTake:
    """Four right punches (middle, low, high, high-ish), a side-on right punch, one left
    punch and a fast full-reach distractor (arm hanging at the side), while the body turns
    by 60 degrees and walks; zero pose = arms straight forward, facing +Z, Y up.

    Args:
        turn: extra constant body yaw (rad): the same take facing another way.
        mirrored: the arms swap roles (the left arm throws what the right one did, yaw
            mirrored): the same take for the other hand.
    """
    fps = 60
    num_frames = int(8.5 * fps)
    t = np.arange(num_frames) / fps
    hips_height, spine, upper, lower = 95.0, 50.0, 30.0, 28.0
    joints = [
        BVHJoint("Hips", -1, np.zeros(3), ("Xposition", "Yposition", "Zposition", "Yrotation",
                                           "Xrotation", "Zrotation")),
        BVHJoint("Chest", 0, np.array([0.0, spine, 0.0]), ("Zrotation", "Xrotation",
                                                           "Yrotation")),
        BVHJoint("Head", 1, np.array([0.0, 25.0, 0.0]), ("Zrotation", "Xrotation", "Yrotation"),
                 np.array([0.0, 15.0, 0.0])),
    ]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        collar = len(joints)
        joints += [
            BVHJoint(f"{side}Collar", 1, np.array([5.0 * sign, 0.0, 0.0]),
                     ("Zrotation", "Xrotation", "Yrotation")),
            BVHJoint(f"{side}Arm", collar, np.array([15.0 * sign, 0.0, 0.0]),
                     ("Xrotation", "Yrotation", "Zrotation")),
            BVHJoint(f"{side}ForeArm", collar + 1, np.array([0.0, 0.0, upper]),
                     ("Yrotation", "Xrotation", "Zrotation")),
            BVHJoint(f"{side}Hand", collar + 2, np.array([0.0, 0.0, lower]),
                     ("Zrotation", "Xrotation", "Yrotation"), np.array([0.0, 0.0, 8.0])),
        ]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        hip = len(joints)
        joints += [
            BVHJoint(f"{side}UpLeg", 0, np.array([10.0 * sign, -5.0, 0.0]),
                     ("Zrotation", "Xrotation", "Yrotation")),
            BVHJoint(f"{side}Leg", hip, np.array([0.0, -45.0, 0.0]),
                     ("Zrotation", "Xrotation", "Yrotation")),
            BVHJoint(f"{side}Foot", hip + 1, np.array([0.0, -45.0, 0.0]),
                     ("Zrotation", "Xrotation", "Yrotation"), np.array([0.0, -5.0, 12.0])),
        ]

    def column(joint: str, channel: str) -> int:
        index = [j.name for j in joints].index(joint)
        return sum(len(j.channels) for j in joints[:index]) + joints[index].channels.index(
            channel)

    motion = np.zeros((num_frames, sum(len(j.channels) for j in joints)))
    motion[:, column("Hips", "Xposition")] = 10.0 * t
    motion[:, column("Hips", "Yposition")] = hips_height
    motion[:, column("Hips", "Zposition")] = 10.0 * np.sin(0.3 * t)
    motion[:, column("Hips", "Yrotation")] = np.deg2rad(60.0) * t / t[-1] + turn

    # Arms: shoulder pitch theta (Xrotation; 0 = forward at shoulder height, pi/2 = hanging),
    # elbow flexion phi (forearm Xrotation = -phi), shoulder yaw beta (Yrotation).
    guard = np.array([1.2, 2.2, 0.0])

    def arm_path(moves: list[tuple[float, float, float, float, np.ndarray]]) -> np.ndarray:
        # Each move: (leave guard at, arrive at, leave target at, back in guard at, target).
        angles = np.repeat(guard[None], num_frames, axis=0)
        for t0, t1, t2, t3, target in moves:
            out = minimum_jerk((t - t0) / (t1 - t0))[:, None]
            back = minimum_jerk((t - t2) / (t3 - t2))[:, None]
            blend = np.where((t >= t0)[:, None] & (t < t2)[:, None], out,
                             np.where((t >= t2)[:, None] & (t < t3)[:, None], 1.0 - back, 0.0))
            angles = angles + blend * (target - guard)
        return angles

    thetas = [0.0, 0.5, -0.5, -0.35]
    peak_times = [1.0, 3.5, 5.8, 6.8]
    out_time, back_time = 0.25, 0.35
    moves = [(tp - out_time, tp, tp, tp + back_time, np.array([th, 0.0, 0.0]))
             for tp, th in zip(peak_times, thetas)]
    moves += [
        (2.0, 2.2, 2.7, 2.9, np.array([np.pi / 2, 0.0, 0.0])),    # hanging at the side
        (4.2, 4.4, 4.8, 5.0, np.array([0.0, 0.0, -np.pi / 2])),   # side-on punch
    ]
    right = arm_path(moves)
    left_time = 7.6
    left = arm_path([(left_time - out_time, left_time, left_time, left_time + back_time,
                      np.array([0.1, 0.0, 0.0]))])
    arms = (("Left", right), ("Right", left)) if mirrored else (("Right", right), ("Left", left))
    for side, angles in arms:
        yaw = -1.0 if mirrored else 1.0  # a mirror image turns the other way
        motion[:, column(f"{side}Arm", "Xrotation")] = angles[:, 0]
        motion[:, column(f"{side}ForeArm", "Xrotation")] = -angles[:, 1]
        motion[:, column(f"{side}Arm", "Yrotation")] = yaw * angles[:, 2]

    frame = [round(tp * fps) for tp in peak_times]
    return SyntheticTake(
        bvh=BVH(tuple(joints), motion, 1.0 / fps),
        peaks=frame,
        starts=[round((tp - out_time) * fps) for tp in peak_times],
        ends=[round((tp + back_time) * fps) + 1 for tp in peak_times],
        thetas=thetas,
        left_peaks=[round(left_time * fps)],
        side_on_peak=round(4.6 * fps),
        shoulder_height=hips_height + spine,
        arm_length=upper + lower,
    )
