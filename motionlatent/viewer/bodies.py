"""What the explorer draws in 3-D: a body posed by decoded joint data.

A body maps decoded data ``Y (T, D)`` (the GPLVM's data space: joint angles of a robot, or
the kept channels of a captured skeleton) to stick-figure points ``(T, P, 3)`` in metres
plus the segments between them, and to the robot's joint vector that the page reports.
Pure torch (no web library), so the browser-free tests check it directly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from motionlatent.data.bvh import format_bvh, parse_bvh
from motionlatent.data.punches import PunchSet
from motionlatent.data.skeleton import Skeleton
from motionlatent.kinematics import Robot

__all__ = ["Body", "RobotBody", "SkeletonBody", "body_from_metadata", "skeleton_metadata"]


class Body:
    """Interface of what the explorer poses.

    Attributes:
        name: shown in the page's title.
        joint_names: names of the entries of :meth:`joints` (the reported joint vector).
        segments: ``(parent, child)`` index pairs into the points of :meth:`points`.
        tip: index of the point whose path is drawn (end effector, punching hand).
        display_axes: which data axes the 3-D view shows as its x, y and vertical axis
            (robots: ``(0, 1, 2)``, z up; BVH skeletons: ``(0, 2, 1)``, y up).
    """

    display_axes: tuple[int, int, int] = (0, 1, 2)

    name: str
    joint_names: list[str]
    segments: list[tuple[int, int]]
    tip: int

    def joints(self, Y: torch.Tensor) -> torch.Tensor:
        """``(..., D)`` decoded data -> ``(..., len(joint_names))`` joint vector."""
        raise NotImplementedError

    def points(self, Y: torch.Tensor) -> torch.Tensor:
        """``(..., D)`` decoded data -> ``(..., P, 3)`` stick-figure points, metres."""
        raise NotImplementedError


class RobotBody(Body):
    """A serial robot drawn as its chain of joint frames (the URDFs carry no meshes).

    Args:
        robot: the robot (``Robot.load``, ``Robot.from_urdf_string``).
        to_q: maps decoded data ``(..., D)`` to the robot's joints ``(..., dof)``; default:
            the data are the joint angles (``D == robot.dof``).
    """

    def __init__(self, robot: Robot, to_q: Callable[[torch.Tensor], torch.Tensor] | None = None
                 ) -> None:
        self.robot = robot
        self.name = robot.name
        self.joint_names = list(robot.joint_names)
        self._to_q = to_q
        q = robot.default_q
        self._num_points = self._frames(q).shape[-2]
        self.segments = [(k, k + 1) for k in range(self._num_points - 1)]
        self.tip = self._num_points - 1

    def joints(self, Y: torch.Tensor) -> torch.Tensor:
        q = Y if self._to_q is None else self._to_q(Y)
        return self.robot.check_q(q, "decoded joint vector")

    def _frames(self, q: torch.Tensor) -> torch.Tensor:
        # Origins of every link of the serial chain (root first), then the end effector
        # (a fixed tail offset after the last joint's link, if any).
        links = self.robot.chain().forward_kinematics(q.reshape(-1, self.robot.dof),
                                                      end_only=False)
        origins = [t.get_matrix()[:, :3, 3] for t in links.values()]
        origins.append(self.robot.fk(q.reshape(-1, self.robot.dof)))
        points = torch.stack(origins, dim=-2)
        return points.reshape(*q.shape[:-1], points.shape[-2], 3)

    def points(self, Y: torch.Tensor) -> torch.Tensor:
        return self._frames(self.joints(Y))


class SkeletonBody(Body):
    """A captured skeleton (every BVH joint) posed by the kept channels of a movement.

    Args:
        to_skeleton_q: ``(..., D)`` -> the skeleton's whole joint vector (``PunchSet``'s
            :meth:`~motionlatent.data.punches.PunchSet.to_skeleton_q`).
        skeleton: the :class:`Skeleton` (positions, parents, joint names).
        tip: BVH joint whose path is drawn (the punching hand).
        name: shown in the page's title.
    """

    display_axes = (0, 2, 1)

    def __init__(self, to_skeleton_q: Callable[[torch.Tensor], torch.Tensor],
                 skeleton: Skeleton, tip: str, name: str | None = None) -> None:
        self.skeleton = skeleton
        self._to_skeleton_q = to_skeleton_q
        bvh = skeleton.bvh
        self.name = name or skeleton.name
        self.joint_names = list(skeleton.q_names)
        self.segments = [(int(p), j) for j, p in enumerate(bvh.parents) if p >= 0]
        self.tip = bvh.joint_index(tip)

    @classmethod
    def from_punches(cls, punches: PunchSet) -> SkeletonBody:
        """The skeleton of a punch data set, posed by its representation ``Y``."""
        return cls(punches.to_skeleton_q, punches.skeleton, punches.hand)

    def joints(self, Y: torch.Tensor) -> torch.Tensor:
        return self._to_skeleton_q(Y)

    def points(self, Y: torch.Tensor) -> torch.Tensor:
        return self.skeleton.joint_positions(self._to_skeleton_q(Y))


def skeleton_metadata(punches: PunchSet) -> dict[str, Any]:
    """Plain data that rebuild the skeleton of a punch data set and its map from ``Y``.

    The layout the exports use for ``metadata["skeleton"]`` (also written by the install
    work's ``robot_metadata``): ``bvh`` (the hierarchy with two frames: the take's first
    frame, which fixes the folded channels, and a copy with one unit added to every position
    channel that is not folded, so that rebuilding folds the same channels),
    ``end_effector`` (the punching hand), ``units_to_metres``, ``name``, and the joint map:
    the skeleton's ``q`` is ``q_template`` with the entries ``q_index`` replaced by ``Y``'s
    columns (``channel_names``).
    """
    skeleton = punches.skeleton
    bvh = skeleton.bvh
    first = np.array(bvh.motion[:1])
    marked = first.copy()
    kept = np.asarray(skeleton.q_channels)
    marked[0, kept[bvh.position_mask[kept]]] += 1.0
    q_of_channel = {int(c): k for k, c in enumerate(kept)}
    template = punches.to_skeleton_q(punches.Y_list[0][:1])[0]
    return {
        "bvh": format_bvh(bvh.with_motion(np.concatenate([first, marked]))),
        "end_effector": skeleton.end_effector,
        "units_to_metres": float(skeleton.units_to_metres),
        "name": skeleton.name,
        "q_index": [q_of_channel[int(c)] for c in punches.channels],
        "q_template": template.tolist(),
        "channel_names": list(punches.channel_names),
    }


def _skeleton_from_metadata(entry: dict[str, Any]) -> SkeletonBody:
    missing = {"bvh", "end_effector", "units_to_metres", "name", "q_index",
               "q_template"} - set(entry)
    if missing:
        raise ValueError(f"metadata['skeleton'] lacks {sorted(missing)}")
    bvh = parse_bvh(entry["bvh"], unwrap=False, source="metadata['skeleton']['bvh']")
    skeleton = Skeleton(bvh, end_effector=entry["end_effector"],
                        units_to_metres=float(entry["units_to_metres"]), name=entry["name"])
    index = torch.as_tensor(entry["q_index"], dtype=torch.long)
    template = torch.as_tensor(entry["q_template"], dtype=torch.float64)
    if template.shape != (skeleton.dof,):
        raise ValueError(f"metadata['skeleton']: q_template has {template.numel()} entries, "
                         f"the rebuilt skeleton {skeleton.dof} joints")

    def to_skeleton_q(Y: torch.Tensor) -> torch.Tensor:
        if Y.shape[-1] != index.numel():
            raise ValueError(f"Y must have {index.numel()} columns (metadata['skeleton']"
                             f"['q_index']), got shape {tuple(Y.shape)}")
        q = template.to(Y.dtype).expand(*Y.shape[:-1], -1)
        return q.scatter(-1, index.expand(*Y.shape[:-1], -1), Y)

    return SkeletonBody(to_skeleton_q, skeleton, entry["end_effector"])


def body_from_metadata(metadata: dict[str, Any], data_dim: int) -> Body:
    """The body an exported latent space describes.

    ``metadata["skeleton"]`` (see :func:`skeleton_metadata`) gives a :class:`SkeletonBody`;
    otherwise ``metadata["urdf"]`` (the robot's URDF text) or ``metadata["robot"]`` (a name
    for :meth:`Robot.load`) gives a :class:`RobotBody`, whose joints must be the data.

    Raises:
        ValueError: none of these keys, or a robot whose dof is not the data's dimension.
    """
    if "skeleton" in metadata:
        return _skeleton_from_metadata(metadata["skeleton"])
    if "urdf" in metadata:
        robot = Robot.from_urdf_string(metadata["urdf"])
    elif "robot" in metadata:
        robot = Robot.load(metadata["robot"])
    else:
        raise ValueError("the latent space's metadata names no body: expected a 'skeleton', "
                         f"'urdf' or 'robot' entry, found keys {sorted(metadata)}")
    if robot.dof != data_dim:
        raise ValueError(f"robot {robot.name!r} has {robot.dof} joints but the latent space's "
                         f"data have {data_dim} dimensions; pass a body that maps them")
    return RobotBody(robot)


def stack_points(body: Body, Y: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """``body.points`` of each movement in ``Y`` (no gradient)."""
    with torch.no_grad():
        return [body.points(y) for y in Y]
