"""Biovision hierarchy (BVH) motion files: a small reader and writer.

A BVH file has two parts. ``HIERARCHY`` is a tree of joints, each with an ``OFFSET`` (its
position in the parent's frame at rest), a ``CHANNELS`` list (any of ``Xposition
Yposition Zposition Xrotation Yrotation Zrotation``, in any order) and optional ``End
Site`` leaves. ``MOTION`` gives the number of frames, the frame time in seconds and one
line of channel values per frame, in the order the channels appear in the hierarchy.

Conventions, as BVH viewers use them (Biovision's format notes; Blender's importer;
Holden et al.'s ``BVH.py``):

* A joint's local transform is ``T(t) @ R``: the translation ``t`` is the ``OFFSET``,
  with each component that has a position channel replaced by that channel's value; the
  rotation is the product of the rotation channels in the order listed, as intrinsic
  rotations: ``CHANNELS 3 Zrotation Yrotation Xrotation`` means ``R = Rz @ Ry @ Rx``.
* Angles are degrees in the file. :class:`BVH` holds them in radians, unwrapped over time
  (``np.unwrap`` per rotation channel), so that a channel that crosses +-180 degrees, or
  whose Euler decomposition flips near gimbal lock, has no 360-degree jump between frames.
  The pose is unchanged by unwrapping: each angle moves by a multiple of 2*pi.
* Positions stay in the file's units (centimetres, CMU units, ...); the file does not say
  which, see :func:`motionlatent.data.skeleton.guess_units_to_metres`.
* Joint names are single tokens (no spaces), one ``ROOT`` per file.

The writer prints every number with Python's shortest round-trip representation, so that
``read_bvh(write_bvh(b))`` reproduces ``b`` to the last bit of the degrees (radians to one
rounding of the degree/radian conversion, ~1e-16 relative).
"""

from __future__ import annotations

import gzip
import logging
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from motionlatent._io import decode_text, read_text, write_text

logger = logging.getLogger(__name__)

__all__ = ["BVH", "BVHJoint", "read_bvh", "write_bvh", "parse_bvh", "format_bvh",
           "euler_to_matrix", "matrix_to_euler"]

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_LOWER = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}
#: A frame count longer than this cannot match the frame lines of any file that fits in
#: memory (and Python refuses to convert integers of more than 4300 digits).
_MAX_FRAME_DIGITS = 12


