"""BVH reader and writer: hierarchy, channel orders, units, unwrapping, round trips, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motionlatent.data.bvh import (
    BVH,
    BVHJoint,
    euler_to_matrix,
    format_bvh,
    matrix_to_euler,
    parse_bvh,
    read_bvh,
    write_bvh,
)

TWO_JOINT = """\
HIERARCHY
ROOT Base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Link
  {
    OFFSET 1.5 -0.25 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0.5 0 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.04
1 2 3 90 0 0 0 45 0
1.5 2 3 -90 10 0 180 45 -30
2 2.5 3 0 0 0 0 0 0
"""


def test_parse_hierarchy_channels_and_motion_units():
    bvh = parse_bvh(TWO_JOINT)
    assert bvh.joint_names == ["Base", "Link"]
    assert bvh.parents.tolist() == [-1, 0]
    np.testing.assert_array_equal(bvh.offsets, [[0, 0, 0], [1.5, -0.25, 0]])
    assert bvh.joints[1].channels == ("Xrotation", "Zrotation", "Yrotation")
    np.testing.assert_array_equal(bvh.joints[1].end_site, [0.5, 0, 0])
    assert bvh.joints[0].end_site is None
    assert bvh.frame_time == 0.04
    assert (bvh.num_frames, bvh.num_channels) == (3, 9)
    assert bvh.channel_names[:4] == ["Base.Xposition", "Base.Yposition", "Base.Zposition",
                                     "Base.Zrotation"]
    assert bvh.rotation_mask.tolist() == [False] * 3 + [True] * 6
    assert bvh.channel_joint.tolist() == [0] * 6 + [1] * 3
    assert bvh.channel_slice("Link") == slice(6, 9)
    # Positions stay in file units, angles become radians (90 deg -> pi/2).
    np.testing.assert_allclose(bvh.motion[0], [1, 2, 3, math.pi / 2, 0, 0, 0, math.pi / 4, 0],
                               rtol=0, atol=1e-15)


def test_joint_without_channels_dummy_root_and_any_order():
    text = """HIERARCHY
ROOT Dummy
{
\tOFFSET 0 0 0
\tCHANNELS 6 Zrotation Xposition Yrotation Yposition Xrotation Zposition
\tJOINT Fixed
\t{
\t\tOFFSET 0 1 0
\t\tJOINT Leaf
\t\t{
\t\t\tOFFSET 0 0 2
\t\t\tCHANNELS 3 yrotation XROTATION Zrotation
\t\t}
\t}
}
MOTION
Frames: 1
Frame Time: 0.1
0 1 0 2 0 3 0 0 0
"""
    bvh = parse_bvh(text)
    assert bvh.joints[0].channels == ("Zrotation", "Xposition", "Yrotation", "Yposition",
                                      "Xrotation", "Zposition")
    assert bvh.joints[1].channels == ()
    assert bvh.joints[2].channels == ("Yrotation", "Xrotation", "Zrotation")
    assert bvh.position_mask.tolist() == [False, True, False, True, False, True] + [False] * 3
    assert bvh.children(0) == [1] and bvh.children(1) == [2]


def _random_bvh(rng: np.random.Generator, num_frames: int = 20) -> BVH:
    joints = (
        BVHJoint("Root", -1, rng.normal(size=3), ("Xposition", "Yposition", "Zposition",
                                                 "Yrotation", "Xrotation", "Zrotation")),
        BVHJoint("Arm", 0, rng.normal(size=3), ("Zrotation", "Xrotation", "Yrotation")),
        BVHJoint("Hand", 1, rng.normal(size=3), ("Xposition", "Yposition", "Zposition",
                                                 "Zrotation", "Xrotation", "Yrotation"),
                 rng.normal(size=3)),
    )
    motion = rng.normal(size=(num_frames, 15)) * 100.0
    rotations = np.r_[3:9, 12:15]
    # Radians with steps below pi (already unwrapped) that wander over several turns.
    steps = rng.uniform(-3.0, 3.0, size=(num_frames, len(rotations)))
    motion[:, rotations] = np.cumsum(steps, axis=0)
    return BVH(joints, motion, 1.0 / 120.0)


def test_write_read_round_trip_is_lossless(tmp_path):
    bvh = _random_bvh(np.random.default_rng(0))
    path = write_bvh(bvh, tmp_path / "sub" / "take.bvh")
    again = read_bvh(path)
    assert again.joint_names == bvh.joint_names
    for a, b in zip(again.joints, bvh.joints):
        np.testing.assert_array_equal(a.offset, b.offset)
        assert a.channels == b.channels and a.parent == b.parent
    np.testing.assert_array_equal(again.joints[2].end_site, bvh.joints[2].end_site)
    assert again.frame_time == bvh.frame_time
    pos = bvh.position_mask
    np.testing.assert_array_equal(again.motion[:, pos], bvh.motion[:, pos])
    # Radians -> degrees -> radians costs at most a rounding or two.
    np.testing.assert_allclose(again.motion[:, ~pos], bvh.motion[:, ~pos], rtol=0, atol=1e-13)
    # Unwrapped angles are written as they are, so reading back unwraps nothing.
    assert np.abs(np.diff(again.motion[:, ~pos], axis=0)).max() < math.pi


def test_written_file_layout():
    text = format_bvh(parse_bvh(TWO_JOINT))
    lines = text.splitlines()
    assert lines[:3] == ["HIERARCHY", "ROOT Base", "{"]
    assert "\t\tEnd Site" in lines
    motion = lines.index("MOTION")
    assert lines[motion + 1:motion + 3] == ["Frames: 3", "Frame Time: 0.04"]
    # Degrees in the file; -90 deg and 180 deg survive unwrapping (90 -> -90 is a jump of
    # exactly 180 deg, which np.unwrap leaves alone).
    assert [float(v) for v in lines[motion + 4].split()] == pytest.approx(
        [1.5, 2, 3, -90, 10, 0, 180, 45, -30], abs=1e-12)


@pytest.mark.mocap
def test_real_capture_round_trip(capture_path, tmp_path):
    bvh = read_bvh(capture_path)
    raw = read_bvh(capture_path, unwrap=False)
    again = read_bvh(write_bvh(bvh, tmp_path / "copy.bvh"))
    assert again.joint_names == bvh.joint_names and again.frame_time == bvh.frame_time
    assert all(a.channels == b.channels and np.array_equal(a.offset, b.offset)
               for a, b in zip(again.joints, bvh.joints))
    np.testing.assert_allclose(again.motion, bvh.motion, rtol=0, atol=1e-12)
    rot = bvh.rotation_mask
    np.testing.assert_array_equal(again.motion[:, ~rot], raw.motion[:, ~rot])
    # Angles differ from the file's only by whole turns.
    turns = (again.motion[:, rot] - raw.motion[:, rot]) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-12)


def test_unwrap_removes_full_turn_jumps_and_keeps_poses():
    degrees = [170.0, 179.0, -179.0, -170.0, 175.0]
    lines = "\n".join(f"0 0 0 {d} 0 0" for d in degrees)
    text = ("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
            f"Zrotation Yrotation Xrotation\n}}\nMOTION\nFrames: 5\nFrame Time: 0.1\n{lines}\n")
    unwrapped = parse_bvh(text).motion[:, 3]
    raw = parse_bvh(text, unwrap=False).motion[:, 3]
    np.testing.assert_allclose(np.rad2deg(unwrapped), [170, 179, 181, 190, 175], atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(raw), degrees, atol=1e-12)
    np.testing.assert_allclose(np.cos(unwrapped), np.cos(raw), atol=1e-15)
    np.testing.assert_allclose(np.sin(unwrapped), np.sin(raw), atol=1e-15)


@pytest.mark.mocap
@pytest.mark.parametrize("name,channels", [
    ("cmu_14_03_excerpt.bvh", ["RightArm.Zrotation", "RightArm.Xrotation"]),
    ("dataset-1_punch_normal_002.bvh", ["UpperLeg_L.Zrotation", "UpperLeg_R.Yrotation"]),
])
def test_real_capture_wraps_are_unwrapped(name, channels, mocap_file):
    # The README names the channels that wrap by ~350 degrees between two frames.
    path = mocap_file(name)
    raw, bvh = read_bvh(path, unwrap=False), read_bvh(path)
    for channel in channels:
        column = bvh.channel_names.index(channel)
        assert np.abs(np.diff(np.rad2deg(raw.motion[:, column]))).max() > 300
    assert np.abs(np.diff(np.rad2deg(bvh.motion[:, bvh.rotation_mask]), axis=0)).max() < 90


def test_constant_channels():
    bvh = parse_bvh(TWO_JOINT)
    # Columns: Base x y z (1,1.5,2 / 2,2,2.5 / 3,3,3), Base Z Y X rot, Link X Z Y rot.
    const = bvh.constant_channels()
    assert const.tolist() == [False, False, True, False, False, True, False, False, False]
    assert bvh.constant_channels(frames=slice(0, 1)).all()
    assert bvh.constant_channels(tol=1.0).tolist()[:3] == [True, True, True]
    with pytest.raises(ValueError, match="tol"):
        bvh.constant_channels(tol=-1.0)


@pytest.mark.mocap
def test_bandai_constant_channels(bandai_path):
    # README: every joint has 6 channels; positions constant for all but Hips: 66 of 132 vary.
    bvh = read_bvh(bandai_path)
    moving = ~bvh.constant_channels()
    assert bvh.num_channels == 132 and moving.sum() == 66
    assert [n for n, m in zip(bvh.channel_names, moving) if m and "position" in n] == [
        "Hips.Xposition", "Hips.Yposition", "Hips.Zposition"]


def _replace_line(text: str, number: int, new: str) -> str:
    lines = text.splitlines()
    lines[number - 1] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("line,new,match", [
    (9, "    CHANNELS 3 Xrotation Zrotation Wrotation", r"line 9: joint 'Link'.*'Wrotation'"),
    (8, "    OFSET 1.5 -0.25 0", r"line 8: expected 'OFFSET' \(joint 'Link'"),
    (8, "    OFFSET 1.5 abc 0", r"line 8: expected a number"),
    (9, "    CHANNELS x Xrotation", r"line 9: joint 'Link': CHANNELS count"),
    (9, "    CHANNELS 2 Xrotation Xrotation", r"line 9: joint 'Link': repeated"),
    (10, "    End Sight", r"line 10: expected 'Site'"),
    (19, "1 2 3 90 0 0 0 45", r"line 19: expected 9 channel values.*got 8"),
    (20, "1 2 3 90 0 0 0 45 x", r"line 20: 'x' is not a number"),
    (21, "2 2.5 3 0 nan 0 0 0 0", r"line 21: non-finite"),
    (17, "Frames: 4", r"Frames: 4 but 3 frame lines"),
    (18, "Frame Time: 0", r"line 18: Frame Time must be > 0"),
    (18, "FrameTime 0.1", r"line 18: expected 'Frame Time: <value>'"),
    (2, "JOINT Base", r"line 2: expected 'ROOT'"),
])
def test_malformed_lines_are_named(line, new, match):
    with pytest.raises(ValueError, match=match):
        parse_bvh(_replace_line(TWO_JOINT, line, new))


@pytest.mark.parametrize("text,match", [
    (TWO_JOINT.replace("MOTION", "MOTON"), "no MOTION section"),
    (TWO_JOINT.replace("JOINT Link", "JOINT Base"), "joint names must be unique"),
    (TWO_JOINT.split("}\nMOTION")[0].rsplit("}", 1)[0] + "\nMOTION\nFrames: 0\nFrame Time: 1\n",
     "unexpected end of file"),
])
def test_malformed_files(text, match):
    with pytest.raises(ValueError, match=match):
        parse_bvh(text)


def test_read_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        read_bvh(tmp_path / "nope.bvh")


def test_bvh_validates_motion_and_frame_time():
    bvh = parse_bvh(TWO_JOINT)
    with pytest.raises(ValueError, match=r"shape \(T, 9\)"):
        bvh.with_motion(np.zeros((3, 8)))
    bad = np.zeros((2, 9))
    bad[1, 4] = np.inf
    with pytest.raises(ValueError, match="non-finite value at frame 1, channel 4"):
        bvh.with_motion(bad)
    with pytest.raises(ValueError, match="frame_time"):
        BVH(bvh.joints, bvh.motion, 0.0)
    with pytest.raises(KeyError, match="no joint 'Elbow'"):
        bvh.joint_index("Elbow")
    assert bvh.with_motion(np.zeros((5, 9))).num_frames == 5
    assert not bvh.motion.flags.writeable


def test_bvh_copies_the_motion_it_is_given():
    bvh = parse_bvh(TWO_JOINT)
    motion = np.zeros((2, 9))
    other = bvh.with_motion(motion)
    motion[0, 0] = 5.0  # the caller's array stays writable and does not leak in
    assert other.motion[0, 0] == 0.0


def test_unwrapped_sequence_is_continuous_and_wraps_back_to_the_file():
    # A channel crossing +-180 degrees three times, as a file stores it (wrapped).
    true = np.concatenate([np.linspace(150, 260, 12), np.linspace(260, 120, 15)])
    wrapped = (true + 180) % 360 - 180
    lines = "\n".join(f"0 0 0 {float(d)!r} 0 0" for d in wrapped)
    text = ("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
            f"Zrotation Yrotation Xrotation\n}}\nMOTION\nFrames: {len(true)}\n"
            f"Frame Time: 0.1\n{lines}\n")
    unwrapped = np.rad2deg(parse_bvh(text).motion[:, 3])
    assert np.abs(np.diff(unwrapped)).max() < 11
    np.testing.assert_allclose(unwrapped, true, atol=1e-9)
    np.testing.assert_allclose((unwrapped + 180) % 360 - 180, wrapped, atol=1e-9)


def test_euler_to_matrix_is_the_channel_product_written_out():
    a, b, c = 0.3, -1.1, 2.4  # ZYX: Rz(a) @ Ry(b) @ Rx(c), the textbook closed form
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    expected = np.array([
        [ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc],
        [sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc],
        [-sb, cb * sc, cb * cc]])
    np.testing.assert_allclose(euler_to_matrix([a, b, c], "ZYX"), expected, atol=1e-15)
    # The same rotation in another channel order: Rx(c) @ Rz(a) @ Ry(b) is "XZY".
    np.testing.assert_allclose(
        euler_to_matrix([c, a, b], "XZY"),
        euler_to_matrix([c, 0, 0], "XYZ") @ euler_to_matrix([a, b, 0], "ZYX"), atol=1e-15)
    with pytest.raises(ValueError, match="permutation of 'XYZ'"):
        euler_to_matrix([a, b, c], "ZZX")


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XZY"])
def test_matrix_to_euler_is_continuous_through_a_wrap_and_past_gimbal_lock(order):
    # The first angle crosses +-180 degrees, the middle one passes 90 (gimbal lock) to 100:
    # the principal decomposition keeps it within +-90 and flips the others by 180.
    t = np.linspace(0.0, 1.0, 41)
    angles = np.deg2rad(np.stack([150 + 70 * t, 70.3 + 30 * t, -20 + 400 * t], axis=1))
    recovered = matrix_to_euler(euler_to_matrix(angles, order), order, reference=angles[0])
    np.testing.assert_allclose(recovered, angles, atol=1e-9)
    # Starting a whole turn away in every angle gives the same sequence a turn away.
    shifted = matrix_to_euler(euler_to_matrix(angles, order), order,
                              reference=angles[0] + 2 * np.pi)
    np.testing.assert_allclose(shifted, angles + 2 * np.pi, atol=1e-9)


def test_matrix_to_euler_projects_an_average_of_rotations_onto_a_rotation():
    first = euler_to_matrix([0.2, 0.4, -0.3], "ZYX")
    second = euler_to_matrix([0.9, -0.2, 0.5], "ZYX")
    angles = matrix_to_euler(np.stack([0.5 * (first + second)]), "ZYX")
    rotation = euler_to_matrix(angles[0], "ZYX")
    u, _, vt = np.linalg.svd(0.5 * (first + second))  # the nearest rotation
    np.testing.assert_allclose(rotation, u @ vt, atol=1e-12)
    assert math.isclose(np.linalg.det(rotation), 1.0, abs_tol=1e-12)
    with pytest.raises(ValueError, match="2 Euler orders for 1 joints"):
        matrix_to_euler(np.stack([first])[:, None], ["ZYX", "ZYX"])
