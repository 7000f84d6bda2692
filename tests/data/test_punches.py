"""Punch detection, cutting, selection and the joint-space representation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from helpers.mocap_reference import reference_fk, synthetic_take

from motionlatent.data.bvh import read_bvh
from motionlatent.data.punches import Punch, PunchDetector, load_punches, select_punches


@pytest.fixture(scope="module")
def take():
    return synthetic_take()


@pytest.fixture(scope="module")
def take_punches(take):
    return load_punches(take.bvh)


def test_synthetic_punches_found_at_known_times(take, take_punches):
    # Four straight punches and the side-on one; the fast swing to full reach with the arm
    # hanging at the side and the left punch are not right-hand punches.
    side_on = [p for p in take_punches.detected if abs(p.peak - take.side_on_peak) <= 15]
    assert len(side_on) == 1 and side_on[0].reach == pytest.approx(1.0, abs=1e-3)
    detected = [p for p in take_punches.detected if p not in side_on]
    assert len(detected) == len(take.peaks)
    for punch, peak, start, end in zip(detected, take.peaks, take.starts, take.ends):
        assert abs(punch.peak - peak) <= 2
        assert abs(punch.start - start) <= 2
        assert abs(punch.end - end) <= 2
        assert punch.reach == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("turn", [math.pi / 2, -2.5])
def test_detector_ignores_which_way_the_body_faces(take, take_punches, turn):
    # The walk does not turn with the body, so the hand's world speed (and with it the
    # rest frames) may move by a frame; the extensions do not.
    turned = load_punches(synthetic_take(turn=turn).bvh)
    assert [p.peak for p in turned.detected] == [p.peak for p in take_punches.detected]
    np.testing.assert_allclose([p.frame_range for p in turned.detected],
                               [p.frame_range for p in take_punches.detected], atol=2)


def test_detector_finds_the_mirrored_take_with_the_other_hand(take, take_punches):
    mirrored = synthetic_take(mirrored=True).bvh
    left = load_punches(mirrored, hand="left")
    assert [p.peak for p in left.detected] == [p.peak for p in take_punches.detected]
    right = load_punches(mirrored, hand="right", select=1)
    assert [p.peak for p in right.detected] == pytest.approx(take.left_peaks, abs=2)


def test_too_few_punches_names_the_rejecting_criterion(take):
    # Raising reach_min above every extension rejects all candidates by that criterion.
    with pytest.raises(ValueError, match=r"only 0 were detected.*rejected [1-9]\d* by "
                                         r"reach_min \(1\.1\), 0 by forward_min"):
        load_punches(take.bvh, detector=PunchDetector(reach_min=1.1))
    # The hanging arm reaches fully but stays at the side: away_min rejects it.
    counts = PunchDetector().rejections(load_punches(take.bvh).features, 1 / 60)
    assert counts["away_min"] >= 1 and counts["passed"] >= 5


def test_synthetic_left_hand(take):
    left = load_punches(take.bvh, hand="left", select=1)
    assert [p.peak for p in left.detected] == pytest.approx(take.left_peaks, abs=2)
    assert left.hand == "LeftHand"


def test_synthetic_selection_by_height(take, take_punches):
    # Heights: shoulder - arm * sin(theta); the three that differ most are theta = 0.5,
    # 0, -0.5 (gaps of 0.278 m) rather than any set with the theta = -0.35 punch.
    assert take_punches.labels == ["low", "middle", "high"]
    order = [1, 0, 2]
    for punch, k in zip(take_punches.punches, order):
        assert abs(punch.peak - take.peaks[k]) <= 2
        height = (take.shoulder_height - take.arm_length * math.sin(take.thetas[k])) * 0.01
        assert punch.hand_height == pytest.approx(height, abs=2e-3)
    assert take_punches.frame_ranges == [p.frame_range for p in take_punches.punches]


def test_synthetic_representation(take, take_punches):
    # Moving during the punches: the hips' horizontal drift and turn, shoulder and elbow
    # pitch of the right arm; the hip height and everything else are constant.
    assert take_punches.channel_names == ["Hips.Xposition", "Hips.Zposition",
                                          "Hips.Yrotation", "RightArm.Xrotation",
                                          "RightForeArm.Xrotation"]
    assert [take_punches.channel_names[k] for k in take_punches.arm_dims] == [
        "RightArm.Xrotation", "RightForeArm.Xrotation"]
    bvh = take.bvh
    for Y, (start, end) in zip(take_punches.Y_list, take_punches.frame_ranges):
        columns = [bvh.channel_names.index(n) for n in take_punches.channel_names]
        expected = bvh.motion[start:end][:, columns] * np.array([0.01, 0.01, 1, 1, 1])
        assert Y.dtype == torch.float64 and Y.shape == (end - start, 5)
        np.testing.assert_allclose(Y.numpy(), expected, rtol=0, atol=1e-15)


def test_mapping_back_to_q_hand_and_bvh(take, take_punches, tmp_path):
    punches = take_punches
    hand = take.bvh.joint_index("RightHand")
    for Y, (start, end) in zip(punches.Y_list, punches.frame_ranges):
        expected = reference_fk(take.bvh.with_motion(take.bvh.motion[start:end]))[:, hand]
        np.testing.assert_allclose(punches.hand_positions(Y).numpy(), expected * 0.01,
                                   rtol=0, atol=1e-12)
        q = punches.to_skeleton_q(Y)
        torch.testing.assert_close(q, punches.skeleton.bvh_to_q(take.bvh)[start:end],
                                   rtol=0, atol=1e-15)
        torch.testing.assert_close(punches.to_q(Y), q[:, punches.skeleton.chain_index],
                                   rtol=0, atol=0)
    # A generated movement (here: a blend of two punches) exported as BVH reads back.
    Y = 0.5 * (punches.Y_list[0][:20] + punches.Y_list[1][:20])
    again = read_bvh(punches.to_bvh(Y, tmp_path / "generated.bvh"))
    assert again.joint_names == take.bvh.joint_names
    np.testing.assert_allclose(again.motion, punches.to_bvh_motion(Y), rtol=0, atol=1e-12)
    columns = [take.bvh.channel_names.index(n) for n in punches.channel_names]
    np.testing.assert_allclose(again.motion[:, columns] * np.array([0.01, 0.01, 1, 1, 1]),
                               Y.numpy(), rtol=0, atol=1e-12)
    batched = punches.hand_positions(torch.stack([Y, Y]).float())
    assert batched.shape == (2, 20, 3) and batched.dtype == torch.float32
    with pytest.raises(ValueError, match=r"Y must have shape \(\.\.\., T, 5\)"):
        punches.to_q(Y[:, :4])
    with pytest.raises(ValueError, match="NaN or inf"):
        punches.to_q(Y * float("nan"))


def test_frame_range_overrides(take):
    named = load_punches(take.bvh, frame_ranges={"high": (320, 370), "low": [190, 235]})
    assert named.labels == ["high", "low"] and named.frame_ranges == [(320, 370), (190, 235)]
    assert named.detected == []
    assert abs(named.punches[0].peak - take.peaks[2]) <= 2
    by_height = load_punches(take.bvh, frame_ranges=[(320, 370), (40, 85), (190, 235)])
    assert by_height.labels == ["low", "middle", "high"]
    assert by_height.frame_ranges == [(190, 235), (40, 85), (320, 370)]
    with pytest.raises(ValueError, match=r"0 <= start < end <= 510"):
        load_punches(take.bvh, frame_ranges=[(500, 520)])
    with pytest.raises(ValueError, match=r"must be \(start, end\)"):
        load_punches(take.bvh, frame_ranges=[(1, 2, 3)])


def _punch(height: float, style: list[float]) -> Punch:
    return Punch(0, 1, 2, height, 1.0, 5.0, np.array(style))


def test_select_most_different_heights_then_style():
    heights = [0.8, 1.0, 1.2, 1.35, 1.37]
    same, other = [0.5, 1.0, 0.0, 0.0], [1.5, 0.0, 1.0, 0.0]
    # {0.8, 1.0, 1.2}, {0.8, 1.0, 1.35} and {0.8, 1.0, 1.37} all keep heights 0.2 m apart;
    # the 1.2 punch is the one in the same style as 0.8 and 1.0.
    punches = [_punch(h, same if h != 1.35 and h != 1.37 else other) for h in heights]
    chosen = select_punches(punches, 3)
    assert [p.hand_height for p in chosen] == [0.8, 1.0, 1.2]
    assert [p.label for p in chosen] == ["low", "middle", "high"]
    punches = [_punch(h, same if h != 1.2 else other) for h in heights]
    assert [p.hand_height for p in select_punches(punches, 3)] == [0.8, 1.0, 1.35]
    assert [p.label for p in select_punches(punches, 2)] == ["low", "high"]
    # Without tolerance the largest difference wins whatever the style.
    assert [p.hand_height for p in select_punches(punches, 2, style_tolerance=0.0)] == [
        0.8, 1.37]
    with pytest.raises(ValueError, match="only 5 were detected"):
        select_punches(punches, 6)


def test_detector_rejects_bad_thresholds():
    with pytest.raises(ValueError, match="reach_min"):
        PunchDetector(reach_min=-0.1)
    with pytest.raises(ValueError, match="height_min"):
        PunchDetector(height_min=float("nan"))


@pytest.mark.mocap
def test_cmu_punches_match_readme(cmu_path):
    # README: right-hand punches at full extension near frames 20 (low), 99 (high), 599
    # (high), 895 (middle), with these reaches and hand heights; the hand hangs low at the
    # side or winds up elsewhere. The detector does not know these numbers.
    punches = load_punches(cmu_path)
    readme = {20: (0.92, 0.85), 99: (0.87, 1.38), 599: (0.90, 1.36), 895: (0.97, 1.19)}
    peaks = [p.peak for p in punches.detected]
    assert len(peaks) == 4
    for peak, (frame, (reach, height)) in zip(peaks, readme.items()):
        assert abs(peak - frame) <= 5
    features = punches.features
    for frame, (reach, height) in readme.items():
        assert features.reach[frame] == pytest.approx(reach, abs=0.01)
        assert features.hand_height[frame] == pytest.approx(height, abs=0.02)
    assert punches.labels == ["low", "middle", "high"]
    low, middle, high = (p.peak for p in punches.punches)
    assert abs(low - 20) <= 5 and abs(middle - 895) <= 5
    assert min(abs(high - 99), abs(high - 599)) <= 5
    for punch in punches.punches:
        assert punch.start < punch.peak < punch.end
    # One person, 71 moving joint angles and the root translation (the paper had 60 + 3).
    assert punches.dim == len(punches.channel_names) == punches.Y_list[0].shape[1]
    assert 60 <= punches.dim <= 74
    assert all(n.startswith(("RightShoulder", "RightArm", "RightForeArm", "RightHand",
                             "RightFinger", "RThumb"))
               for n in np.array(punches.channel_names)[punches.arm_dims])
    assert sum("position" in n for n in punches.channel_names) == 3


@pytest.mark.mocap
def test_cmu_left_hand_punches(cmu_path):
    # README: left-hand punches peak near frames 40 and 867.
    left = load_punches(cmu_path, hand="left", select=2)
    assert [p.peak for p in left.detected] == pytest.approx([40, 867], abs=5)


@pytest.mark.mocap
def test_bandai_punches_match_readme(bandai_path):
    # README: five straight right-hand punches at full reach near frames 53, 107, 153, 205,
    # 252, the hand 2-15 cm above the shoulder joint; the left hand stays in guard.
    bvh = read_bvh(bandai_path)
    punches = load_punches(bvh)
    assert [p.peak for p in punches.detected] == pytest.approx([53, 107, 153, 205, 252],
                                                               abs=5)
    skeleton = punches.skeleton
    peaks = [p.peak for p in punches.detected]
    positions = skeleton.joint_positions(skeleton.bvh_to_q(bvh)[peaks]).numpy()
    above = positions[:, bvh.joint_index("Hand_R"), 1] - positions[:, bvh.joint_index(
        "UpperArm_R"), 1]
    assert ((0.0 <= above) & (above <= 0.17)).all()
    assert all(punch.reach > 0.99 for punch in punches.detected)
    frames = np.concatenate([np.arange(*r) for r in punches.frame_ranges])
    moving = np.ptp(bvh.motion[frames], axis=0) > 1e-8
    assert punches.channel_names == list(np.array(bvh.channel_names)[moving])
    assert punches.dim <= 66
    with pytest.raises(ValueError, match="only 0 were detected"):
        load_punches(bvh, hand="left", select=1)


def test_custom_hand_names(take):
    renamed = {"RightHand": "paw_a", "LeftHand": "paw_b"}
    joints = tuple(replace(j, name=renamed.get(j.name, j.name)) for j in take.bvh.joints)
    bvh = take.bvh.__class__(joints, take.bvh.motion, take.bvh.frame_time)
    with pytest.raises(ValueError, match="no right hand joint found"):
        load_punches(bvh)
    punches = load_punches(bvh, hand_joint="paw_a", other_hand_joint="paw_b")
    expected = sorted(take.peaks + [take.side_on_peak])
    assert [p.peak for p in punches.detected] == pytest.approx(expected, abs=2)
    assert punches.hand == "paw_a"
    with pytest.raises(ValueError, match="hand must be 'right' or 'left'"):
        load_punches(bvh, hand="RightHand")


def test_robot_fk_of_the_representation(take_punches):
    Y = take_punches.Y_list[1]
    torch.testing.assert_close(take_punches.robot.fk(take_punches.to_q(Y)),
                               take_punches.hand_positions(Y), rtol=0, atol=1e-12)


@pytest.mark.mocap
@pytest.mark.parametrize("name", ["cmu_14_03_excerpt.bvh", "dataset-1_punch_normal_002.bvh"])
def test_matrix_rotations_round_trip_keeps_angles_and_poses(name, mocap_file):
    from motionlatent.data.bvh import euler_to_matrix
    from motionlatent.data.punches import MatrixRotations

    punches = load_punches(mocap_file(name))
    coding = MatrixRotations(punches)
    # Every coded joint is one with all three rotation channels moving; the rest pass.
    for dims, order in coding.joints:
        names = [punches.channel_names[d] for d in dims]
        assert len({n.split(".")[0] for n in names}) == 1
        assert order == "".join(n.split(".")[1][0] for n in names)
    assert sorted(coding.passthrough + [d for ds, _ in coding.joints for d in ds]) == list(
        range(punches.dim))
    for Y in punches.Y_list:
        F = coding.encode(Y)
        assert F.shape == (len(Y), coding.coded_dim)
        dims, order = coding.joints[0]
        np.testing.assert_allclose(
            F[:, len(coding.passthrough):len(coding.passthrough) + 9].numpy(),
            euler_to_matrix(Y[:, dims].numpy(), order).reshape(-1, 9), atol=1e-15)
        back = coding.decode(F, Y[0])
        np.testing.assert_allclose(back.numpy(), Y.numpy(), atol=1e-9)
        # From a start a whole turn away the angles are a turn away, the pose the same.
        turned = coding.decode(F, Y[0] + 2 * math.pi)
        coded = [d for ds, _ in coding.joints for d in ds]
        np.testing.assert_allclose((turned - Y)[:, coded].numpy(), 2 * math.pi,
                                   atol=1e-9)
        np.testing.assert_allclose(punches.joint_positions(turned).numpy(),
                                   punches.joint_positions(Y).numpy(), atol=1e-9)