@dataclass(frozen=True)
class BVHJoint:
    """One joint of a BVH hierarchy.

    Attributes:
        name: the joint's name, unique in the file.
        parent: index of the parent joint in :attr:`BVH.joints`, -1 for the root.
        offset: (3,) position of the joint in its parent's frame at rest, file units.
        channels: the joint's channel names in file order, e.g.
            ``("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")``.
        end_site: (3,) offset of the ``End Site`` below this joint, or ``None``.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    end_site: np.ndarray | None = None


@dataclass(frozen=True)
class BVH:
    """A BVH skeleton and its motion.

    Attributes:
        joints: the joints in file order (depth first); a parent precedes its children.
        motion: (T, C) float64 channel values per frame, in file channel order; rotations in
            radians (unwrapped over time by :func:`read_bvh`), positions in file units.
        frame_time: seconds between frames.
    """

    joints: tuple[BVHJoint, ...]
    motion: np.ndarray
    frame_time: float
    _channel_joint: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.joints:
            raise ValueError("BVH needs at least one joint")
        motion = np.array(self.motion, dtype=np.float64)  # a copy: it is made read-only
        num_channels = sum(len(j.channels) for j in self.joints)
        if motion.ndim != 2 or motion.shape[1] != num_channels:
            raise ValueError(
                f"BVH motion must have shape (T, {num_channels}) for this hierarchy, "
                f"got {tuple(motion.shape)}"
            )
        if not np.isfinite(motion).all():
            bad = np.argwhere(~np.isfinite(motion))[0]
            raise ValueError(f"BVH motion has a non-finite value at frame {bad[0]}, "
                             f"channel {bad[1]}")
        if not (math.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"BVH frame_time must be a positive number, got {self.frame_time}")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"BVH joint names must be unique, repeated: {dupes}")
        for i, j in enumerate(self.joints):
            if not -1 <= j.parent < i or (j.parent == -1) != (i == 0):
                raise ValueError(f"BVH joint {j.name!r}: parent index {j.parent} must point to "
                                 "an earlier joint (and only joint 0 is the root)")
        motion.setflags(write=False)
        object.__setattr__(self, "motion", motion)
        object.__setattr__(self, "_channel_joint", np.repeat(
            np.arange(len(self.joints)), [len(j.channels) for j in self.joints]))

    # ----------------------------------------------------------------------------- shape
    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return self.motion.shape[0]

    @property
    def num_channels(self) -> int:
        """Number of channels C."""
        return self.motion.shape[1]

    @property
    def joint_names(self) -> list[str]:
        """Joint names in file order."""
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        """(J,) parent index per joint, -1 for the root."""
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> np.ndarray:
        """(J, 3) rest offsets in file units."""
        return np.stack([j.offset for j in self.joints])

    # -------------------------------------------------------------------------- channels
    @property
    def channel_names(self) -> list[str]:
        """``"<joint>.<channel>"`` per motion column, e.g. ``"RightArm.Zrotation"``."""
        return [f"{j.name}.{c}" for j in self.joints for c in j.channels]

    @property
    def channel_joint(self) -> np.ndarray:
        """(C,) index of the joint that owns each motion column."""
        return self._channel_joint

    @property
    def rotation_mask(self) -> np.ndarray:
        """(C,) True for rotation channels (radians in :attr:`motion`)."""
        return np.array([c in ROTATION_CHANNELS for j in self.joints for c in j.channels])

    @property
    def position_mask(self) -> np.ndarray:
        """(C,) True for position channels (file units in :attr:`motion`)."""
        return ~self.rotation_mask

    def joint_index(self, name: str) -> int:
        """Index of the joint called ``name``; ``KeyError`` naming the known joints if absent."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"BVH has no joint {name!r}; joints: {self.joint_names}") from None

    def channel_slice(self, joint: int | str) -> slice:
        """Motion columns of one joint (by index or name)."""
        index = self.joint_index(joint) if isinstance(joint, str) else joint
        start = sum(len(j.channels) for j in self.joints[:index])
        return slice(start, start + len(self.joints[index].channels))

    def children(self, joint: int) -> list[int]:
        """Indices of the direct children of ``joint``."""
        return [i for i, j in enumerate(self.joints) if j.parent == joint]

    def constant_channels(self, tol: float = 1e-8, frames: slice | np.ndarray | None = None
                          ) -> np.ndarray:
        """Channels whose value does not change over the motion.

        Args:
            tol: a channel is constant when ``max - min <= tol`` (radians for rotations, file
                units for positions).
            frames: restrict the test to these frames (a slice or index array); all frames
                by default.

        Returns:
            (C,) bool mask, True for constant channels.
        """
        if tol < 0:
            raise ValueError(f"tol must be >= 0, got {tol}")
        values = self.motion if frames is None else self.motion[frames]
        if values.shape[0] == 0:
            raise ValueError("constant_channels needs at least one frame")
        return np.ptp(values, axis=0) <= tol

    def with_motion(self, motion: np.ndarray) -> BVH:
        """The same hierarchy and frame time with another motion (T', C), e.g. a generated one."""
        return replace(self, motion=motion)

    def motion_degrees(self) -> np.ndarray:
        """(T, C) motion as stored in a file: rotations in degrees, positions in file units."""
        out = self.motion.copy()
        rot = self.rotation_mask
        out[:, rot] = np.rad2deg(out[:, rot])
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BVH):
            return NotImplemented
        return (self.frame_time == other.frame_time
                and np.array_equal(self.motion, other.motion)
                and len(self.joints) == len(other.joints)
                and all(_joints_equal(a, b) for a, b in zip(self.joints, other.joints)))

    __hash__ = None  # type: ignore[assignment]


def _joints_equal(a: BVHJoint, b: BVHJoint) -> bool:
    same_end = (a.end_site is None and b.end_site is None) or (
        a.end_site is not None and b.end_site is not None and np.array_equal(a.end_site,
                                                                             b.end_site))
    return (a.name == b.name and a.parent == b.parent and a.channels == b.channels
            and np.array_equal(a.offset, b.offset) and same_end)


