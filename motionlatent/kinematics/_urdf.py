"""Read a URDF into a float64 pytorch-kinematics serial chain plus motionlatent metadata.

pytorch-kinematics' own URDF loader builds every joint origin in float32 (``0.4318`` becomes
``0.43180000782``), which leaves ~1e-8 m errors in float64 FK. Here yourdfpy parses and
validates the text (its joint origins are float64 4x4 matrices), and the pytorch-kinematics
frame tree is assembled from those matrices in float64 (pytorch-kinematics computes the
Jacobian; :mod:`motionlatent.kinematics.serial_fk` multiplies the same matrices for FK).
"""

from __future__ import annotations

import copy
import io
import math
import re
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pytorch_kinematics as pk
import torch
import yourdfpy

from motionlatent._checks import recursion_headroom

METADATA_TAG = "motionlatent"

# URDF joint types -> pytorch-kinematics joint types.
_JOINT_TYPES = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic",
                "fixed": "fixed"}
_INT_RE = re.compile(r"[+-]?\d+")


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint on the root -> end-effector path (float64 geometry)."""

    name: str
    joint_type: str  # "revolute", "prismatic" or "fixed" (continuous -> revolute)
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link -> joint frame
    axis: np.ndarray  # (3,) unit axis in the joint (child link) frame
    lower: float  # -inf where the URDF gives no limit (continuous or missing <limit>)
    upper: float


@dataclass(frozen=True)
class URDFDescription:
    """What motionlatent needs from a URDF: the serial path and the metadata element."""

    name: str
    source: str  # file path or "<string>", for error messages
    root_link: str
    end_effector: str
    path: list[JointSpec]  # root -> end effector, fixed joints included
    movable_joints: list[str]  # every non-fixed joint of the URDF, in document order
    metadata: dict[str, dict[str, object]] = field(default_factory=dict)

    @property
    def actuated(self) -> list[JointSpec]:
        """The movable joints on the path, in chain order (the order of ``q``)."""
        return [j for j in self.path if j.joint_type != "fixed"]


def parse_urdf(text: str, source: str, end_effector: str | None) -> URDFDescription:
    """Parse and validate URDF text; find the serial path from the root to ``end_effector``.

    Args:
        text: the URDF XML.
        source: where the text came from (named in error messages).
        end_effector: link name of the end effector; None picks the unique leaf link.

    Raises:
        ValueError: malformed XML, invalid URDF, unsupported joint types on the path, a tree
            without a unique root, an unknown end-effector link, or an ambiguous leaf.
    """
    try:
        xml_root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"malformed URDF {source}: {err}") from err
    if xml_root.tag != "robot":
        raise ValueError(f"malformed URDF {source}: root element is <{xml_root.tag}>, "
                         "expected <robot>")
    _check_joint_elements(xml_root, source)
    try:
        model = yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=False,
                                   load_meshes=False)
    except Exception as err:  # noqa: BLE001  whatever yourdfpy raises, say which file
        raise ValueError(f"invalid URDF {source}: yourdfpy cannot read it: "
                         f"{type(err).__name__}: {err}") from err
    # Missing <limit> on revolute joints is allowed (generated skeletons): unlimited.
    model.validate(lambda errors: True)
    errors = [str(e) for e in model.errors if "<limit>" not in str(e)]
    if errors:
        raise ValueError(f"invalid URDF {source}: " + "; ".join(errors))
    links = [link.name for link in model.robot.links]
    if not links:
        raise ValueError(f"invalid URDF {source}: no <link> elements")
    for kind, names in (("link", links), ("joint", [j.name for j in model.robot.joints])):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"invalid URDF {source}: duplicate {kind} names {duplicates}")
    joints_by_child = {}
    for joint in model.robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ValueError(f"invalid URDF {source}: joint {joint.name!r} names "
                                 f"{role} link {link!r}, which is not defined")
        if joint.child in joints_by_child:
            raise ValueError(f"invalid URDF {source}: link {joint.child!r} has two parent "
                             "joints")
        joints_by_child[joint.child] = joint
    roots = [name for name in links if name not in joints_by_child]
    if len(roots) != 1:
        raise ValueError(f"invalid URDF {source}: expected one root link, found {roots}")
    parents = {joint.parent for joint in model.robot.joints}
    if end_effector is None:
        leaves = [name for name in links if name not in parents]
        if len(leaves) != 1:
            raise ValueError(f"URDF {source} has several leaf links {leaves}; pass "
                             "end_effector= to choose one")
        end_effector = leaves[0]
    elif end_effector not in links:
        raise ValueError(f"unknown end_effector link {end_effector!r} in URDF {source}; "
                         f"links are {links}")
    path = []
    link = end_effector
    while link in joints_by_child:
        joint = joints_by_child[link]
        path.append(_joint_spec(joint, source))
        link = joint.parent
        if len(path) > len(links):
            raise ValueError(f"invalid URDF {source}: the joints form a cycle")
    path.reverse()
    return URDFDescription(name=model.robot.name, source=source, root_link=roots[0],
                           end_effector=end_effector, path=path,
                           movable_joints=[j.name for j in model.robot.joints
                                           if j.type != "fixed"],
                           metadata=_parse_metadata(xml_root, source))


#: Attributes of a <joint>'s children that must be numbers, and how many.
_NUMERIC_ATTRIBUTES = {("origin", "xyz"): 3, ("origin", "rpy"): 3, ("axis", "xyz"): 3,
                       ("limit", "lower"): 1, ("limit", "upper"): 1, ("limit", "effort"): 1,
                       ("limit", "velocity"): 1}


def _check_joint_elements(xml_root: ET.Element, source: str) -> None:
    """Check every ``<joint>`` before yourdfpy reads it, naming the joint and the field.

    yourdfpy answers a joint without ``<parent>`` with an ``AttributeError`` and an ``xyz``
    of two numbers with a numpy broadcast error, neither naming the joint.
    """
    for number, joint in enumerate(xml_root.findall("joint"), start=1):
        name = joint.get("name")
        where = f"URDF {source}: joint {name!r}" if name else f"URDF {source}: joint {number}"
        if not name:
            raise ValueError(f"{where} has no name attribute")
        if not joint.get("type"):
            raise ValueError(f"{where} has no type attribute")
        for tag in ("parent", "child"):
            elements = joint.findall(tag)
            if len(elements) != 1 or not elements[0].get("link"):
                raise ValueError(f"{where} needs exactly one <{tag} link=\"...\"/>, found "
                                 f"{len(elements)}{'' if not elements else ' without link='}")
        for (tag, attribute), count in _NUMERIC_ATTRIBUTES.items():
            element = joint.find(tag)
            text = None if element is None else element.get(attribute)
            if text is None:
                continue
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                values = []
            if len(values) != count or not all(math.isfinite(v) for v in values):
                raise ValueError(f"{where}: <{tag} {attribute}=\"{text}\"> must hold {count} "
                                 f"finite number{'s' if count > 1 else ''}")


def _joint_spec(joint: yourdfpy.Joint, source: str) -> JointSpec:
    if joint.type not in _JOINT_TYPES:
        raise ValueError(f"URDF {source}: joint {joint.name!r} has type {joint.type!r}; "
                         f"supported types are {sorted(_JOINT_TYPES)}")
    if joint.mimic is not None:
        raise ValueError(f"URDF {source}: joint {joint.name!r} is a mimic joint, which is "
                         "not supported")
    origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), np.float64)
    norm = float(np.linalg.norm(axis))
    if joint.type != "fixed" and not (math.isfinite(norm) and norm > 0):
        raise ValueError(f"URDF {source}: joint {joint.name!r} has a zero or non-finite axis")
    lower, upper = -math.inf, math.inf
    if joint.type != "continuous" and joint.limit is not None:
        lower = -math.inf if joint.limit.lower is None else float(joint.limit.lower)
        upper = math.inf if joint.limit.upper is None else float(joint.limit.upper)
        if not lower <= upper:
            raise ValueError(f"URDF {source}: joint {joint.name!r} has lower limit {lower} "
                             f"above upper limit {upper}")
    if not np.isfinite(origin).all():
        raise ValueError(f"URDF {source}: joint {joint.name!r} has a non-finite origin")
    return JointSpec(name=joint.name, joint_type=_JOINT_TYPES[joint.type], parent=joint.parent,
                     child=joint.child, origin=origin, axis=axis / max(norm, 1e-300),
                     lower=lower, upper=upper)


def _parse_value(text: str) -> object:
    """``"1"`` -> 1, ``"0.5 0"`` -> (0.5, 0.0), ``"16 16"`` -> (16, 16), ``"true"`` -> True.

    Anything else stays a str.
    """
    tokens = text.split()
    if text.strip().lower() in ("true", "false"):
        return text.strip().lower() == "true"
    number = int if tokens and all(_INT_RE.fullmatch(t) for t in tokens) else float
    try:
        values = tuple(number(t) for t in tokens)
    except ValueError:
        return text
    return values[0] if len(values) == 1 else values


def _parse_metadata(xml_root: ET.Element, source: str) -> dict[str, dict[str, object]]:
    elements = xml_root.findall(METADATA_TAG)
    if len(elements) > 1:
        raise ValueError(f"URDF {source} has {len(elements)} <{METADATA_TAG}> elements, "
                         "expected at most one")
    metadata: dict[str, dict[str, object]] = {}
    for child in elements[0] if elements else ():
        if child.tag in metadata:
            raise ValueError(f"URDF {source}: <{METADATA_TAG}> has two <{child.tag}> entries")
        metadata[child.tag] = {key: _parse_value(value) for key, value in child.attrib.items()}
    return metadata


#: Set while pytorch-kinematics' ``SerialChain`` copies and relinks frames (per thread).
_RELINKING = threading.local()


class _PathFrame(pk.Frame):
    """A pytorch-kinematics frame of a serial path, copied and converted without recursion.

    pytorch-kinematics' ``SerialChain`` deep-copies every ancestor of the end frame *with
    its subtree* and then relinks the copies (``children`` reassigned): O(n^2) frame copies
    and a recursion about five Python frames per joint deep, so a 200-joint chain took 17 s
    and a 170-joint one exceeded the recursion limit. While ``SerialChain`` is built
    (``_RELINKING.active``, per thread), a copy leaves the children out, which the
    relinking replaces anyway; otherwise the path below is copied iteratively (a path: one
    child at most). ``to`` converts the path iteratively too.
    """

    def _path(self) -> list[pk.Frame]:
        frames = [self]
        while frames[-1].children:
            if len(frames[-1].children) != 1:
                raise ValueError(f"frame {frames[-1].name!r} branches; a serial path has one "
                                 "child per frame")
            frames.append(frames[-1].children[0])
        return frames

    def __deepcopy__(self, memo: dict[int, object]) -> _PathFrame:
        frames = [self] if getattr(_RELINKING, "active", False) else self._path()
        copies = []
        for frame in frames:
            clone = _PathFrame(frame.name, link=copy.deepcopy(frame.link, memo),
                               joint=copy.deepcopy(frame.joint, memo))
            memo[id(frame)] = clone
            copies.append(clone)
        for parent, child in zip(copies, copies[1:]):
            parent.children = [child]
        return copies[0]

    def to(self, *args: object, **kwargs: object) -> _PathFrame:
        for frame in self._path():
            frame.joint = frame.joint.to(*args, **kwargs)
            frame.link = frame.link.to(*args, **kwargs)
        return self


def build_serial_chain(description: URDFDescription) -> tuple[pk.SerialChain, np.ndarray]:
    """Assemble the float64 pytorch-kinematics chain of the root -> end-effector path.

    Fixed joints after the last movable joint are not part of the chain (one frame fewer to
    propagate per configuration); their product is returned as the constant (4, 4) transform
    from the last movable joint's link to the end effector. Chains of any length build in
    O(n^2) cheap steps (no O(n^2) deep copies, see :class:`_PathFrame`); pytorch-kinematics'
    tree walks recurse once per joint, so they run with :func:`recursion_headroom`.
    """
    dtype = torch.float64
    last = max(i for i, spec in enumerate(description.path) if spec.joint_type != "fixed")
    tail = np.eye(4)
    for spec in description.path[last + 1:]:
        tail = tail @ spec.origin
    root = _PathFrame(description.root_link, link=pk.Link(description.root_link),
                      joint=pk.Joint(dtype=dtype))
    parent = root
    for spec in description.path[:last + 1]:
        joint = pk.Joint(spec.name,
                         offset=pk.Transform3d(matrix=torch.tensor(spec.origin, dtype=dtype,
                                                                   device="cpu")),
                         joint_type=spec.joint_type,
                         axis=torch.tensor(spec.axis, dtype=dtype, device="cpu"),
                         dtype=dtype, limits=(spec.lower, spec.upper))
        frame = _PathFrame(spec.child, link=pk.Link(spec.child), joint=joint)
        parent.add_child(frame)
        parent = frame
    with recursion_headroom(last + 2, f"the chain of URDF {description.source}"):
        _RELINKING.active = True
        try:
            chain = pk.SerialChain(pk.Chain(root, dtype=dtype), parent.name, dtype=dtype)
        finally:
            _RELINKING.active = False
    return chain, tail
