"""IK: redundancy resolution, branches, limits, trajectories and input validation.

Expected values come from kinematics_reference (brute force along the planar arm's
self-motion manifold, a closed-form PUMA IK) or from closed-form optimality conditions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers.kinematics_reference import planar_min_deviation, puma_ik, wrap_into

from motionlatent.kinematics import ArmBranch, Robot
from motionlatent.kinematics.ik import position_hessian

F64 = torch.float64
W_PAPER = torch.tensor([4.0, 1.0, 1.0], dtype=F64)  # the paper's weighted variant


def _grid(robot: Robot) -> torch.Tensor:
    """(16 * 16, 3) task grid from the robot's metadata (plane xy)."""
    meta = robot.metadata["task_grid"]
    nx, ny = meta["shape"]
    offsets = [(torch.arange(n, dtype=F64) - (n - 1) / 2) * meta["spacing"] for n in (nx, ny)]
    gx, gy = torch.meshgrid(*offsets, indexing="ij")
    centre = torch.tensor(meta["centre"], dtype=F64)
    return centre + torch.stack([gx, gy, torch.zeros_like(gx)], -1).reshape(-1, 3)


def _on_branch_configs(robot: Robot, branch: ArmBranch, num: int, seed: int) -> torch.Tensor:
    """Random configurations within the limits, on ``branch``, >= 0.05 from its boundary."""
    generator = torch.Generator().manual_seed(seed)
    lower, upper = robot.joint_limits.unbind(-1)
    q = lower + torch.rand(20 * num, 6, generator=generator, dtype=F64) * (upper - lower)
    q = q[branch.contains(robot.jacobian(q), margin=0.05)][:num]
    assert len(q) == num
    return q


def _wrapped_difference(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a - b + math.pi, 2 * math.pi) - math.pi


# --------------------------------------------------------------------------- planar arm
@pytest.mark.parametrize("weights", [torch.ones(3, dtype=F64), W_PAPER], ids=["W=I", "W=4,1,1"])
def test_planar_redundancy_is_the_constrained_minimiser(planar, weights):
    grid = _grid(planar).reshape(16, 16, 3)
    generator = torch.Generator().manual_seed(0)
    targets = torch.cat([grid[::3, ::3].reshape(-1, 3), grid[[0, 0, -1, -1], [0, -1, 0, -1]],
                         torch.cat([torch.rand(10, 2, generator=generator, dtype=F64) * 1.5
                                    + torch.tensor([0.85, -0.75], dtype=F64),
                                    torch.zeros(10, 1, dtype=F64)], -1)])
    result = planar.ik(targets, weights=weights)
    assert result.converged.all() and result.on_branch is None
    assert result.residual.max() <= 1e-9 and result.orientation_residual is None
    expected = np.stack([planar_min_deviation(x[:2], planar.default_q.numpy(), weights.numpy())
                         for x in targets.numpy()])
    assert np.abs(result.q.numpy() - expected).max() < 1e-4
    # KKT: W (q - q*) is orthogonal to the self-motion direction n = J_x x J_y.
    jac = planar.jacobian(result.q)
    normal = torch.linalg.cross(jac[:, 0], jac[:, 1])
    stationarity = (normal * weights * (result.q - planar.default_q)).sum(-1) / normal.norm(dim=-1)
    assert stationarity.abs().max() < 1e-8


def test_planar_weighting_changes_the_solution(planar):
    target = torch.tensor([2.0, 0.4, 0.0], dtype=F64)
    plain, weighted = planar.ik(target).q, planar.ik(target, weights=W_PAPER).q
    # Weighting joint 1 keeps it closer to q*_1.
    assert (weighted[0] - planar.default_q[0]).abs() < (plain[0] - planar.default_q[0]).abs()


def test_planar_default_q_argument(planar):
    target = torch.tensor([1.5, -0.3, 0.0], dtype=F64)
    q_star = torch.tensor([0.3, 0.5, 0.5], dtype=F64)
    result = planar.ik(target, default_q=q_star)
    expected = planar_min_deviation(target[:2].numpy(), q_star.numpy(), np.ones(3))
    assert result.converged and np.abs(result.q.numpy() - expected).max() < 1e-4


