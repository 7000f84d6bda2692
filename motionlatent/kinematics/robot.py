"""``Robot``: a serial chain read from a URDF, with batched FK, Jacobian and IK."""

from __future__ import annotations

import copy
import logging
import math
from pathlib import Path
from typing import Any

import pytorch_kinematics as pk
import torch

from motionlatent._io import read_text
from motionlatent._paths import urdf_dir
from motionlatent.kinematics._urdf import URDFDescription, build_serial_chain, parse_urdf
from motionlatent.kinematics.branch import ArmBranch
from motionlatent.kinematics.ik import IKResult, InverseKinematics, solve_ik
from motionlatent.kinematics.serial_fk import SerialFK

__all__ = ["Robot"]

logger = logging.getLogger(__name__)

# Rows per pytorch-kinematics Jacobian call: it materialises (num_frames, B, 4, 4)
# temporaries, and blocks of this size stay in cache (~2x faster than one call at 100k).
_CHUNK = 2048
#: The robot's description (limits, default pose, weights, the master chain) lives on the
#: CPU; FK, Jacobians and IK follow their input's device (a chain copy per dtype and device).
_HOST = {"dtype": torch.float64, "device": "cpu"}


class Robot:
    """A serial kinematic chain from a URDF, batched over any leading dimensions.

    Joint order is the chain order from the root link to the end effector (movable joints
    only). Angles are in radians, lengths in metres, everything in the URDF's root frame.
    pytorch-kinematics holds the chain (:meth:`chain`) and computes the Jacobian;
    end-effector FK is a serial product of the same float64 offsets
    (:class:`~motionlatent.kinematics.serial_fk.SerialFK`, about 7x faster than the tree
    kernel), so float64 FK is exact to rounding (``0.4318`` stays ``0.4318``).

    IK defaults come from the URDF's ``<motionlatent>`` element (schema in
    :mod:`motionlatent.kinematics`): ``default_q`` (the paper's default pose q*, zeros clipped
    to the limits when absent), ``ik_weights`` (diagonal of W, ones when absent), an optional
    ``arm_branch`` and free-form entries exposed in :attr:`metadata`.

    Attributes:
        name: the URDF robot name (or the ``name`` passed to :meth:`from_urdf_string`).
        end_effector: link whose origin is the task point.
        dof: number of movable joints.
        joint_names: their names, in chain order.
        joint_links: the link each joint moves (child link names, chain order).
        joint_is_revolute: (dof,) bool tensor; False for prismatic joints.
        joint_limits: (dof, 2) float64 [lower, upper] in rad or m; +-inf where unlimited.
        default_q: (dof,) float64 default pose q*.
        ik_weights: (dof,) float64 positive diagonal of the redundancy weight W.
        default_rotation: (3, 3) float64 end-effector rotation at ``default_q``.
        branch: default :class:`ArmBranch` of :meth:`ik` (None: no branch constraint).
        metadata: other ``<motionlatent>`` entries, ``{tag: {attribute: value}}``; numbers are
            parsed (several numbers become a tuple), e.g. ``metadata["task_grid"]["centre"]``.
        urdf_text: the URDF the robot was built from.
    """

    def __init__(self, description: URDFDescription, urdf_text: str,
                 name: str | None = None) -> None:
        """Internal: build with :meth:`from_urdf`, :meth:`from_urdf_string` or :meth:`load`."""
        joints = description.actuated
        if not joints:
            raise ValueError(f"URDF {description.source}: no movable joint between root link "
                             f"{description.root_link!r} and {description.end_effector!r}")
        self._source = description.source
        self.name = name if name is not None else description.name
        self.end_effector = description.end_effector
        self.urdf_text = urdf_text
        self.dof = len(joints)
        self.joint_names = [j.name for j in joints]
        self.joint_links = [j.child for j in joints]
        self.joint_is_revolute = torch.tensor([j.joint_type == "revolute" for j in joints],
                                            device="cpu")
        self.joint_limits = torch.tensor([[j.lower, j.upper] for j in joints], **_HOST)
        metadata = dict(description.metadata)
        self._movable = description.movable_joints
        zeros = torch.zeros(self.dof, **_HOST)
        self.default_q = self._metadata_vector(metadata.pop("default_q", None), "default_q",
                                               zeros.clamp(*self.joint_limits.T))
        if ((self.default_q < self.joint_limits[:, 0])
                | (self.default_q > self.joint_limits[:, 1])).any():
            raise ValueError(f"URDF {description.source}: default_q {self.default_q.tolist()} "
                             f"is outside the joint limits {self.joint_limits.tolist()}")
        self.ik_weights = self._metadata_vector(metadata.pop("ik_weights", None), "ik_weights",
                                                torch.ones(self.dof, **_HOST))
        if not (self.ik_weights > 0).all():
            raise ValueError(f"URDF {description.source}: ik_weights must be positive, got "
                             f"{self.ik_weights.tolist()}")
        branch = metadata.pop("arm_branch", None)
        if branch is not None and len(self._movable) != self.dof:
            logger.info("robot %r: <arm_branch> describes the whole arm; the chain to %r has "
                        "%d of its %d joints, so no branch applies", self.name,
                        self.end_effector, self.dof, len(self._movable))
            branch = None
        self.metadata = metadata
        chain, tail = build_serial_chain(description)
        self._chains = {(torch.float64, torch.device("cpu")): chain}
        self._serial_fk = SerialFK(description.path)
        # Fixed end-effector offset from the last movable joint's link (None: identity).
        tail = torch.as_tensor(tail, device="cpu")
        self._tail = None if torch.equal(tail, torch.eye(4, **_HOST)) else tail
        self._ik: InverseKinematics | None = None  # built on first use (ik_solver)
        self.default_rotation = self.fk_pose(self.default_q)[:3, :3]
        self.branch = None if branch is None else ArmBranch.from_metadata(branch)
        if self.branch is not None:
            self.branch.check_robot(self)

    def _metadata_vector(self, entry: dict | None, tag: str,
                         default: torch.Tensor) -> torch.Tensor:
        """One value per movable URDF joint (document order) -> the chain's joints."""
        if entry is None:
            return default
        value = entry.get("value")
        values = value if isinstance(value, tuple) else (value,)
        if (set(entry) != {"value"}
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
                or len(values) != len(self._movable)):
            raise ValueError(f"URDF {self._source}: <motionlatent><{tag} value=...> must hold "
                             f"{len(self._movable)} finite numbers (one per movable joint, in "
                             f"document order: {self._movable}), got {entry}")
        by_name = dict(zip(self._movable, values))
        return torch.tensor([by_name[name] for name in self.joint_names], **_HOST)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path: str | Path, end_effector: str | None = None) -> Robot:
        """Load a robot from a URDF file.

        Args:
            path: the URDF file.
            end_effector: link name of the task point; None picks the unique leaf link.

        Raises:
            FileNotFoundError: the file does not exist.
            ValueError: the URDF is malformed, invalid or not UTF-8 (naming the line), or
                ``end_effector`` is unknown.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        text = read_text(path, "URDF")
        return cls(parse_urdf(text, str(path), end_effector), text)

    @classmethod
    def from_urdf_string(cls, text: str, end_effector: str | None = None,
                         name: str | None = None) -> Robot:
        """Build a robot from URDF text (e.g. generated on the fly).

        Args:
            text: the URDF XML.
            end_effector: link name of the task point; None picks the unique leaf link.
            name: overrides the URDF's robot name.

        Raises:
            TypeError: ``text`` is not a string.
            ValueError: the URDF is malformed or invalid, or ``end_effector`` is unknown.
        """
        if not isinstance(text, str):
            raise TypeError(f"text must be the URDF XML as a str, got {type(text).__name__}")
        return cls(parse_urdf(text, "<string>", end_effector), text, name=name)

    @staticmethod
    def available() -> list[str]:
        """Names of the robots shipped in ``urdf/`` (for :meth:`load`)."""
        return sorted(p.stem for p in urdf_dir().glob("*.urdf"))

    @classmethod
    def load(cls, name: str) -> Robot:
        """Load a shipped robot by name.

        Args:
            name: ``"planar3"`` or ``"puma560"`` (see :meth:`available`).

        Raises:
            ValueError: unknown name (the message lists the available ones).
        """
        available = cls.available()
        if name not in available:
            raise ValueError(f"unknown robot {name!r}; available: {available}")
        return cls.from_urdf(urdf_dir() / f"{name}.urdf")

    def __repr__(self) -> str:
        return (f"Robot(name={self.name!r}, dof={self.dof}, end_effector={self.end_effector!r}, "
                f"joints={self.joint_names})")

    # ------------------------------------------------------------------ kinematics
    def chain(self, dtype: torch.dtype = torch.float64,
              device: torch.device | str = "cpu") -> pk.SerialChain:
        """The pytorch-kinematics chain in ``dtype`` on ``device`` (cached copies).

        It ends at the link of the last movable joint; a fixed end-effector offset after it
        is applied by :meth:`fk_pose` and :meth:`jacobian`.
        """
        key = (dtype, torch.device(device))
        if key not in self._chains:
            master = self._chains[(torch.float64, torch.device("cpu"))]
            self._chains[key] = copy.deepcopy(master).to(dtype=dtype, device=key[1])
        return self._chains[key]

    def check_q(self, q: torch.Tensor, name: str = "q") -> torch.Tensor:
        """Validate joint values: a floating tensor of shape (..., dof) without NaN/inf.

        Non-tensor array-likes are converted to float64 tensors.

        Raises:
            TypeError: ``q`` is not floating point.
            ValueError: wrong shape or non-finite entries.
        """
        if not isinstance(q, torch.Tensor):
            q = torch.as_tensor(q, dtype=torch.float64)
        if not q.is_floating_point():
            raise TypeError(f"{name} must be a floating-point tensor, got {q.dtype}")
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(f"{name} must have shape (..., {self.dof}) for robot {self.name!r} "
                             f"(joints {self.joint_names}), got {tuple(q.shape)}")
        if not torch.isfinite(q).all():
            raise ValueError(f"{name} contains NaN or inf")
        return q

    def fk_pose(self, q: torch.Tensor) -> torch.Tensor:
        """End-effector poses.

        Args:
            q: (..., dof) joint values.

        Returns:
            (..., 4, 4) homogeneous transforms of the end-effector link in the root frame,
            in q's dtype and device.
        """
        q = self.check_q(q)
        return self._serial_fk(q.reshape(-1, self.dof)).reshape(*q.shape[:-1], 4, 4)

    def fk(self, q: torch.Tensor) -> torch.Tensor:
        """End-effector positions.

        Args:
            q: (..., dof) joint values.

        Returns:
            (..., 3) positions in metres, in q's dtype and device.
        """
        return self.fk_pose(q)[..., :3, 3]

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """Geometric Jacobian of the end effector in the root frame.

        Args:
            q: (..., dof) joint values.

        Returns:
            (..., 6, dof): rows 0-2 the linear velocity of the end-effector origin, rows 3-5
            the angular velocity, both in root-frame coordinates, per unit joint velocity.
        """
        q = self.check_q(q)
        jac, _ = self.jacobian_and_pose(q.reshape(-1, self.dof))
        return jac.reshape(*q.shape[:-1], 6, self.dof)

    def jacobian_and_pose(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 6, dof) Jacobians and (B, 4, 4) end-effector poses of (B, dof) q, one FK each.

        Not validated (the IK's inner loop calls it on its own iterates): ``q`` must be a
        finite floating tensor of shape (B, dof); :meth:`jacobian` and :meth:`fk_pose` check.
        """
        chain = self.chain(q.dtype, q.device)
        out = [chain.jacobian_tensor(block, ret_eef_pose=True) for block in q.split(_CHUNK)]
        jac, pose = torch.cat([j for j, _ in out]), torch.cat([p for _, p in out])
        if self._tail is not None:
            # The end effector sits at the fixed offset r from the last link's origin:
            # v_ee = v + omega x r for every joint column.
            tool = pose @ self._tail.to(q.dtype).to(q.device)
            offset = (tool[:, :3, 3] - pose[:, :3, 3]).unsqueeze(-1).expand_as(jac[:, 3:])
            jac = torch.cat([jac[:, :3] + torch.linalg.cross(jac[:, 3:], offset, dim=1),
                             jac[:, 3:]], dim=1)
            pose = tool
        return jac, pose

    def ik_solver(self, **options: Any) -> InverseKinematics:
        """An :class:`~motionlatent.kinematics.ik.InverseKinematics` over this robot with
        ``options`` (its constructor's keyword arguments), sharing one cache per robot."""
        if self._ik is None:
            self._ik = InverseKinematics(self)
        return self._ik.with_options(**options) if options else self._ik

    def ik(self, targets: torch.Tensor, **kwargs: Any) -> IKResult:
        """Batched IK with the paper's redundancy resolution: :func:`solve_ik` of this robot.

        ``kwargs`` are those of :class:`~motionlatent.kinematics.ik.InverseKinematics`
        (``default_q``, ``weights``, ``branch``, ``tol``, ``max_iters``, ``num_seeds``) and
        of its ``solve`` (``q0``, ``orientation``, ``trajectory``), which documents them.
        """
        return solve_ik(self, targets, **kwargs)
