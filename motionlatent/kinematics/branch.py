"""Solution branches of a 6R arm with a spherical wrist (PUMA type).

A PUMA-type arm reaches a generic pose in 8 ways: shoulder left/right, elbow up/down, wrist
flipped or not. The indicators follow Paul & Zhang (1986) as used by Corke's ``ikine6s``
(configuration letters ``l/r``, ``u/d``, ``n/f``), written as signs of geometric quantities
so that they hold for any joint angles (no 2*pi ambiguity) and come straight from the
geometric Jacobian (columns: joints 1..6; ``v_i`` linear, ``z_i`` angular = joint axis):

- shoulder: ``s1 = -z2 . v1`` is the wrist centre's horizontal reach along the arm's
  forward direction ``z1 x z2`` (Paul & Zhang's ``V114``); right-handed iff ``s1 > 0``.
- elbow: ``n2 = -sign(z2 . (v2 x v3))`` is +1 when the elbow lies above the
  shoulder-wrist line as seen in the arm's own frame; elbow up iff ``sign(s1) * n2 > 0``
  (Corke: ``n2 = n1`` for 'u').
- wrist: the two wrist solutions differ by (q4 + pi, -q5, q6 + pi); the wrist is flipped
  iff ``z5 . (z4 x z6) > 0``, which in the standard-DH frames of ``urdf/puma560.urdf`` is
  ``sin(q5) > 0`` (Paul & Zhang's ``n4 = -1``).

:meth:`ArmBranch.indicators` divides each quantity by the norms involved, so that its
magnitude (at most 1) measures the distance from the singularity where the branches meet.

The end effector must be the wrist centre (the flange of ``urdf/puma560.urdf``, d6 = 0);
exactly singular configurations (an indicator of 0) belong to no branch.

References:
    R. P. Paul, H. Zhang, "Computationally efficient kinematics for manipulators with
    spherical wrists based on the homogeneous transformation representation", IJRR 5(2),
    1986, pp. 32-44. https://doi.org/10.1177/027836498600500204
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from motionlatent.kinematics.robot import Robot

__all__ = ["ArmBranch"]


@dataclass(frozen=True)
class ArmBranch:
    """Which of the 8 solutions of a PUMA-type arm to accept; None leaves a choice free.

    ``ArmBranch(righty=True, elbow_up=True, wrist_flip=False)`` is the paper's branch;
    ``ArmBranch()`` accepts every solution.

    Attributes:
        righty: True for the right-handed shoulder, False for the left-handed one.
        elbow_up: True for the elbow above the shoulder-wrist line.
        wrist_flip: True for the flipped wrist (Corke's 'f'), False for 'n'.
    """

    righty: bool | None = None
    elbow_up: bool | None = None
    wrist_flip: bool | None = None

    def __post_init__(self) -> None:
        for name in ("righty", "elbow_up", "wrist_flip"):
            if getattr(self, name) not in (True, False, None):
                raise TypeError(f"ArmBranch.{name} must be True, False or None, got "
                                f"{getattr(self, name)!r}")

    @classmethod
    def from_metadata(cls, entry: dict[str, object]) -> ArmBranch:
        """Build from a parsed ``<arm_branch righty=".." elbow_up=".." wrist_flip=".."/>``.

        Raises:
            ValueError: unknown attributes or values other than true/false.
        """
        unknown = set(entry) - {"righty", "elbow_up", "wrist_flip"}
        if unknown or not all(isinstance(v, bool) for v in entry.values()):
            raise ValueError("<arm_branch> takes righty, elbow_up and wrist_flip, each "
                             f"'true' or 'false'; got {entry}")
        return cls(**entry)

    @property
    def is_constrained(self) -> bool:
        """Whether any of the three choices is fixed."""
        return any(v is not None for v in (self.righty, self.elbow_up, self.wrist_flip))

    @staticmethod
    def check_robot(robot: Robot) -> None:
        """Raise ValueError unless ``robot`` is a PUMA-type 6R arm.

        Checked on a few fixed configurations: the end effector is the wrist centre (its
        position does not depend on joints 4-6), :meth:`flip_wrist` keeps the pose, and at
        q5 = 0 only q4 + q6 matters, as for a spherical wrist in standard-DH frames
        (``urdf/puma560.urdf``).
        """
        if robot.dof != 6 or not bool(robot.joint_is_revolute.all()):
            raise ValueError(f"arm branches need a 6-joint revolute arm with a spherical "
                             f"wrist; robot {robot.name!r} has {robot.dof} joints "
                             f"(revolute: {robot.joint_is_revolute.tolist()})")
        # A check of the robot's description: on the CPU, where the robot's data live.
        q = torch.linspace(-2.0, 2.0, 6, dtype=torch.float64, device="cpu") * torch.arange(
            1, 5, dtype=torch.float64, device="cpu").unsqueeze(-1)
        moved = q.clone()
        moved[:, 3:] = q.flip(0)[:, 3:]
        if (robot.fk(moved) - robot.fk(q)).abs().max() > 1e-9:
            raise ValueError(f"robot {robot.name!r}: the end effector moves with joints 4-6; "
                             "arm branches need the end effector at the wrist centre")
        spun = q.clone()
        spun[:, 4] = 0.0
        aligned = spun.clone()
        aligned[:, 3] += 1.0
        aligned[:, 5] -= 1.0
        error = max((robot.fk_pose(ArmBranch.flip_wrist(q)) - robot.fk_pose(q)).abs().max(),
                    (robot.fk_pose(aligned) - robot.fk_pose(spun)).abs().max())
        if error > 1e-9:
            raise ValueError(f"robot {robot.name!r}: the wrist flip (q4 + pi, -q5, q6 + pi) "
                             "or, at q5 = 0, the spin (q4 + d, q6 - d) changes the end-effector "
                             f"pose by {float(error):.3g}; arm branches need a PUMA-type "
                             "spherical wrist in standard-DH frames")

    @staticmethod
    def flip_wrist(q: torch.Tensor) -> torch.Tensor:
        """The other wrist solution of the same pose: (q4 + pi, -q5, q6 + pi).

        Args:
            q: (..., 6) joint values.

        Returns:
            (..., 6) joint values with the wrist flipped (q4 and q6 not wrapped).
        """
        shift = torch.tensor([0.0, 0.0, 0.0, math.pi, 0.0, math.pi], dtype=q.dtype,
                             device=q.device)
        sign = torch.tensor([1.0, 1.0, 1.0, 1.0, -1.0, 1.0], dtype=q.dtype, device=q.device)
        return q * sign + shift

    @staticmethod
    def indicators(jacobian: torch.Tensor) -> torch.Tensor:
        """Signed branch indicators of configurations, from their geometric Jacobians.

        Args:
            jacobian: (..., 6, 6) geometric Jacobians (linear rows first) of the end effector.

        Returns:
            (..., 3) in [-1, 1]: [right (+) / left (-) shoulder, elbow up (+) / down (-), wrist
            flipped (+) / not flipped (-)]. The sign picks the branch; the magnitude is the
            sine of an angle that vanishes at the branch's singularity: the wrist centre's
            direction from the joint-1 axis against the arm's forward direction, the elbow
            angle away from the stretched arm, and the wrist bend q5.
        """
        v, z = jacobian[..., :3, :], jacobian[..., 3:, :]
        tiny = torch.finfo(jacobian.dtype).tiny
        shoulder = -(z[..., 1] * v[..., 0]).sum(-1) / v[..., 0].norm(dim=-1).clamp_min(tiny)
        elbow = -(z[..., 1] * torch.linalg.cross(v[..., 1], v[..., 2])).sum(-1) / (
            v[..., 1].norm(dim=-1) * v[..., 2].norm(dim=-1)).clamp_min(tiny)
        wrist = (z[..., 4] * torch.linalg.cross(z[..., 3], z[..., 5])).sum(-1)
        return torch.stack([shoulder, elbow * torch.sign(shoulder), wrist], dim=-1)

    def contains(self, jacobian: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
        """Whether configurations lie on this branch, at least ``margin`` from its boundary.

        Args:
            jacobian: (..., 6, 6) geometric Jacobians of the configurations.
            margin: minimum magnitude of each constrained indicator (see :meth:`indicators`);
                0 accepts everything but the exact singularities.

        Returns:
            (...,) bool.
        """
        signed = self.indicators(jacobian)
        inside = torch.ones(signed.shape[:-1], dtype=torch.bool, device=signed.device)
        for column, wanted in enumerate((self.righty, self.elbow_up, self.wrist_flip)):
            if wanted is not None:
                inside &= signed[..., column] * (1.0 if wanted else -1.0) > margin
        return inside