def test_already_solved_target_stays_put(planar):
    targets = _grid(planar)[::17]
    solved = planar.ik(targets).q
    again = planar.ik(targets, q0=solved)
    torch.testing.assert_close(again.q, solved, rtol=0, atol=1e-12)


def test_batch_equals_loop(planar):
    targets = _grid(planar)[::32].reshape(2, -1, 3)
    batched = planar.ik(targets).q
    looped = torch.stack([planar.ik(x).q for x in targets.reshape(-1, 3)]).reshape(batched.shape)
    torch.testing.assert_close(batched, looped, rtol=0, atol=1e-9)


def test_float32_targets(planar):
    result = planar.ik(_grid(planar)[:5].float())
    assert result.q.dtype == torch.float32 and result.residual.dtype == torch.float32
    assert result.converged.all()


def test_planar_unreachable_targets(planar):
    targets = torch.tensor([[3.5, 0.0, 0.0], [1.5, 0.2, 0.1], [0.0, 0.0, 0.0]], dtype=F64)
    result = planar.ik(targets)
    assert result.converged.tolist() == [False, False, True]
    assert result.residual[0] >= 0.5 - 1e-9  # reach is 3.0 m
    assert result.residual[1] >= 0.1 - 1e-12  # the arm cannot leave the plane z = 0
    _assert_within_limits(planar, result.q)


def _assert_within_limits(robot: Robot, q: torch.Tensor) -> None:
    lower, upper = robot.joint_limits.unbind(-1)
    assert ((q >= lower) & (q <= upper)).all()


# --------------------------------------------------------------------------- PUMA
def test_puma_grid_is_reachable_on_the_default_branch(puma):
    targets = _grid(puma)
    result = puma.ik(targets, orientation=puma.default_rotation)
    assert result.converged.all() and result.on_branch.all()
    assert result.residual.max() <= 1e-9 and result.orientation_residual.max() <= 1e-9
    limits = puma.joint_limits.numpy()
    for x, q in zip(targets.numpy(), result.q.numpy()):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = puma.default_rotation.numpy(), x
        expected = wrap_into(puma_ik(pose, True, True, False), limits, puma.default_q.numpy())
        np.testing.assert_allclose(q, expected, atol=1e-7)
        # the metadata promises >= 11 deg to every joint limit
        assert np.degrees(np.minimum(q - limits[:, 0], limits[:, 1] - q)).min() >= 11.0
    margins = ArmBranch.indicators(puma.jacobian(result.q)).abs().min(0).values
    assert (torch.rad2deg(torch.asin(margins)) >= 11.0).all()  # singularities 11 deg away


def test_puma_workspace_box_is_reachable(puma):
    box = puma.metadata["workspace_box"]
    axes = [torch.linspace(lo, hi, 5, dtype=F64) for lo, hi in zip(box["min"], box["max"])]
    targets = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    result = puma.ik(targets, orientation=puma.default_rotation)
    assert result.converged.all() and result.on_branch.all()


def test_puma_pose_round_trip_recovers_the_configuration(puma):
    q = _on_branch_configs(puma, puma.branch, 300, seed=1)
    result = puma.ik(puma.fk_pose(q))
    assert result.converged.all() and result.on_branch.all()
    assert result.residual.max() <= 1e-9 and result.orientation_residual.max() <= 1e-9
    # One solution per branch, up to 2*pi shifts (joint 6 spans more than 2*pi).
    # 1e-9 m task accuracy -> ~1e-7 rad in joints near (0.05 away from) singularities
    assert _wrapped_difference(result.q, q).abs().max() < 1e-6
    _assert_within_limits(puma, result.q)


@pytest.mark.parametrize("branch", [ArmBranch(righty=False, elbow_up=True, wrist_flip=True),
                                    ArmBranch(righty=True, elbow_up=False, wrist_flip=False)])
