"""Initial guesses for branch-constrained IK of 6R arms with a spherical wrist.

The wrist centre (the end effector, see :mod:`motionlatent.kinematics.branch`) depends on
joints 1-3 only, and the end-effector rotation relative to link 3 on joints 4-6 only. So the
seeds are decoupled: joints 1-3 from the on-branch configuration whose wrist centre is nearest
to the target position, joints 4-6 from the on-branch wrist configuration whose relative
rotation is nearest (Frobenius norm) to the target's rotation seen from link 3 at those
joints 1-3. Both tables are drawn from a fixed seed (the solver caches them per branch and
device) and keep a margin from the branch singularities, from which a seed could not move
without leaving the branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from motionlatent.kinematics.branch import ArmBranch

if TYPE_CHECKING:
    from motionlatent.kinematics.robot import Robot

_ARM_SAMPLES = 4096  # configurations drawn for the joints 1-3 table
_WRIST_SAMPLES = 4096  # configurations drawn for the joints 4-6 table
_MARGIN = 0.1  # |indicator| >= 0.1: about 6 deg from the branch singularities
_BLOCK = 2048  # targets per distance matrix


__all__ = ["SeedTables", "nearest_seeds", "seed_tables", "spin_wrist"]


@dataclass(frozen=True)
class SeedTables:
    """On-branch configurations of the arm (joints 1-3) and the wrist (joints 4-6)."""

    arm_q: torch.Tensor  # (Na, 3) joints 1-3
    arm_pos: torch.Tensor  # (Na, 3) wrist-centre positions
    wrist_q: torch.Tensor  # (Nw, 3) joints 4-6
    wrist_rot: torch.Tensor  # (Nw, 3, 3) end-effector rotation relative to link 3


def _uniform(robot: Robot, num: int, generator: torch.Generator) -> torch.Tensor:
    """(num, dof) configurations uniform within the limits (+-pi where unlimited)."""
    lower, upper = robot.joint_limits.clamp(-math.pi, math.pi).unbind(-1)
    lower = torch.where(torch.isfinite(robot.joint_limits[:, 0]), robot.joint_limits[:, 0], lower)
    upper = torch.where(torch.isfinite(robot.joint_limits[:, 1]), robot.joint_limits[:, 1], upper)
    unit = torch.rand(num, robot.dof, generator=generator, dtype=torch.float64, device="cpu")
    return lower + unit * (upper - lower)


def _link3_rotation(robot: Robot, q: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) world rotation of the link moved by joint 3."""
    chain = robot.chain(q.dtype, q.device)
    frames = chain.forward_kinematics_tensor(q)
    return frames[chain.frame_to_idx[robot.joint_links[2]], :, :3, :3]


def seed_tables(robot: Robot, branch: ArmBranch, device: torch.device) -> SeedTables:
    """Draw the seed tables of ``branch`` (a fixed seed: the same tables on every call)."""
    generator = torch.Generator().manual_seed(0)
    arm = _uniform(robot, _ARM_SAMPLES, generator)
    arm[:, 3:] = robot.default_q[3:]
    arm_branch = ArmBranch(righty=branch.righty, elbow_up=branch.elbow_up)
    arm = arm[arm_branch.contains(robot.jacobian(arm), margin=_MARGIN)]
    wrist = _uniform(robot, _WRIST_SAMPLES, generator)
    wrist[:, :3] = robot.default_q[:3]
    # Relative rotations repeat every 2*pi in q6; the final wrap picks q6's representative.
    wrist[:, 5] = wrist[:, 5].remainder(2 * math.pi) - math.pi
    wrist_branch = ArmBranch(wrist_flip=branch.wrist_flip)
    wrist = wrist[wrist_branch.contains(robot.jacobian(wrist), margin=_MARGIN)]
    relative = (_link3_rotation(robot, wrist).transpose(-1, -2)
                @ robot.fk_pose(wrist)[:, :3, :3])
    return SeedTables(arm[:, :3].to(device), robot.fk(arm).to(device),
                      wrist[:, 3:].to(device), relative.to(device))


def _nearest(queries: torch.Tensor, table: torch.Tensor, num: int) -> torch.Tensor:
    """(B, num) indices of the nearest table rows (Euclidean), float32 ranking."""
    table = table.float()
    table_sq = table.square().sum(-1)
    return torch.cat([(table_sq - 2 * block.float() @ table.T).topk(num, largest=False).indices
                      for block in queries.split(_BLOCK)])


def nearest_seeds(robot: Robot, tables: SeedTables, x: torch.Tensor,
                  rotation: torch.Tensor | None, q_star: torch.Tensor,
                  num: int) -> torch.Tensor:
    """The ``num`` nearest on-branch seeds of each target.

    Args:
        robot: a robot that passed :meth:`ArmBranch.check_robot`.
        tables: :func:`seed_tables` of the requested branch on ``x``'s device.
        x: (B, 3) target positions (float64).
        rotation: (B, 3, 3) target rotations, or None for position-only targets (the wrist
            joints are then seeded from ``q_star``).
        q_star: (B, 6) default poses.
        num: seeds per target.

    Returns:
        (num, B, 6) joint seeds, nearest first.
    """
    arm = tables.arm_q[_nearest(x, tables.arm_pos, num).T]  # (num, B, 3)
    seeds = torch.cat([arm, q_star[:, 3:].expand(num, -1, -1)], dim=-1)
    if rotation is not None:
        # Seed k pairs the k-th nearest arm entry with the k-th nearest wrist entry for it:
        # near the wrist singularity many (q4, q6) splits give almost the same rotation, and
        # only a few of them are reachable without a long crawl along that valley.
        relative = _link3_rotation(robot, seeds.flatten(0, 1)).transpose(-1, -2) @ (
            rotation.repeat(num, 1, 1))
        wrist = _nearest(relative.flatten(-2), tables.wrist_rot.flatten(-2), num)
        rank = torch.arange(num, device=x.device).repeat_interleave(x.shape[0])
        rows = torch.arange(len(rank), device=x.device)
        seeds[..., 3:] = tables.wrist_q[wrist[rows, rank]].reshape(num, -1, 3)
    return seeds


def spin_wrist(robot: Robot, q: torch.Tensor, x: torch.Tensor, rotation: torch.Tensor,
               num: int = 16) -> torch.Tensor:
    """Re-choose the split of q4 and q6 in configurations stalled near the wrist singularity.

    At q5 = 0 only q4 + q6 matters, so close to it the solver crawls along the valley
    (q4 + d, q6 - d). This scans ``num`` values of d over a full turn and keeps, per target,
    the one with the smallest pose error (position in m plus rotation Frobenius distance).

    Args:
        robot: a robot that passed :meth:`ArmBranch.check_robot`.
        q: (B, 6) configurations.
        x: (B, 3) target positions.
        rotation: (B, 3, 3) target rotations.
        num: number of splits tried.

    Returns:
        (B, 6) configurations.
    """
    shift = torch.arange(num, dtype=q.dtype, device=q.device) * (2 * math.pi / num)
    candidates = q.expand(num, -1, -1).clone()
    candidates[..., 3] += shift[:, None]
    candidates[..., 5] -= shift[:, None]
    pose = robot.fk_pose(candidates)
    error = ((pose[..., :3, 3] - x).norm(dim=-1)
             + (pose[..., :3, :3] - rotation).flatten(-2).norm(dim=-1))
    return candidates[error.argmin(0), torch.arange(q.shape[0], device=q.device)]
