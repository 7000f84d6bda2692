"""A person as a robot: the generated URDF's FK against closed forms and a direct BVH FK."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import yourdfpy
from helpers.mocap_reference import reference_fk, synthetic_take

from motionlatent.data.bvh import BVH, BVHJoint, parse_bvh, read_bvh
from motionlatent.data.skeleton import (
    UNITS_TO_METRES,
    Skeleton,
    arm_joints,
    find_hand,
    guess_units_to_metres,
)

# Base (6 channels, rotations Z then Y), Link at (L, 0, 0) rotating about its Z, and a
# channel-less Tip at (M, 0, 0) below it.
L, M = 1.5, 0.75
TWO_JOINT = f"""\
HIERARCHY
ROOT Base
{{
  OFFSET 0 0 0
  CHANNELS 5 Xposition Yposition Zposition Zrotation Yrotation
  JOINT Link
  {{
    OFFSET {L} 0 0
    CHANNELS 1 Zrotation
    JOINT Tip
    {{
      OFFSET {M} 0 0
      End Site
      {{
        OFFSET 0.1 0 0
      }}
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.01
0 0 0 0 0 0
"""


def test_two_joint_fk_matches_closed_form():
    rng = np.random.default_rng(1)
    num_frames = 50
    motion = np.column_stack([rng.normal(size=(num_frames, 3)),
                              rng.uniform(-math.pi, math.pi, size=(num_frames, 3))])
    bvh = parse_bvh(TWO_JOINT).with_motion(motion)
    skeleton = Skeleton(bvh, end_effector="Tip", units_to_metres=1.0)
    positions = skeleton.joint_positions(skeleton.bvh_to_q(bvh)).numpy()

    p = motion[:, :3]
    a, b, c = motion[:, 3], motion[:, 4], motion[:, 5]
    # Link = p + Rz(a) Ry(b) (L, 0, 0); Tip = Link + Rz(a) Ry(b) Rz(c) (M, 0, 0).
    link = p + L * np.column_stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), -np.sin(b)])
    tip = link + M * np.column_stack([
        np.cos(a) * np.cos(b) * np.cos(c) - np.sin(a) * np.sin(c),
        np.sin(a) * np.cos(b) * np.cos(c) + np.cos(a) * np.sin(c),
        -np.sin(b) * np.cos(c)])
    np.testing.assert_allclose(positions[:, 0], p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(positions[:, 1], link, rtol=0, atol=1e-12)
    np.testing.assert_allclose(positions[:, 2], tip, rtol=0, atol=1e-12)
    assert skeleton.q_names == ["Base.Xposition", "Base.Yposition", "Base.Zposition",
                                "Base.Zrotation", "Base.Yrotation", "Link.Zrotation"]


def test_synthetic_take_fk_matches_reference_in_metres():
    take = synthetic_take()
    skeleton = Skeleton(take.bvh)
    assert skeleton.units_to_metres == UNITS_TO_METRES["cm"]
    positions = skeleton.joint_positions(skeleton.bvh_to_q(take.bvh))
    expected = reference_fk(take.bvh) * 0.01
    np.testing.assert_allclose(positions.numpy(), expected, rtol=0, atol=1e-12)


@pytest.mark.mocap
def test_real_capture_fk_matches_reference(capture_path):
    full = read_bvh(capture_path)
    skeleton = Skeleton(full)
    bvh = full.with_motion(full.motion[::3])  # every third frame keeps the test quick
    positions = skeleton.joint_positions(skeleton.bvh_to_q(bvh)).numpy()
    expected = reference_fk(bvh) * skeleton.units_to_metres
    np.testing.assert_allclose(positions, expected, rtol=0, atol=1e-9)


@pytest.mark.mocap
def test_q_round_trip_and_folded_channels(cmu_path, bandai_path):
    cmu, bandai = read_bvh(cmu_path), read_bvh(bandai_path)
    for bvh in (cmu, bandai):
        skeleton = Skeleton(bvh)
        q = skeleton.bvh_to_q(bvh)
        np.testing.assert_allclose(skeleton.q_to_bvh_motion(q), bvh.motion, rtol=1e-15,
                                   atol=1e-12)
    # CMU: 6 + 30 * 3 channels, none folded. Bandai (README): 22 joints x 6 channels, the
    # position channels constant except under Hips; joint_Root is the root and keeps its 3.
    assert Skeleton(cmu).dof == 96
    bandai_skeleton = Skeleton(bandai)
    assert bandai_skeleton.dof == 22 * 3 + 3 + 3
    assert [n for n in bandai_skeleton.q_names if "position" in n] == [
        "joint_Root.Xposition", "joint_Root.Yposition", "joint_Root.Zposition",
        "Hips.Xposition", "Hips.Yposition", "Hips.Zposition"]


@pytest.mark.mocap
def test_units_and_arms_of_real_captures(cmu_path, bandai_path):
    cmu, bandai = read_bvh(cmu_path), read_bvh(bandai_path)
    assert guess_units_to_metres(cmu) == pytest.approx(0.0254 / 0.45)
    assert guess_units_to_metres(bandai) == 0.01
    arm = arm_joints(cmu, "RightHand", "LeftHand")
    names = [cmu.joint_names[i] for i in (arm.hand, arm.elbow, arm.shoulder, arm.base)]
    assert names == ["RightHand", "RightForeArm", "RightArm", "RightShoulder"]
    assert arm.length == pytest.approx(8.977, abs=1e-3)  # README: shoulder to wrist
    arm = arm_joints(bandai, find_hand(bandai, "right"), find_hand(bandai, "left"))
    names = [bandai.joint_names[i] for i in (arm.hand, arm.elbow, arm.shoulder, arm.base)]
    assert names == ["Hand_R", "LowerArm_R", "UpperArm_R", "Shoulder_R"]


def test_chain_to_the_end_effector():
    take = synthetic_take()
    skeleton = Skeleton(take.bvh)
    path = ["Hips", "Chest", "RightCollar", "RightArm", "RightForeArm", "RightHand"]
    expected = [f"{j.name}.{c}" for j in take.bvh.joints if j.name in path for c in j.channels]
    assert [skeleton.q_names[k] for k in skeleton.chain_index] == expected
    q = skeleton.bvh_to_q(take.bvh)
    torch.testing.assert_close(skeleton.robot_q(q), q[:, skeleton.chain_index], rtol=0, atol=0)


def test_units_guess_follows_scale():
    take = synthetic_take().bvh  # centimetres
    for unit, scale in UNITS_TO_METRES.items():
        factor = 0.01 / scale  # centimetres -> this unit
        joints = tuple(BVHJoint(j.name, j.parent, j.offset * factor, j.channels,
                                None if j.end_site is None else j.end_site * factor)
                       for j in take.joints)
        motion = take.motion.copy()
        motion[:, take.position_mask] *= factor
        assert guess_units_to_metres(BVH(joints, motion, take.frame_time)) == scale, unit


def test_urdf_is_valid_and_named_after_channels(tmp_path):
    take = synthetic_take()
    skeleton = Skeleton(take.bvh)
    path = tmp_path / "person.urdf"
    path.write_text(skeleton.urdf)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    assert urdf.validate()
    movable = [name for name, joint in urdf.joint_map.items() if joint.type != "fixed"]
    assert sorted(movable) == sorted(skeleton.q_names) == sorted(take.bvh.channel_names)
    assert set(take.bvh.joint_names) <= set(urdf.link_map)
    assert {"RightHand_end", "Head_end"} <= set(urdf.link_map)


def _named_bvh(names: list[str]) -> BVH:
    joints = tuple(BVHJoint(n, i - 1, np.array([0.0, 1.0, 0.0]), ("Zrotation",))
                   for i, n in enumerate(names))
    return BVH(joints, np.zeros((1, len(names))), 0.1)


@pytest.mark.parametrize("names,side,expected", [
    (["Hips", "RightHand", "RightHandIndex1"], "right", "RightHand"),
    (["Hips", "Hand_L", "Hand_R"], "right", "Hand_R"),
    (["Hips", "mixamorig:LeftHand", "mixamorig:RightHand"], "left", "mixamorig:LeftHand"),
    (["root", "r_wrist", "l_wrist"], "left", "l_wrist"),
    (["root", "RWrist"], "right", "RWrist"),
])
def test_find_hand_naming_schemes(names, side, expected):
    assert find_hand(_named_bvh(names), side) == expected


def test_find_hand_errors():
    with pytest.raises(ValueError, match="no right hand joint"):
        find_hand(_named_bvh(["Hips", "Handle", "RightHandIndex1"]), "right")
    with pytest.raises(ValueError, match="side must be"):
        find_hand(_named_bvh(["Hips"]), "up")


def test_batches_dtypes_and_bad_input():
    take = synthetic_take()
    skeleton = Skeleton(take.bvh)
    q = skeleton.bvh_to_q(take.bvh)[:10]
    batched = torch.stack([q, q.flip(0)])
    positions = skeleton.joint_positions(batched)
    assert positions.shape == (2, 10, len(take.bvh.joints), 3)
    torch.testing.assert_close(positions[1], skeleton.joint_positions(q.flip(0)), rtol=0,
                               atol=0)
    single = skeleton.joint_positions(q.float())
    assert single.dtype == torch.float32
    torch.testing.assert_close(single.double(), positions[0], rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match=rf"q must have shape \(\.\.\., {skeleton.dof}\)"):
        skeleton.joint_positions(q[:, :-1])
    with pytest.raises(ValueError, match="NaN or inf"):
        skeleton.joint_positions(torch.full_like(q, float("nan")))
    with pytest.raises(TypeError, match="torch.Tensor"):
        skeleton.joint_positions(q.numpy())
    with pytest.raises(ValueError, match=r"motion must have shape \(\.\.\., T, 54\)"):
        skeleton.bvh_to_q(np.zeros((3, 5)))
    with pytest.raises(TypeError, match="motionlatent.data.BVH"):
        Skeleton(take.bvh.motion)
    with pytest.raises(KeyError, match="no joint 'Wrist'"):
        Skeleton(take.bvh, end_effector="Wrist")
    with pytest.raises(ValueError, match="units_to_metres"):
        Skeleton(take.bvh, units_to_metres=-1.0)


def test_robot_is_the_chain_to_the_hand():
    take = synthetic_take()
    skeleton = Skeleton(take.bvh)
    robot = skeleton.robot
    assert robot.joint_names == [skeleton.q_names[k] for k in skeleton.chain_index]
    assert robot.end_effector == "RightHand"
    q = skeleton.bvh_to_q(take.bvh)
    expected = reference_fk(take.bvh)[:, take.bvh.joint_index("RightHand")] * 0.01
    np.testing.assert_allclose(robot.fk(skeleton.robot_q(q)).numpy(), expected, rtol=0,
                               atol=1e-12)


@pytest.mark.mocap
def test_robot_fk_of_real_captures(capture_path):
    full = read_bvh(capture_path)
    skeleton = Skeleton(full)
    robot = skeleton.robot
    bvh = full.with_motion(full.motion[::3])
    hand = bvh.joint_index(skeleton.end_effector)
    expected = reference_fk(bvh)[:, hand] * skeleton.units_to_metres
    x = robot.fk(skeleton.robot_q(skeleton.bvh_to_q(bvh)))
    np.testing.assert_allclose(x.numpy(), expected, rtol=0, atol=1e-9)