def test_puma_other_branches(puma, branch):
    q = _on_branch_configs(puma, branch, 50, seed=2)
    result = puma.ik(puma.fk_pose(q), branch=branch)
    assert result.converged.all() and result.on_branch.all()
    assert _wrapped_difference(result.q, q).abs().max() < 1e-6
    assert not puma.branch.contains(puma.jacobian(result.q)).any()


def test_puma_position_only_keeps_the_wrist_at_the_default(puma):
    targets = _grid(puma)[::16]
    result = puma.ik(targets)
    assert result.converged.all() and result.orientation_residual is None
    # The wrist centre does not depend on joints 4-6, so the minimiser leaves them at q*.
    torch.testing.assert_close(result.q[:, 3:], puma.default_q[3:].expand(len(targets), 3),
                               rtol=0, atol=1e-9)
    for x, q in zip(targets.numpy(), result.q.numpy()):
        pose = np.eye(4)
        pose[:3, 3] = x
        np.testing.assert_allclose(q[:3], puma_ik(pose, True, True, False)[:3], atol=1e-7)


def test_puma_unreachable_and_off_branch_targets(puma):
    # Behind the robot: the right-handed arm needs q1 = 180 deg (limit 160 deg); the
    # left-handed arm reaches it with q1 of about -33 deg.
    behind, far = torch.tensor([-0.5, 0.15, 0.0], dtype=F64), torch.tensor([2.0, 0, 0], dtype=F64)
    targets = torch.stack([behind, far])
    result = puma.ik(targets, orientation=puma.default_rotation)
    assert not result.converged.any()
    reach = math.hypot(0.4318 + math.hypot(0.0203, 0.4318), 0.15005)  # farthest wrist centre
    assert result.residual[1] >= 2.0 - reach - 1e-9
    _assert_within_limits(puma, result.q)
    anywhere = puma.ik(behind, orientation=puma.default_rotation, branch=ArmBranch())
    assert anywhere.converged and anywhere.on_branch is None
    assert not puma.branch.contains(puma.jacobian(anywhere.q))


def test_puma_trajectory_is_continuous_without_wraps(puma):
    # Spin the tool about its own axis by 300 deg at a fixed position: joint 6 must turn
    # continuously (its range is +-266 deg); pointwise IK would wrap it towards q*.
    steps = 151
    angle = torch.linspace(-150, 150, steps, dtype=F64).deg2rad()
    spin = torch.zeros(steps, 3, 3, dtype=F64)
    spin[:, 0, 0], spin[:, 0, 1], spin[:, 1, 0], spin[:, 1, 1] = (
        angle.cos(), -angle.sin(), angle.sin(), angle.cos())
    spin[:, 2, 2] = 1
    poses = torch.eye(4, dtype=F64).repeat(steps, 1, 1)
    poses[:, :3, :3] = puma.default_rotation @ spin
    poses[:, :3, 3] = torch.tensor([0.6, -0.1, 0.0], dtype=F64)
    result = puma.ik(poses, trajectory=True)
    assert result.converged.all() and result.on_branch.all()
    step = result.q.diff(dim=0).abs().max(0).values
    assert step.max() < 0.05
    total = (result.q[-1] - result.q[0])[5]
    assert abs(abs(float(total)) - math.radians(300)) < 1e-6


