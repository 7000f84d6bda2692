"""A person is a robot: a BVH hierarchy as a kinematic tree, its URDF and joint vector ``q``.

Each BVH joint becomes a chain of URDF joints through zero-length links, in the BVH
channel order, so that URDF forward kinematics reproduces BVH forward kinematics
(``T(t) @ R_c1 @ R_c2 @ R_c3`` per joint, see :mod:`motionlatent.data.bvh`):

* position channels become prismatic joints along x, y, z, except that constant position
  channels of non-root joints (the Bandai file stores every bone length as one) are folded
  into the fixed translation;
* every rotation channel becomes a revolute (URDF ``continuous``) joint about its axis;
* the first URDF joint of a BVH joint carries its offset (with the components that have
  prismatic joints zeroed: position channels replace the offset);
* the link after a BVH joint's last channel is named like the BVH joint, so frame names of
  the kinematic tree are BVH joint names; End Sites become fixed ``<joint>_end`` links.

URDF joint names are the BVH channel names, ``"<joint>.<channel>"``. The Robot works in
metres: offsets and prismatic joints are the file's units times ``units_to_metres``;
revolute joints are radians. :meth:`Skeleton.bvh_to_q` and :meth:`Skeleton.q_to_bvh_motion`
convert between BVH motion (T, C) and joint vectors (T, dof).

Notation: ``T`` frames, ``C`` BVH channels, ``J`` BVH joints, ``dof`` movable URDF joints.
"""

from __future__ import annotations

import copy
import logging
import math
import re
from dataclasses import dataclass
from functools import cached_property
from xml.sax.saxutils import quoteattr

import numpy as np
import pytorch_kinematics as pk
import torch

from motionlatent._checks import recursion_headroom
from motionlatent.data.bvh import BVH, ROTATION_CHANNELS, format_bvh, parse_bvh
from motionlatent.kinematics import Robot

logger = logging.getLogger(__name__)

__all__ = ["Skeleton", "ArmJoints", "find_hand", "arm_joints", "guess_units_to_metres",
           "UNITS_TO_METRES"]

#: Length units met in BVH files, in metres. CMU's ASF/AMC-derived files use
#: 1 unit = 1/0.45 inch (the ASF ``length 0.45`` with inches).
UNITS_TO_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}

# Span of a grown person's skeleton (the longest path between two leaves of the tree,
# roughly fingertip to toe), used to guess the units: the candidate unit that puts the
# span closest to this (on a log scale) wins. Neighbouring candidates differ by >= 2.2x.
_TYPICAL_SPAN_M = 1.8

_AXIS = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
# URDF requires limits on prismatic joints; a capture volume is far smaller than this.
_PRISMATIC_LIMIT_M = 1000.0


def _normalised(name: str) -> str:
    # "mixamorig:RightHand" -> "righthand", "Hand_R" -> "handr"
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def find_hand(bvh: BVH, side: str = "right") -> str:
    """Name of the hand (wrist) joint of one side, from the usual naming schemes.

    Recognises ``RightHand``, ``Hand_R``, ``R_Hand``, ``RightWrist``, ``Wrist_R``,
    ``rhand`` and the like (case, separators and a ``namespace:`` prefix are ignored); the
    first match in file order wins (the wrist, not the fingers).

    Raises:
        ValueError: for a side other than ``"right"``/``"left"``, or when no joint matches.
    """
    words = {"right": ("right", "r"), "left": ("left", "l")}
    if side not in words:
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    wanted = {f"{s}{p}" for s in words[side] for p in ("hand", "wrist")}
    wanted |= {f"{p}{s}" for s in words[side] for p in ("hand", "wrist")}
    for name in bvh.joint_names:
        if _normalised(name) in wanted:
            return name
    raise ValueError(f"no {side} hand joint found (looked for names like RightHand, Hand_R, "
                     f"RightWrist); joints: {bvh.joint_names}; pass the joint name explicitly")