# ----------------------------------------------------------------------- Euler angles
def _axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation by ``angle`` (radians, any shape) about ``axis`` (X, Y or Z)."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    rows = {"X": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
            "Y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
            "Z": ((c, -s, zero), (s, c, zero), (zero, zero, one))}[axis]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def _check_order(order: str) -> str:
    if len(order) != 3 or set(order) != {"X", "Y", "Z"}:
        raise ValueError(f"Euler order must be a permutation of 'XYZ' (the joint's rotation "
                         f"channels in file order, e.g. 'ZYX'), got {order!r}")
    return order


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """``(..., 3, 3)`` rotation of BVH Euler ``angles (..., 3)`` (radians, in ``order``).

    The BVH convention (module docstring): ``order = "ZYX"`` is ``Rz @ Ry @ Rx``, the
    channels' rotations in file order, intrinsic. A matrix does not see whole turns, nor
    gimbal lock: near it Euler angles swing through large, compensating ranges while the
    pose barely moves, and averaging such angles across movements gives poses none of
    them had.
    """
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1:] != (3,):
        raise ValueError(f"angles must have shape (..., 3), got {angles.shape}")
    order = _check_order(order)
    out = _axis_rotation(order[0], angles[..., 0])
    for k in (1, 2):
        out = out @ _axis_rotation(order[k], angles[..., k])
    return out


def matrix_to_euler(matrices: np.ndarray, order: str | Sequence[str],
                    reference: np.ndarray | None = None) -> np.ndarray:
    """Continuous BVH Euler angles of a sequence of rotations.

    Every rotation has two Euler decompositions in a Tait-Bryan order,
    ``(a, b, c)`` and ``(a + pi, pi - b, c + pi)``, each up to whole turns per angle. Frame
    ``t`` takes the one (and the turns) nearest frame ``t - 1`` in summed squared angle,
    frame 0 the one nearest ``reference`` (default: the principal decomposition), so the
    sequence has no jump of a turn or of a flip between decompositions: the inverse of
    :func:`euler_to_matrix` for a movement that was continuous in its angles. Matrices
    that are not quite rotations (an average of rotations) are first replaced by the
    nearest rotation (SVD, Frobenius norm).

    Args:
        matrices: ``(T, 3, 3)`` one joint's rotations, or ``(T, K, 3, 3)`` K joints'.
        order: the joint's rotation channels in file order (``"ZYX"``), or one per joint.
        reference: ``(3,)`` or ``(K, 3)`` angles (radians) the first frame starts near.

    Returns:
        ``(T, 3)`` or ``(T, K, 3)`` angles, radians.
    """
    from scipy.spatial.transform import Rotation

    matrices = np.asarray(matrices, dtype=np.float64)
    single = matrices.ndim == 3
    if single:
        matrices = matrices[:, None]
    if matrices.ndim != 4 or matrices.shape[2:] != (3, 3):
        raise ValueError(f"matrices must have shape (T, 3, 3) or (T, K, 3, 3), got "
                         f"{matrices.shape}")
    orders = [order] if isinstance(order, str) else list(order)
    if len(orders) != matrices.shape[1]:
        raise ValueError(f"{len(orders)} Euler orders for {matrices.shape[1]} joints")
    u, _, vt = np.linalg.svd(matrices)
    u[..., -1] *= np.sign(np.linalg.det(u @ vt))[..., None]
    rotations = u @ vt
    with warnings.catch_warnings():  # exactly at gimbal lock one solution is as good
        warnings.simplefilter("ignore", UserWarning)
        first = np.stack([Rotation.from_matrix(rotations[:, k]).as_euler(_check_order(o))
                          for k, o in enumerate(orders)], axis=1)  # upper case: intrinsic
    second = first + np.array([np.pi, 0.0, np.pi])
    second[..., 1] = np.pi - first[..., 1]
    out = np.empty_like(first)
    previous = first[0] if reference is None else np.broadcast_to(
        np.asarray(reference, dtype=np.float64), first.shape[1:])
    for t in range(len(first)):
        a = first[t] + 2 * np.pi * np.round((previous - first[t]) / (2 * np.pi))
        b = second[t] + 2 * np.pi * np.round((previous - second[t]) / (2 * np.pi))
        nearer_a = ((a - previous) ** 2).sum(-1) <= ((b - previous) ** 2).sum(-1)
        out[t] = previous = np.where(nearer_a[:, None], a, b)
    return out[:, 0] if single else out


