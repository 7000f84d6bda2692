"""End-effector-only forward kinematics of a serial chain, as constant-matrix products.

pytorch-kinematics' ``forward_kinematics_tensor`` is a general tree kernel: it builds a
4 x 4 transform for every frame, composes them with batched 4 x 4 ``bmm`` and gathers them
with index and ``where`` copies. For a serial chain evaluated only at the end effector the
same product needs far less: with every joint axis rotated onto z (the rotation folded into
the constant offsets), a revolute joint only mixes two columns and a prismatic joint shifts
one, and each constant offset is one GEMM over the whole batch. On the PUMA this is about
7x faster than the tree kernel (``scripts/benchmarks/bench_kinematics.py``); the Jacobian
and IK still use pytorch-kinematics, and the tests check both FK paths against each other
and against an independent DH product.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from motionlatent.kinematics._urdf import JointSpec

__all__ = ["SerialFK"]

# Rows per block: the (B, 3, 4) temporaries of a block of this size stay in cache.
_BLOCK = 8192


def _z_to_axis(axis: np.ndarray) -> np.ndarray:
    """(4, 4) rotation R with R @ e_z = ``axis`` (unit); exactly I for +z and a flip for -z."""
    z = np.array([0.0, 0.0, 1.0])
    rotation = np.eye(4)
    cos = float(axis @ z)
    if cos > 1.0 - 1e-15:
        return rotation
    if cos < -1.0 + 1e-15:
        rotation[1, 1] = rotation[2, 2] = -1.0  # half turn about x
        return rotation
    cross = np.cross(z, axis)
    skew = np.array([[0.0, -cross[2], cross[1]], [cross[2], 0.0, -cross[0]],
                     [-cross[1], cross[0], 0.0]])
    rotation[:3, :3] = np.eye(3) + skew + skew @ skew / (1.0 + cos)
    return rotation


class SerialFK:
    """FK of a root -> end-effector joint path; batched, float64 or float32, differentiable.

    Args:
        path: the joints from the root to the end effector, fixed joints included
            (:attr:`URDFDescription.path`); q holds the movable ones in this order.
    """

    def __init__(self, path: Sequence[JointSpec]) -> None:
        constants, prismatic = [], []
        pending = np.eye(4)  # product of the origins since the last movable joint
        for spec in path:
            pending = pending @ spec.origin
            if spec.joint_type == "fixed":
                continue
            to_axis = _z_to_axis(spec.axis)
            constants.append(pending @ to_axis)
            prismatic.append(spec.joint_type == "prismatic")
            pending = to_axis.T
        self._first = torch.from_numpy(constants[0][:3])  # (3, 4)
        self._offsets = torch.from_numpy(np.stack(constants[1:] + [pending]))  # (dof, 4, 4)
        self._prismatic = prismatic
        self._cache: dict[tuple[torch.dtype, torch.device], tuple[torch.Tensor, ...]] = {}

    def _constants(self, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, ...]:
        key = (dtype, device)
        if key not in self._cache:
            self._cache[key] = (self._first.to(dtype=dtype, device=device),
                                *self._offsets.to(dtype=dtype, device=device).unbind())
        return self._cache[key]

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """(B, dof) joint values -> (B, 4, 4) end-effector poses in q's dtype and device."""
        first, *offsets = self._constants(q.dtype, q.device)
        blocks = [self._block(block, first, offsets) for block in q.split(_BLOCK)]
        top = torch.cat(blocks) if len(blocks) > 1 else blocks[0]
        bottom = torch.zeros(len(q), 1, 4, dtype=q.dtype, device=q.device)
        bottom[:, 0, 3] = 1.0
        return torch.cat([top, bottom], dim=1)

    def _block(self, q: torch.Tensor, first: torch.Tensor,
               offsets: list[torch.Tensor]) -> torch.Tensor:
        """(b, dof) -> (b, 3, 4) top rows of the end-effector poses."""
        pose = first.expand(len(q), 3, 4)
        for i, prismatic in enumerate(self._prismatic):
            value = q[:, i, None]  # (b, 1), broadcast over the rows of each column
            if prismatic:  # translate along z: column 3 += d * column 2
                shifted = pose[..., 3] + value * pose[..., 2]
                pose = torch.cat([pose[..., :3], shifted.unsqueeze(-1)], -1)
            else:  # rotate about z: columns 0 and 1 mix
                cos, sin = value.cos(), value.sin()
                x, y = pose[..., 0], pose[..., 1]
                pose = torch.stack([cos * x + sin * y, cos * y - sin * x,
                                    pose[..., 2], pose[..., 3]], -1)
            pose = pose @ offsets[i]
        return pose