def _rest_offsets(bvh: BVH) -> np.ndarray:
    """(J, 3) per-joint translation at rest: the offset, with position channels' values
    from the first frame (they replace the offset; constant for all but root joints)."""
    offsets = bvh.offsets.copy()
    for index, joint in enumerate(bvh.joints):
        cols = bvh.channel_slice(index)
        for channel, value in zip(joint.channels, bvh.motion[0, cols]):
            if channel.endswith("position"):
                offsets[index, _AXIS_INDEX[channel[0]]] = value
    offsets[0] = 0.0  # the root's translation is its motion, not a bone
    return offsets


def _ancestors(bvh: BVH, joint: int) -> list[int]:
    """``joint`` and its ancestors up to the root, nearest first."""
    chain = [joint]
    while bvh.joints[chain[-1]].parent >= 0:
        chain.append(bvh.joints[chain[-1]].parent)
    return chain


def _subtree(bvh: BVH, joint: int) -> list[int]:
    """``joint`` and all its descendants, in file order."""
    inside = {joint}
    for index, j in enumerate(bvh.joints):
        if j.parent in inside:
            inside.add(index)
    return sorted(inside)


def guess_units_to_metres(bvh: BVH) -> float:
    """Guess the file's length unit from the size of the skeleton.

    The span of the skeleton (the longest bone path between two leaves, End Sites
    included, fingertip to toe in a person) is compared with a grown person's (~1.8 m);
    the unit in :data:`UNITS_TO_METRES` that brings it closest (log scale) is returned and
    logged. Pass ``units_to_metres`` explicitly for anything but a grown person.
    """
    offsets = _rest_offsets(bvh)
    lengths = np.linalg.norm(offsets, axis=1)
    depth = np.zeros(len(bvh.joints))
    for index, joint in enumerate(bvh.joints):
        if joint.parent >= 0:
            depth[index] = depth[joint.parent] + lengths[index]
    # Leaves: joints with no children, extended by their End Site.
    has_child = np.zeros(len(bvh.joints), dtype=bool)
    has_child[[j.parent for j in bvh.joints if j.parent >= 0]] = True
    leaves = [(i, depth[i] + (np.linalg.norm(j.end_site) if j.end_site is not None else 0.0))
              for i, j in enumerate(bvh.joints) if not has_child[i]]
    span = 0.0
    for a, depth_a in leaves:
        up_a = _ancestors(bvh, a)
        for b, depth_b in leaves:
            common = next(x for x in _ancestors(bvh, b) if x in up_a)
            span = max(span, depth_a + depth_b - 2.0 * depth[common])
    if span <= 0.0:
        raise ValueError("cannot guess the units of a skeleton with zero size; pass "
                         "units_to_metres explicitly")
    unit, scale = min(UNITS_TO_METRES.items(),
                      key=lambda item: abs(math.log(span * item[1] / _TYPICAL_SPAN_M)))
    logger.info("skeleton span %.4g file units: guessing units '%s' (%.6g m per unit, span "
                "%.2f m)", span, unit, scale, span * scale)
    return scale


@dataclass(frozen=True)
class ArmJoints:
    """The joints of one arm, found from the hierarchy (indices into ``BVH.joints``).

    Attributes:
        hand: the wrist joint.
        elbow: the nearest ancestor of the hand at a different place (the forearm joint).
        shoulder: the nearest ancestor of the elbow at a different place (the upper arm).
        base: the chain's first joint below the branch shared with the other arm (the
            clavicle, ``RightShoulder`` / ``Shoulder_R``).
        joints: ``base`` and everything below it (the arm's joints, fingers included).
        upper_arm_length: shoulder to elbow at rest, file units.
        forearm_length: elbow to hand at rest, file units.
    """

    hand: int
    elbow: int
    shoulder: int
    base: int
    joints: tuple[int, ...]
    upper_arm_length: float
    forearm_length: float

    @property
    def length(self) -> float:
        """Shoulder to wrist with the elbow straight, file units."""
        return self.upper_arm_length + self.forearm_length


