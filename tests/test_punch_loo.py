"""Punch leave-one-out (motionlatent.experiments.punch_loo) on the synthetic take."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers.mocap_reference import synthetic_take

from motionlatent.data.punches import load_punches
from motionlatent.evaluation.baselines import blend
from motionlatent.evaluation.errors import nmse, nmse_normaliser
from motionlatent.experiments.punch_loo import (
    _Take,
    load_all_punches,
    plausibility,
    run_punch_loo,
)
from motionlatent.experiments.punch_policy import HEIGHT_SCALES, full_extension_time

# The fits here are cut short on purpose (machinery, not accuracy).
pytestmark = pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")


@pytest.fixture(scope="module")
def punches():
    take = synthetic_take()
    first = load_punches(take.bvh, select=1)
    return load_punches(take.bvh, frame_ranges=[p.frame_range for p in first.detected])


def test_captured_punches_pass_their_own_checks(punches):
    take = _Take.from_punches(punches)
    for Y, height in zip(take.Y, take.heights):
        checks = plausibility(take, Y, float(height))
        assert all(c["passed"] for c in checks.values()), checks
        assert checks["peak_height_error"]["value"] == pytest.approx(0.0, abs=1e-12)
    frozen = torch.cat([take.Y[0][:1], take.Y[0]])  # the first frame twice
    assert plausibility(take, frozen, float(take.heights[0]))["repeated_frames"]["value"] == 1


def test_registration_landmark_is_the_sub_frame_full_extension(punches):
    take = _Take.from_punches(punches)
    arm = punches.arm
    for Y, landmark in zip(take.Y, take.peak_frames):
        # Reach by hand: wrist-to-shoulder distance over the arm's length, from FK.
        positions = punches.joint_positions(Y)
        reach = ((positions[:, arm.hand] - positions[:, arm.shoulder]).norm(dim=-1)
                 / (arm.length * punches.skeleton.units_to_metres))
        torch.testing.assert_close(take.reach(Y), reach, rtol=1e-12, atol=0)
        peak, _, top = take.hand_path_at_peak(Y)
        assert top == pytest.approx(float(reach.max()), rel=1e-12) and peak == reach.argmax()
        assert landmark == pytest.approx(full_extension_time(reach), abs=1e-12)
        # Within 0.5 % of the largest reach, at or before its frame, inside the punch.
        i = int(np.floor(landmark))
        assert 0 < landmark <= peak and reach[i] < 0.995 * top <= reach[i + 1]


def test_leave_one_out_blend_scores_are_the_blend_of_the_bracketing_punches(punches):
    result = run_punch_loo(punches, ["blend"], max_steps=1)
    take = _Take.from_punches(punches)
    assert len(result.scores["blend"]) == len(punches.punches) == 5
    norm = nmse_normaliser(torch.cat(take.Y))
    # Punch 2 (by height) lies between punches 1 and 3 (its neighbours in height).
    h, a, b = 2, 1, 3
    w = (take.heights[h] - take.heights[a]) / (take.heights[b] - take.heights[a])
    expected = blend([take.Y[a], take.Y[b]], [1 - w, w], len(take.Y[h]))
    assert result.scores["blend"][h]["joint"] == pytest.approx(
        float(nmse(expected, take.Y[h], norm)) * 1e3, rel=1e-9)
    metrics = result.metrics()
    assert metrics["winner"]["joint"] == "blend" and len(metrics["new_heights"]) == 4
    assert np.all(np.diff(metrics["heights"]) >= 0)
    assert "punches at new heights" in result.markdown()


def test_leave_one_out_latent_methods_run(punches):
    result = run_punch_loo(punches, ["phase_height", "paper", "conditioned"], max_steps=2)
    for rows in result.scores.values():
        assert all(np.isfinite([r["joint"], r["task"]]).all() for r in rows)
    assert set(result.checks) == {"phase_height", "paper", "conditioned"}
    # One height scale per fold and one for the new heights, each from the grid.
    assert len(result.height_scales) == len(punches.punches) + 1
    assert set(result.height_scales) <= set(HEIGHT_SCALES)
    assert result.metrics()["height_scales"] == result.height_scales


def test_loo_needs_three_punches():
    take = synthetic_take()
    two = load_punches(take.bvh, frame_ranges=[(40, 90), (190, 240)])
    with pytest.raises(ValueError, match=">= 3 punches"):
        run_punch_loo(two)
    assert len(load_all_punches.__doc__) > 0


def test_plausibility_reports_each_check_against_the_captures(punches):
    take = _Take.from_punches(punches)
    Y = take.Y[1]
    checks = plausibility(take, Y, float(take.heights[1]) + 0.05)
    assert set(checks) == {"extension", "peak_height_error", "bone_length_error",
                           "peak_hand_speed", "repeated_frames"}
    assert all(set(c) == {"value", "limit", "passed"} for c in checks.values())
    # Peak hand speed: the largest frame-to-frame hand displacement over the frame time,
    # against the captured punches' min and max (the hand from the joint positions).
    dt = punches.frame_time
    hand = punches.skeleton.bvh.joint_index(punches.hand)

    def speed(movement):
        path = punches.joint_positions(movement)[:, hand].numpy()
        return np.linalg.norm(np.diff(path, axis=0), axis=1).max() / dt

    captured = [speed(y) for y in take.Y]
    assert checks["peak_hand_speed"]["value"] == pytest.approx(speed(Y), rel=1e-12)
    assert checks["peak_hand_speed"]["limit"] == (f"[{min(captured):.3f}, "
                                                  f"{max(captured):.3f}] m/s")
    assert checks["peak_height_error"]["value"] == pytest.approx(0.05, abs=1e-12)
    assert not checks["peak_height_error"]["passed"]


@pytest.mark.mocap
def test_bandai_punches_are_ordered_by_the_task_height():
    from motionlatent.data.captures import mocap_file

    try:
        path = mocap_file("dataset-1_punch_normal_002.bvh")
    except FileNotFoundError as err:
        pytest.skip(f"the Bandai take is not shipped: {err}")
    punches = load_all_punches(path)
    take = _Take.from_punches(punches)
    # The detector orders by world height; above the root's start (the task space) the two
    # highest punches come the other way round, and the leave-one-out uses the task's.
    world = [p.hand_height for p in punches.punches]
    dims = take.position_dims

    def task_height(Y):
        Y = Y.clone()
        Y[:, dims] -= Y[0, dims].clone()
        return take.peak_height(Y)

    in_world_order = [task_height(Y) for Y in punches.Y_list]
    assert world == sorted(world) and in_world_order != sorted(in_world_order)
    np.testing.assert_allclose(take.heights, sorted(in_world_order), atol=1e-12)


def test_punch_loo_runner_writes_the_report(punches, tmp_path):
    import json

    from motionlatent.experiments.runners import ExperimentSetup, punch_loo_runner

    setup = ExperimentSetup(robot=None, dataset=punches, fitter=None, policy=None, seed=0)
    result, robot = punch_loo_runner(setup, tmp_path, methods="blend", max_steps=1,
                                     title="synthetic")
    assert robot is punches.robot and result.name == "synthetic"
    written = json.loads((tmp_path / "punch_loo.json").read_text())
    mean = result.metrics()["mean"]["blend"]
    assert written["synthetic"]["mean"]["blend"] == pytest.approx(mean)
    assert (tmp_path / "punch_loo.md").read_text() == result.markdown() + "\n"