# ----------------------------------------------------------------------------- reading
class _Tokens:
    """Whitespace tokens of the hierarchy with their 1-based line numbers, for messages."""

    def __init__(self, lines: Sequence[str], source: str):
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0
        self.source = source

    def error(self, message: str, line: int | None = None) -> ValueError:
        if line is None:
            line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return ValueError(f"{self.source}, line {line}: {message}")

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"unexpected end of file, expected {what}")
        item = self.items[self.pos]
        self.pos += 1
        return item

    def expect(self, word: str, context: str) -> int:
        tok, line = self.next(f"{word!r} ({context})")
        if tok.upper() != word.upper():
            raise self.error(f"expected {word!r} ({context}), got {tok!r}", line)
        return line

    def number(self, context: str) -> float:
        tok, line = self.next(f"a number ({context})")
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"expected a number ({context}), got {tok!r}", line) from None
        if not math.isfinite(value):
            raise self.error(f"non-finite number {tok!r} ({context})", line)
        return value

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None


def _parse_hierarchy(tokens: _Tokens, root: str) -> list[BVHJoint]:
    """The joints below ``ROOT <root>``, depth first, read with an explicit stack.

    No recursion: a hierarchy thousands of joints deep parses like a shallow one.
    """
    joints: list[BVHJoint] = []
    open_joints: list[int] = []  # indices of the joints whose '}' is still to come

    def begin(name: str, parent: int) -> None:
        tokens.expect("{", f"after joint {name!r}")
        tokens.expect("OFFSET", f"joint {name!r}")
        offset = np.array([tokens.number(f"OFFSET of joint {name!r}") for _ in range(3)])
        joints.append(BVHJoint(name, parent, offset, _parse_channels(tokens, name)))
        open_joints.append(len(joints) - 1)

    begin(root, -1)
    while open_joints:
        index = open_joints[-1]
        name = joints[index].name
        tok, line = tokens.next(f"JOINT, End Site or '}}' in joint {name!r}")
        upper = tok.upper()
        if upper == "}":
            open_joints.pop()
        elif upper == "JOINT":
            child, _ = tokens.next("a joint name after JOINT")
            begin(child, index)
        elif upper == "END":
            tokens.expect("Site", f"End Site of joint {name!r}")
            tokens.expect("{", f"End Site of joint {name!r}")
            tokens.expect("OFFSET", f"End Site of joint {name!r}")
            end = np.array([tokens.number(f"End Site OFFSET of joint {name!r}")
                            for _ in range(3)])
            tokens.expect("}", f"closing End Site of joint {name!r}")
            if joints[index].end_site is not None:
                raise tokens.error(f"joint {name!r} has more than one End Site", line)
            joints[index] = replace(joints[index], end_site=end)
        else:
            raise tokens.error(f"joint {name!r}: expected JOINT, End Site or '}}', got {tok!r}",
                               line)
    return joints


def _parse_channels(tokens: _Tokens, name: str) -> tuple[str, ...]:
    """The optional ``CHANNELS n name...`` line of joint ``name``."""
    if (tokens.peek() or "").upper() != "CHANNELS":
        return ()
    tokens.next("CHANNELS")
    count_tok, line = tokens.next(f"channel count of joint {name!r}")
    if not count_tok.isdigit() or len(count_tok) > 1 or int(count_tok) > 6:
        raise tokens.error(f"joint {name!r}: CHANNELS count must be a whole number from 0 "
                           f"to 6, got {count_tok!r}", line)
    names = []
    for _ in range(int(count_tok)):
        tok, line = tokens.next(f"a channel name of joint {name!r}")
        if tok.lower() not in _CHANNEL_BY_LOWER:
            raise tokens.error(
                f"joint {name!r}: CHANNELS {count_tok} lists {tok!r}, which is not a channel "
                f"name (expected {count_tok} of {POSITION_CHANNELS + ROTATION_CHANNELS})",
                line)
        names.append(_CHANNEL_BY_LOWER[tok.lower()])
    if len(set(names)) != len(names):
        raise tokens.error(f"joint {name!r}: repeated channel in {names}", line)
    return tuple(names)