def arm_joints(bvh: BVH, hand: str | int, other_hand: str | int) -> ArmJoints:
    """Find elbow, shoulder and the arm's subtree above ``hand``.

    Args:
        bvh: the skeleton.
        hand: the arm's wrist joint (name or index).
        other_hand: the other wrist; the arm starts below the joint the two arms share.

    Raises:
        ValueError: if the arm has no elbow and shoulder (bones of zero length), or the two
            hands do not branch apart.
    """
    hand = bvh.joint_index(hand) if isinstance(hand, str) else hand
    other = bvh.joint_index(other_hand) if isinstance(other_hand, str) else other_hand
    offsets = _rest_offsets(bvh)

    def nearest_displaced(joint: int) -> tuple[int, float]:
        # Walk up accumulating offsets until the ancestor sits somewhere else at rest; this
        # skips the zero-length helper joints CMU puts between bones.
        translation = np.zeros(3)
        current = joint
        while bvh.joints[current].parent >= 0:
            translation = translation + offsets[current]
            current = bvh.joints[current].parent
            if np.linalg.norm(translation) > 0.0:
                return current, float(np.linalg.norm(translation))
        raise ValueError(f"joint {bvh.joints[joint].name!r} has no ancestor at a distance: "
                         "cannot find the arm's elbow and shoulder")

    elbow, forearm = nearest_displaced(hand)
    shoulder, upper_arm = nearest_displaced(elbow)
    up_other = set(_ancestors(bvh, other))
    chain = _ancestors(bvh, hand)
    branch = next((k for k, j in enumerate(chain) if j in up_other), None)
    if branch is None or branch == 0:
        raise ValueError(f"hands {bvh.joints[hand].name!r} and {bvh.joints[other].name!r} do "
                         "not branch apart in the hierarchy")
    base = chain[branch - 1]
    if base not in _ancestors(bvh, shoulder):
        raise ValueError(f"the arm of {bvh.joints[hand].name!r} branches below its shoulder "
                         f"{bvh.joints[shoulder].name!r}")
    return ArmJoints(hand, elbow, shoulder, base, tuple(_subtree(bvh, base)), upper_arm,
                     forearm)


