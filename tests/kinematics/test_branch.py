"""PUMA branch indicators against an independent closed-form IK (8 solutions per pose)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from helpers.kinematics_reference import puma_fk, puma_ik

from motionlatent._paths import urdf_dir
from motionlatent.kinematics import ArmBranch, Robot

F64 = torch.float64
BRANCHES = list(itertools.product([True, False], repeat=3))  # righty, elbow_up, flip


def _random_poses(num: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [puma_fk(q) for q in rng.uniform(-math.pi, math.pi, size=(num, 6))]


def test_reference_ik_reproduces_poses():
    for pose in _random_poses(20, seed=0):
        for branch in BRANCHES:
            q = puma_ik(pose, *branch)
            if q is not None:
                np.testing.assert_allclose(puma_fk(q), pose, atol=1e-10)


def test_indicators_identify_each_of_the_8_solutions(puma):
    checked = 0
    for pose in _random_poses(60, seed=1):
        solutions = [(branch, puma_ik(pose, *branch)) for branch in BRANCHES]
        solutions = [(b, q) for b, q in solutions if q is not None]
        q = torch.tensor(np.stack([q for _, q in solutions]))
        signs = torch.sign(ArmBranch.indicators(puma.jacobian(q)))
        expected = torch.tensor([[1.0 if v else -1.0 for v in b] for b, _ in solutions],
                                dtype=F64)
        torch.testing.assert_close(signs, expected, rtol=0, atol=0)
        for (righty, elbow_up, flip), _ in solutions:
            branch = ArmBranch(righty=righty, elbow_up=elbow_up, wrist_flip=flip)
            inside = branch.contains(puma.jacobian(q))
            assert inside.sum() == 1 and inside[[b for b, _ in solutions].index(
                (righty, elbow_up, flip))]
        checked += len(solutions)
    assert checked > 300


def test_partial_branches_and_margins(puma):
    q = torch.tensor(puma_ik(_random_poses(1, seed=2)[0], True, False, False))
    jac = puma.jacobian(q)
    assert ArmBranch(righty=True).contains(jac) and ArmBranch().contains(jac)
    assert not ArmBranch(righty=True, elbow_up=True).contains(jac)
    assert not ArmBranch(righty=True).contains(jac, margin=1.0)  # |indicator| <= 1
    # The wrist indicator is sin(q5) in this DH model (flipped iff sin(q5) > 0).
    torch.testing.assert_close(ArmBranch.indicators(jac)[2], q[4].sin())


def test_flip_wrist_keeps_pose_and_flips_indicator(puma):
    generator = torch.Generator().manual_seed(3)
    q = (torch.rand(50, 6, generator=generator, dtype=F64) - 0.5) * 6
    flipped = ArmBranch.flip_wrist(q)
    torch.testing.assert_close(puma.fk_pose(flipped), puma.fk_pose(q), rtol=0, atol=1e-12)
    before = ArmBranch.indicators(puma.jacobian(q))
    after = ArmBranch.indicators(puma.jacobian(flipped))
    torch.testing.assert_close(after[:, :2], before[:, :2])
    torch.testing.assert_close(after[:, 2], -before[:, 2])


def test_default_pose_is_on_default_branch(puma):
    assert puma.branch.contains(puma.jacobian(puma.default_q))


def test_metadata_and_robot_checks():
    assert ArmBranch.from_metadata({"righty": True, "wrist_flip": False}) == ArmBranch(
        righty=True, wrist_flip=False)
    with pytest.raises(ValueError, match="righty, elbow_up and wrist_flip"):
        ArmBranch.from_metadata({"lefty": True})
    with pytest.raises(ValueError, match="righty, elbow_up and wrist_flip"):
        ArmBranch.from_metadata({"righty": "yes"})
    with pytest.raises(ValueError, match="6-joint revolute arm"):
        ArmBranch.check_robot(Robot.load("planar3"))
    with pytest.raises(TypeError, match="righty must be True, False or None"):
        ArmBranch(righty="yes")
    assert not ArmBranch().is_constrained and ArmBranch(elbow_up=False).is_constrained


def test_arm_branch_needs_the_wrist_centre_as_end_effector():
    # A tool 0.1 m along z6 makes the end effector move with joints 4-6.
    text = (urdf_dir() / "puma560.urdf").read_text()
    flange = '<child link="flange"/>\n    <origin xyz="0 0 0" rpy="0 0 0"/>'
    assert flange in text
    text = text.replace(flange, flange.replace('xyz="0 0 0"', 'xyz="0 0 0.1"'))
    with pytest.raises(ValueError, match="end effector moves with joints 4-6"):
        Robot.from_urdf_string(text)