def test_puma_figure8_trajectories_batched(puma):
    t = torch.linspace(0, 2, 201, dtype=F64)
    centre = torch.tensor([0.62, 0.0, -0.05], dtype=F64)
    curves = [centre + torch.stack([torch.zeros_like(t), amp * torch.sin(math.pi * t),
                                    amp * torch.sin(2 * math.pi * t)], -1) for amp in (0.1, 0.3)]
    targets = torch.stack(curves)  # (2, T, 3)
    result = puma.ik(targets, orientation=puma.default_rotation, trajectory=True)
    assert result.q.shape == (2, 201, 6) and result.converged.all() and result.on_branch.all()
    assert result.q.diff(dim=1).abs().max() < 0.05
    single = puma.ik(targets[1], orientation=puma.default_rotation, trajectory=True)
    torch.testing.assert_close(single.q, result.q[1], rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- generic chains
CHAIN = """<robot name="slider">
  <link name="world"/><link name="tx"/><link name="ty"/><link name="tz"/><link name="r"/>
  <link name="hand"/>
  <joint name="px" type="prismatic"><parent link="world"/><child link="tx"/>
    <axis xyz="1 0 0"/></joint>
  <joint name="py" type="prismatic"><parent link="tx"/><child link="ty"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="pz" type="prismatic"><parent link="ty"/><child link="tz"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="rz" type="revolute"><parent link="tz"/><child link="r"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="tool" type="fixed"><parent link="r"/><child link="hand"/>
    <origin xyz="0.3 0 0"/></joint>
</robot>"""


def _slider_optimum(target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Closed form up to one root: x = p - L u(t), so minimise over t alone."""
    length = 0.3
    px, py = target[:2]
    grad = lambda t: (weights[0] * (length * np.cos(t) - px) * -length * np.sin(t)  # noqa: E731
                      + weights[1] * (length * np.sin(t) - py) * length * np.cos(t)
                      + weights[3] * t)
    cost = lambda t: (weights[0] * (px - length * np.cos(t)) ** 2  # noqa: E731
                      + weights[1] * (py - length * np.sin(t)) ** 2 + weights[3] * t ** 2)
    ts = np.linspace(-math.pi, math.pi, 20001)
    t0 = ts[np.argmin(cost(ts))]
    lo, hi = t0 - 1e-3, t0 + 1e-3
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if grad(lo) * grad(mid) > 0 else (lo, mid)
    t = (lo + hi) / 2
    return np.array([px - length * math.cos(t), py - length * math.sin(t), target[2], t])


@pytest.mark.parametrize("weights", [[1.0, 1.0, 1.0, 1.0], [1.0, 3.0, 1.0, 0.2]])
def test_prismatic_chain_redundancy_closed_form(weights):
    robot = Robot.from_urdf_string(CHAIN)
    targets = torch.tensor([[0.4, 0.2, -0.1], [-0.3, 0.5, 0.2], [0.05, -0.02, 0.0]], dtype=F64)
    w = torch.tensor(weights, dtype=F64)
    result = robot.ik(targets, weights=w)
    assert result.converged.all()
    expected = np.stack([_slider_optimum(x, np.array(weights)) for x in targets.numpy()])
    np.testing.assert_allclose(result.q.numpy(), expected, atol=1e-8)


def _skeleton_urdf(num_balls: int, length: float = 0.12) -> str:
    """Root translation (3 prismatic joints) + ball joints as 3 revolute joints on zero-length
    links, without limits: the kind of chain generated from a BVH skeleton."""
    links, joints, parent = ['<link name="root"/>'], [], "root"
    for name, axis in (("tx", "1 0 0"), ("ty", "0 1 0"), ("tz", "0 0 1")):
        links.append(f'<link name="{name}"/>')
        joints.append(f'<joint name="{name}" type="prismatic"><parent link="{parent}"/>'
                      f'<child link="{name}"/><axis xyz="{axis}"/></joint>')
        parent = name
    for ball in range(num_balls):
        for k, axis in enumerate(("0 0 1", "1 0 0", "0 1 0")):
            name = f"b{ball}_{k}"
            origin = f'<origin xyz="0 {length} 0"/>' if k == 0 and ball > 0 else ""
            links.append(f'<link name="{name}"/>')
            joints.append(f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
                          f'<child link="{name}"/>{origin}<axis xyz="{axis}"/></joint>')
            parent = name
    links.append('<link name="hand"/>')
    joints.append(f'<joint name="hand" type="fixed"><parent link="{parent}"/>'
                  f'<child link="hand"/><origin xyz="0 {length} 0"/></joint>')
    return '<robot name="skeleton">' + "".join(links + joints) + "</robot>"


def test_long_skeleton_chain_reaches_kkt_points(monkeypatch):
    robot = Robot.from_urdf_string(_skeleton_urdf(8))  # 27 joints
    generator = torch.Generator().manual_seed(5)
    q = (torch.rand(40, robot.dof, generator=generator, dtype=F64) - 0.5) * 0.8
    weights = 1 + torch.rand(robot.dof, generator=generator, dtype=F64)
    result = robot.ik(robot.fk(q), weights=weights)
    assert result.converged.all() and result.residual.max() <= 1e-9
    # KKT: W (q - q*) lies in the row space of the position Jacobian.
    jac = robot.jacobian(result.q)[:, :3]
    gradient = weights * (result.q - robot.default_q)
    projected = gradient - (torch.linalg.pinv(jac) @ (jac @ gradient.unsqueeze(-1))).squeeze(-1)
    assert projected.abs().max() < 1e-7
    # Solving in memory-bounded blocks gives the same solutions.
    monkeypatch.setattr("motionlatent.kinematics.ik.solver._BLOCK_ELEMENTS", 3 * 27 ** 2 * 7)
    blocked = robot.ik(robot.fk(q), weights=weights)
    torch.testing.assert_close(blocked.q, result.q, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["puma560", "slider"])
def test_position_hessian_matches_finite_differences(name):
    robot = Robot.load(name) if name == "puma560" else Robot.from_urdf_string(CHAIN)
    generator = torch.Generator().manual_seed(4)
    q = (torch.rand(3, robot.dof, generator=generator, dtype=F64) - 0.5) * 2
    hess = position_hessian(robot.jacobian(q), robot.joint_is_revolute)
    h = 1e-6
    for i in range(robot.dof):
        step = torch.zeros(robot.dof, dtype=F64)
        step[i] = h
        numeric = (robot.jacobian(q + step) - robot.jacobian(q - step))[:, :3] / (2 * h)
        torch.testing.assert_close(hess[..., :, i], numeric, rtol=0, atol=1e-8)
    torch.testing.assert_close(hess, hess.transpose(-1, -2))


# --------------------------------------------------------------------------- validation
def test_bad_ik_inputs(planar, puma):
    x = torch.zeros(3, dtype=F64)
    cases = [
        (dict(targets=torch.zeros(4, 2, dtype=F64)), ValueError, r"\(\.\.\., 3\).*\(4, 2\)"),
        (dict(targets=torch.tensor([math.nan, 0, 0], dtype=F64)), ValueError, "targets contains"),
        (dict(targets=torch.eye(4, dtype=F64), orientation=torch.eye(3, dtype=F64)), ValueError,
         "already fix the rotation"),
        (dict(targets=x, orientation=2 * torch.eye(3, dtype=F64)), ValueError, "rotation matr"),
        (dict(targets=x, orientation=torch.eye(2, dtype=F64)), ValueError, r"shape \(3, 3\)"),
        (dict(targets=x, weights=torch.tensor([1.0, -1.0, 1.0], dtype=F64)), ValueError,
         "weights must be 3 positive"),
        (dict(targets=x, weights=torch.ones(4, dtype=F64)), ValueError, "weights must be 3"),
        (dict(targets=x, q0=torch.zeros(4, dtype=F64)), ValueError, r"q0 must have shape"),
        (dict(targets=x.expand(2, 3), q0=torch.zeros(3, 3, dtype=F64)), ValueError,
         "does not broadcast"),
        (dict(targets=x, trajectory=True), ValueError, r"\(\.\.\., T, 3\)"),
        (dict(targets=x, tol=0.0), ValueError, "tol must be"),
        (dict(targets=x, max_iters=0), ValueError, "max_iters"),
        (dict(targets=x, branch=ArmBranch(righty=True)), ValueError, "6-joint revolute arm"),
        (dict(targets=x, branch="righty"), TypeError, "ArmBranch"),
        (dict(targets=torch.zeros(3, dtype=torch.int64)), TypeError, "floating-point"),
    ]
    for kwargs, error, message in cases:
        with pytest.raises(error, match=message):
            planar.ik(**kwargs)
    bad_pose = torch.eye(4, dtype=F64)
    bad_pose[3, 0] = 1.0
    with pytest.raises(ValueError, match="bottom row"):
        puma.ik(bad_pose)