class Skeleton:
    """A BVH skeleton as a kinematic tree: URDF, batched FK, and BVH motion <-> ``q``.

    Args:
        bvh: the skeleton and a reference motion: constant channels are found on it, and
            folded channels take its first frame's values when mapping ``q`` back.
        end_effector: BVH joint used as the Robot's end effector; default: the right hand
            (:func:`find_hand`).
        units_to_metres: length of one file unit in metres; default: guessed from the
            skeleton's size (:func:`guess_units_to_metres`).
        constant_tol: position channels of non-root joints whose range over the reference
            motion is at most this (file units) are folded into the fixed offsets.
        name: the robot's name (default ``"bvh_<root joint>"``).

    Attributes:
        bvh: the reference BVH.
        end_effector: the end effector's BVH joint name.
        units_to_metres: metres per file unit.
        q_names: (dof,) URDF joint names, ``"<joint>.<channel>"``, in BVH channel order.
        q_channels: (dof,) index of the BVH motion column behind each entry of ``q``.
        urdf: the generated URDF text (metres, radians).
    """

    def __init__(self, bvh: BVH, *, end_effector: str | None = None,
                 units_to_metres: float | None = None, constant_tol: float = 1e-8,
                 name: str | None = None):
        if not isinstance(bvh, BVH):
            raise TypeError(f"bvh must be a motionlatent.data.BVH, got {type(bvh).__name__}")
        self.bvh = bvh
        self.end_effector = find_hand(bvh, "right") if end_effector is None else end_effector
        bvh.joint_index(self.end_effector)  # KeyError naming the joints if unknown
        if units_to_metres is None:
            units_to_metres = guess_units_to_metres(bvh)
        if not (math.isfinite(units_to_metres) and units_to_metres > 0):
            raise ValueError(f"units_to_metres must be a positive number, got {units_to_metres}")
        self.units_to_metres = float(units_to_metres)
        self.name = name or f"bvh_{bvh.joints[0].name}"

        constant = bvh.constant_channels(constant_tol)
        is_root = bvh.channel_joint == 0
        self._folded = bvh.position_mask & constant & ~is_root
        self.q_channels = np.flatnonzero(~self._folded)
        self.q_names = [bvh.channel_names[c] for c in self.q_channels]
        self._origins: dict[str, np.ndarray] = {}
        self.urdf = self._make_urdf()
        self._chains: dict[tuple[torch.dtype, torch.device], pk.Chain] = {}
        logger.info("skeleton %s: %d joints, %d channels -> %d dof (%d constant position "
                    "channels folded into offsets), end effector %s", self.name,
                    len(bvh.joints), bvh.num_channels, self.dof, int(self._folded.sum()),
                    self.end_effector)

    # ------------------------------------------------------------------------------ URDF
    @property
    def dof(self) -> int:
        """Number of movable joints (entries of ``q``)."""
        return len(self.q_channels)

    @property
    def joint_names(self) -> list[str]:
        """BVH joint names; also the tree's frame (link) names."""
        return self.bvh.joint_names

    def _translation(self, joint: int) -> tuple[np.ndarray, list[str]]:
        """Fixed translation (metres) and the prismatic channels of one BVH joint."""
        joint_def = self.bvh.joints[joint]
        cols = self.bvh.channel_slice(joint)
        translation = joint_def.offset.copy()
        prismatic = []
        for k, channel in enumerate(joint_def.channels):
            if not channel.endswith("position"):
                continue
            axis = _AXIS_INDEX[channel[0]]
            if self._folded[cols.start + k]:
                translation[axis] = self.bvh.motion[0, cols.start + k]
            else:
                translation[axis] = 0.0
                prismatic.append(channel)
        return translation * self.units_to_metres, prismatic

    def _make_urdf(self) -> str:
        names = set(self.bvh.joint_names)
        base = "world"
        while base in names:
            base = f"{base}_"
        links = [base]
        joints = []

        def joint_xml(name: str, kind: str, parent: str, child: str, xyz: np.ndarray,
                      axis: tuple[float, float, float] | None) -> str:
            self._origins[name] = xyz
            xml = [f"  <joint name={quoteattr(name)} type=\"{kind}\">",
                   f"    <parent link={quoteattr(parent)}/>",
                   f"    <child link={quoteattr(child)}/>",
                   f"    <origin xyz=\"{' '.join(repr(float(v)) for v in xyz)}\" rpy=\"0 0 0\"/>"]
            if axis is not None:
                xml.append(f"    <axis xyz=\"{' '.join(repr(v) for v in axis)}\"/>")
            if kind == "prismatic":
                xml.append(f"    <limit lower=\"{-_PRISMATIC_LIMIT_M!r}\" "
                           f"upper=\"{_PRISMATIC_LIMIT_M!r}\" effort=\"0\" velocity=\"0\"/>")
            xml.append("  </joint>")
            return "\n".join(xml)

        for index, joint in enumerate(self.bvh.joints):
            parent = base if joint.parent < 0 else self.bvh.joints[joint.parent].name
            translation, prismatic = self._translation(index)
            movable = prismatic + [c for c in joint.channels if c in ROTATION_CHANNELS]
            if not movable:
                joints.append(joint_xml(f"{joint.name}.fixed", "fixed", parent, joint.name,
                                        translation, None))
                links.append(joint.name)
            for k, channel in enumerate(movable):
                child = joint.name if k == len(movable) - 1 else f"{joint.name}.{channel}"
                kind = "prismatic" if channel.endswith("position") else "continuous"
                xyz = translation if k == 0 else np.zeros(3)
                joints.append(joint_xml(f"{joint.name}.{channel}", kind, parent, child, xyz,
                                        _AXIS[channel[0]]))
                links.append(child)
                parent = child
            if joint.end_site is not None:
                end = f"{joint.name}_end"
                if end in names:
                    raise ValueError(f"BVH joint name {end!r} collides with the End Site link "
                                     f"of {joint.name!r}")
                joints.append(joint_xml(f"{end}.fixed", "fixed", joint.name, end,
                                        joint.end_site * self.units_to_metres, None))
                links.append(end)
        if len(set(links)) != len(links):
            raise ValueError("BVH joint names collide with generated link names "
                             "('<joint>.<channel>'); rename the joints")
        body = "\n".join([f"  <link name={quoteattr(link)}/>" for link in links] + joints)
        return f"<?xml version=\"1.0\"?>\n<robot name={quoteattr(self.name)}>\n{body}\n</robot>\n"

    # ------------------------------------------------------------------- motion <-> q
    def bvh_to_q(self, motion: BVH | np.ndarray | torch.Tensor) -> torch.Tensor:
        """BVH motion to joint vectors.

        Args:
            motion: a :class:`BVH` with this hierarchy, or its motion (..., T, C) as numpy or
                torch (radians, file units).

        Returns:
            q: (..., T, dof) float64 (or the input tensor's dtype/device): prismatic entries
            in metres, revolute ones in radians, ordered as :attr:`q_names`.
        """
        if isinstance(motion, BVH):
            if motion.num_channels != self.bvh.num_channels:
                raise ValueError(f"BVH has {motion.num_channels} channels, the skeleton "
                                 f"{self.bvh.num_channels}")
            motion = motion.motion
        values = torch.as_tensor(motion) if isinstance(motion, torch.Tensor) else (
            torch.as_tensor(np.array(motion, dtype=np.float64)))
        if values.shape[-1:] != (self.bvh.num_channels,):
            raise ValueError(f"motion must have shape (..., T, {self.bvh.num_channels}), got "
                             f"{tuple(values.shape)}")
        q = values[..., torch.as_tensor(self.q_channels, device=values.device)]
        return q * self._q_scale(q)

    def q_to_bvh_motion(self, q: torch.Tensor) -> np.ndarray:
        """Joint vectors back to BVH motion (the inverse of :meth:`bvh_to_q`).

        Args:
            q: (T, dof) joint vectors (metres, radians).

        Returns:
            (T, C) float64 numpy motion for :meth:`BVH.with_motion`; folded channels take the
            reference motion's first-frame values.
        """
        q = self._check_q(q)
        if q.ndim != 2:
            raise ValueError(f"q must have shape (T, {self.dof}), got {tuple(q.shape)}")
        values = (q / self._q_scale(q)).detach().cpu().to(torch.float64).numpy()
        motion = np.repeat(self.bvh.motion[:1], len(values), axis=0)
        motion[:, self.q_channels] = values
        return motion

    @cached_property
    def chain_index(self) -> np.ndarray:
        """(robot dof,) entries of ``q`` on the path from the root to the end effector, in
        order: the joints of :attr:`robot` (a serial chain)."""
        path = set(_ancestors(self.bvh, self.bvh.joint_index(self.end_effector)))
        return np.array([k for k, c in enumerate(self.q_channels)
                         if self.bvh.channel_joint[c] in path])

    def robot_q(self, q: torch.Tensor) -> torch.Tensor:
        """The :attr:`robot`'s joint vector (..., robot dof) from the skeleton's (..., dof)."""
        q = self._check_q(q)
        return q[..., torch.as_tensor(self.chain_index, device=q.device)]

    def _q_scale(self, q: torch.Tensor) -> torch.Tensor:
        scale = np.where(self.bvh.position_mask[self.q_channels], self.units_to_metres, 1.0)
        return torch.as_tensor(scale, dtype=q.dtype, device=q.device)

    def _check_q(self, q: torch.Tensor) -> torch.Tensor:
        if not isinstance(q, torch.Tensor):
            raise TypeError(f"q must be a torch.Tensor, got {type(q).__name__}")
        if q.shape[-1:] != (self.dof,):
            raise ValueError(f"q must have shape (..., {self.dof}), got {tuple(q.shape)}")
        if not torch.isfinite(q).all():
            raise ValueError("q has NaN or inf entries")
        return q

    # ------------------------------------------------------------------ export / rebuild
    def to_dict(self) -> dict:
        """Plain data that :meth:`from_dict` rebuilds this skeleton from (same URDF, same
        ``q`` layout, same BVH output), without the take: an exported latent space carries
        it (``metadata["skeleton"]``).

        Keys: ``bvh`` (the hierarchy with two frames: frame 0 is the reference's first frame,
        which fixes the folded channels; frame 1 adds one unit to every position channel
        that is not folded, so that rebuilding folds exactly the same channels),
        ``end_effector``, ``units_to_metres``, ``name``.
        """
        first = self.bvh.motion[:1]
        marked = first.copy()
        marked[0, self.bvh.position_mask & ~self._folded] += 1.0
        reference = self.bvh.with_motion(np.concatenate([first, marked]))
        return {"bvh": format_bvh(reference), "end_effector": self.end_effector,
                "units_to_metres": self.units_to_metres, "name": self.name}

    @classmethod
    def from_dict(cls, data: dict) -> Skeleton:
        """The skeleton :meth:`to_dict` describes.

        Raises:
            ValueError: if ``data`` lacks a key or its BVH text is malformed.
        """
        missing = {"bvh", "end_effector", "units_to_metres", "name"} - set(data)
        if missing:
            raise ValueError(f"skeleton description lacks {sorted(missing)}")
        bvh = parse_bvh(data["bvh"], unwrap=False, source="<exported skeleton>")
        return cls(bvh, end_effector=data["end_effector"],
                   units_to_metres=float(data["units_to_metres"]), name=data["name"])

    # ------------------------------------------------------------------------------- FK
    def _chain(self, dtype: torch.dtype, device: torch.device) -> pk.Chain:
        exact_key = (torch.float64, torch.device("cpu"))
        key = (dtype, torch.device(device))
        # pytorch-kinematics builds, copies and converts its tree recursively, once per level.
        depth = len(self.bvh.joints) + self.bvh.num_channels  # a URDF joint per channel
        with recursion_headroom(depth, f"skeleton {self.name!r}"):
            if exact_key not in self._chains:
                self._chains[exact_key] = _exact_chain(self.urdf, self._origins)
            if key not in self._chains:
                self._chains[key] = copy.deepcopy(self._chains[exact_key]).to(dtype=dtype,
                                                                              device=device)
        return self._chains[key]

    def joint_positions(self, q: torch.Tensor) -> torch.Tensor:
        """World positions of all BVH joints.

        Args:
            q: (..., dof) joint vectors.

        Returns:
            (..., J, 3) positions in metres, joints in BVH file order; same dtype/device as q.
        """
        q = self._check_q(q)
        chain = self._chain(q.dtype, q.device)
        flat = q.reshape(-1, self.dof)
        frames = chain.forward_kinematics_tensor(flat, analytical_grad=False)
        index = torch.as_tensor([chain.frame_to_idx[n] for n in self.joint_names],
                                device=q.device)
        positions = frames[index, :, :3, 3].transpose(0, 1)
        return positions.reshape(*q.shape[:-1], len(self.joint_names), 3)

    @cached_property
    def robot(self) -> Robot:
        """The skeleton as a :class:`motionlatent.kinematics.Robot`: the serial chain from
        the root to the end effector (joints ``q_names[chain_index]``, see :meth:`robot_q`),
        for batched FK, Jacobian and IK of the hand."""
        return Robot.from_urdf_string(self.urdf, end_effector=self.end_effector, name=self.name)


def _exact_chain(urdf: str, origins: dict[str, np.ndarray]) -> pk.Chain:
    """A float64 pytorch-kinematics chain of ``urdf`` with exactly these joint origins.

    pytorch-kinematics' URDF loader rounds origins to float32 (~1e-8 m errors); the origins
    of the generated URDF are pure translations (rpy = 0), set again here in float64.
    """
    chain = pk.build_chain_from_urdf(urdf)
    stack = [chain._root]
    while stack:
        frame = stack.pop()
        if frame.joint.name in origins:
            frame.joint.offset = pk.Transform3d(
                pos=torch.tensor(origins[frame.joint.name], dtype=torch.float64),
                dtype=torch.float64)
        frame.link.offset = None
        frame.joint.axis = frame.joint.axis.to(torch.float64)
        stack.extend(frame.children)
    return pk.Chain(chain._root, dtype=torch.float64)