def _header_value(line: str, key: str, source: str, number: int) -> str:
    head, _, value = line.partition(":")
    if head.strip().lower() != key.lower() or not value.strip():
        raise ValueError(f"{source}, line {number}: expected '{key}: <value>', got "
                         f"{line.strip()!r}")
    return value.strip()


def parse_bvh(text: str, *, unwrap: bool = True, source: str = "<string>") -> BVH:
    """Parse the text of a BVH file.

    Args:
        text: the whole file.
        unwrap: unwrap each rotation channel over time (``np.unwrap``, period 2*pi), so
            consecutive frames never differ by more than pi; the poses are unchanged.
        source: a name for error messages (the file path).

    Returns:
        The :class:`BVH` (rotations in radians, positions in file units).

    Raises:
        ValueError: on a malformed file; the message names the line and, in the hierarchy,
            the joint.
    """
    lines = text.splitlines()
    motion_line = next((n for n, line in enumerate(lines) if line.strip().upper() == "MOTION"),
                       None)
    if motion_line is None:
        raise ValueError(f"{source}: no MOTION section")
    tokens = _Tokens(lines[:motion_line], source)
    tokens.expect("HIERARCHY", "the file must start with HIERARCHY")
    tokens.expect("ROOT", "the hierarchy must start with ROOT")
    root, _ = tokens.next("the root joint's name")
    joints = _parse_hierarchy(tokens, root)
    if tokens.peek() is not None:
        tok, line = tokens.next("end of hierarchy")
        raise tokens.error(f"unexpected {tok!r} after the root joint {root!r} (only one ROOT "
                           "is supported)", line)

    rest = [(n + 1, line) for n, line in enumerate(lines) if n > motion_line and line.strip()]
    if len(rest) < 2:
        raise ValueError(f"{source}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    num_frames_text = _header_value(rest[0][1], "Frames", source, rest[0][0])
    if not num_frames_text.isdigit() or len(num_frames_text) > _MAX_FRAME_DIGITS:
        shown = (num_frames_text if len(num_frames_text) <= 40
                 else f"{num_frames_text[:20]}... ({len(num_frames_text)} characters)")
        raise ValueError(f"{source}, line {rest[0][0]}: Frames must be a whole number of at "
                         f"most {_MAX_FRAME_DIGITS} digits, got {shown!r}")
    num_frames = int(num_frames_text)
    frame_time_text = _header_value(rest[1][1], "Frame Time", source, rest[1][0])
    try:
        frame_time = float(frame_time_text)
    except ValueError:
        raise ValueError(f"{source}, line {rest[1][0]}: Frame Time must be a number, got "
                         f"{frame_time_text!r}") from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"{source}, line {rest[1][0]}: Frame Time must be > 0, got {frame_time}")

    frame_lines = rest[2:]
    if len(frame_lines) != num_frames:
        raise ValueError(f"{source}: header says Frames: {num_frames} but {len(frame_lines)} "
                         "frame lines follow")
    num_channels = sum(len(j.channels) for j in joints)
    rows = [line.split() for _, line in frame_lines]
    for (number, _), row in zip(frame_lines, rows):
        if len(row) != num_channels:
            raise ValueError(f"{source}, line {number}: expected {num_channels} channel values "
                             f"(the hierarchy's channel count), got {len(row)}")
    try:
        motion = np.array(rows, dtype=np.float64).reshape(num_frames, num_channels)
    except ValueError:
        for (number, _), row in zip(frame_lines, rows):
            for tok in row:
                try:
                    float(tok)
                except ValueError:
                    raise ValueError(f"{source}, line {number}: {tok!r} is not a number") from None
        raise
    if not np.isfinite(motion).all():
        row = int(np.argwhere(~np.isfinite(motion))[0, 0])
        raise ValueError(f"{source}, line {frame_lines[row][0]}: non-finite channel value")

    bvh = BVH(tuple(joints), motion, frame_time)
    rot = bvh.rotation_mask
    radians = motion.copy()
    radians[:, rot] = np.deg2rad(motion[:, rot])
    if unwrap and num_frames > 1:
        unwrapped = np.unwrap(radians[:, rot], axis=0)
        jumps = np.any(unwrapped != radians[:, rot], axis=0)
        if jumps.any():
            names = np.array(bvh.channel_names)[rot][jumps]
            logger.info("%s: unwrapped 360-degree jumps in %d rotation channels: %s", source,
                        int(jumps.sum()), ", ".join(names))
        radians[:, rot] = unwrapped
    return bvh.with_motion(radians)


def read_bvh(path: str | os.PathLike, *, unwrap: bool = True) -> BVH:
    """Read a BVH file, plain or gzip-compressed (``.bvh.gz``); see :func:`parse_bvh`.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: on a malformed file or one that is not UTF-8 text (the message names
            the file, line and joint).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"BVH file not found: {path}")
    if path.suffix == ".gz":
        try:
            data = gzip.decompress(path.read_bytes())
        except (OSError, EOFError) as err:
            raise ValueError(f"{path}: not a readable gzip-compressed BVH file ({err})") from err
        text = decode_text(data, path, "BVH")
    else:
        text = read_text(path, "BVH")
    return parse_bvh(text, unwrap=unwrap, source=str(path))


# ----------------------------------------------------------------------------- writing
def _num(value: float) -> str:
    # repr is the shortest string that parses back to the same float64: a lossless round trip.
    text = repr(float(value))
    return "0" if text in ("0.0", "-0.0") else text.removesuffix(".0")


def format_bvh(bvh: BVH) -> str:
    """The text of a BVH file for ``bvh`` (angles written in degrees).

    Every number is written with the shortest representation that reads back to the same
    float64, so the file is lossless; indentation is by tabs, one frame per line.
    """
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {}
    depths: list[int] = []  # parents precede their children
    for i, joint in enumerate(bvh.joints):
        children.setdefault(joint.parent, []).append(i)
        depths.append(0 if joint.parent < 0 else depths[joint.parent] + 1)

    # Depth first with an explicit stack (no recursion on the hierarchy's depth): an entry
    # is a joint to open, or (as ~index) a joint to close after its children.
    stack = [0]
    while stack:
        index = stack.pop()
        joint = bvh.joints[~index if index < 0 else index]
        pad = "\t" * depths[~index if index < 0 else index]
        if index < 0:
            if joint.end_site is not None:
                out.append(f"{pad}\tEnd Site")
                out.append(f"{pad}\t{{")
                out.append(f"{pad}\t\tOFFSET {' '.join(_num(v) for v in joint.end_site)}")
                out.append(f"{pad}\t}}")
            out.append(f"{pad}}}")
            continue
        out.append(f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {' '.join(_num(v) for v in joint.offset)}")
        if joint.channels:
            out.append(f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}")
        stack.append(~index)
        stack.extend(reversed(children.get(index, [])))
    out.append("MOTION")
    out.append(f"Frames: {bvh.num_frames}")
    out.append(f"Frame Time: {_num(bvh.frame_time)}")
    out.extend(" ".join(_num(v) for v in row) for row in bvh.motion_degrees())
    return "\n".join(out) + "\n"


def write_bvh(bvh: BVH, path: str | os.PathLike) -> Path:
    """Write ``bvh`` to ``path`` (parent folders are created); returns the path.

    The file plays in any BVH viewer (Blender, bvhacker): same hierarchy, angles in degrees,
    positions in the hierarchy's units. Unwrapped angles may exceed +-180 degrees; viewers
    accept any angle, and keeping them makes ``read -> write -> read`` lossless.
    """
    path = write_text(path, format_bvh(bvh))  # atomic: a failed write keeps the old file
    logger.info("wrote %d frames of %d channels to %s", bvh.num_frames, bvh.num_channels, path)
    return path
