"""Robot loading, forward kinematics and Jacobians against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers.kinematics_reference import PUMA_LIMITS_DEG, planar_fk, puma_fk

from motionlatent._paths import urdf_dir
from motionlatent.kinematics import ArmBranch, Robot

F64 = torch.float64


def _random_q(robot: Robot, num: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    lower, upper = robot.joint_limits.clamp(-math.pi, math.pi).unbind(-1)
    return lower + torch.rand(num, robot.dof, generator=generator, dtype=F64) * (upper - lower)


def test_puma_fk_matches_dh_product_to_1e9(puma):
    q = _random_q(puma, 300)
    expected = np.stack([puma_fk(qi) for qi in q.numpy()])
    poses = puma.fk_pose(q)
    assert np.abs(poses.numpy() - expected).max() < 1e-12  # float64 frames: rounding only
    assert torch.equal(puma.fk(q), poses[:, :3, 3])


def test_puma_sanity_values(puma):
    # The values (d1 = 0, no tool): y is -d3 = -0.15005 ("-0.1500" rounded).
    zero = puma.fk(torch.zeros(6, dtype=F64))
    ready = puma.fk(torch.tensor([0, math.pi / 2, -math.pi / 2, 0, 0, 0], dtype=F64))
    torch.testing.assert_close(zero, torch.tensor([0.4521, -0.15005, 0.4318], dtype=F64),
                               rtol=0, atol=1e-12)
    torch.testing.assert_close(ready, torch.tensor([0.0203, -0.15005, 0.8636], dtype=F64),
                               rtol=0, atol=1e-12)


def test_puma_description(puma):
    assert puma.name == "puma560" and puma.dof == 6 and puma.end_effector == "flange"
    assert puma.joint_names == [f"joint{i}" for i in range(1, 7)]
    expected = torch.deg2rad(torch.tensor(PUMA_LIMITS_DEG, dtype=F64))
    torch.testing.assert_close(puma.joint_limits, expected, rtol=0, atol=1e-15)
    assert puma.branch == ArmBranch(righty=True, elbow_up=True, wrist_flip=False)
    # q* = (0, 45, -180, 0, -45, 0) deg: the tool (flange z axis) points straight down.
    torch.testing.assert_close(puma.default_q, torch.tensor(
        [0, math.pi / 4, -math.pi, 0, -math.pi / 4, 0], dtype=F64))
    torch.testing.assert_close(puma.default_rotation[:, 2],
                               torch.tensor([0.0, 0.0, -1.0], dtype=F64), rtol=0, atol=1e-12)
    torch.testing.assert_close(puma.default_rotation,
                               torch.from_numpy(puma_fk(puma.default_q.numpy())[:3, :3]))
    assert puma.metadata["task_grid"] == {"centre": (0.62, 0.0, 0.0), "spacing": 0.027,
                                          "shape": (16, 16), "plane": "xy"}


def test_planar_fk_closed_form(planar):
    q = _random_q(planar, 200)
    poses = planar.fk_pose(q)
    torch.testing.assert_close(poses[:, :2, 3], torch.from_numpy(planar_fk(q.numpy())),
                               rtol=0, atol=1e-12)
    assert (poses[:, 2, 3] == 0).all()
    angle = q.sum(-1)
    rotation = torch.zeros(200, 3, 3, dtype=F64)
    rotation[:, 0, 0], rotation[:, 0, 1] = angle.cos(), -angle.sin()
    rotation[:, 1, 0], rotation[:, 1, 1] = angle.sin(), angle.cos()
    rotation[:, 2, 2] = 1
    torch.testing.assert_close(poses[:, :3, :3], rotation, rtol=0, atol=1e-12)
    assert planar.metadata["task_grid"]["centre"] == (1.6, 0.0, 0.0)
    torch.testing.assert_close(planar.default_q, torch.tensor([-0.9, 1.9, 0.7], dtype=F64))
    assert torch.equal(planar.ik_weights, torch.ones(3, dtype=F64))
    assert planar.branch is None


def _rotation_log_vee(rotation: np.ndarray) -> np.ndarray:
    skew = (rotation - rotation.T) / 2
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


@pytest.mark.parametrize("name", ["planar3", "puma560"])
def test_jacobian_matches_finite_differences(name):
    robot = Robot.load(name)
    q = _random_q(robot, 5, seed=3)
    jac = robot.jacobian(q).numpy()
    h = 1e-6
    for b in range(len(q)):
        for i in range(robot.dof):
            step = torch.zeros(robot.dof, dtype=F64)
            step[i] = h
            plus, minus = robot.fk_pose(q[b] + step).numpy(), robot.fk_pose(q[b] - step).numpy()
            linear = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
            angular = _rotation_log_vee(plus[:3, :3] @ minus[:3, :3].T) / (2 * h)
            np.testing.assert_allclose(jac[b, :3, i], linear, atol=1e-8)
            np.testing.assert_allclose(jac[b, 3:, i], angular, atol=1e-8)


@pytest.mark.parametrize("shape", [(), (4,), (2, 3)])
def test_batch_shapes_and_batched_equals_looped(puma, shape):
    q = _random_q(puma, max(1, math.prod(shape)), seed=5).reshape(*shape, 6)
    assert puma.fk(q).shape == (*shape, 3)
    assert puma.fk_pose(q).shape == (*shape, 4, 4)
    assert puma.jacobian(q).shape == (*shape, 6, 6)
    flat = q.reshape(-1, 6)
    looped = torch.stack([puma.jacobian(qi) for qi in flat]).reshape(*shape, 6, 6)
    torch.testing.assert_close(puma.jacobian(q), looped, rtol=0, atol=1e-15)


def test_large_batches_are_chunked_consistently(planar):
    q = _random_q(planar, 20000, seed=6)
    torch.testing.assert_close(planar.fk(q)[-5:], planar.fk(q[-5:]), rtol=0, atol=1e-15)


def test_dtype_follows_input(puma):
    q = _random_q(puma, 8, seed=7)
    out = puma.fk(q.float())
    assert out.dtype == torch.float32 and puma.jacobian(q.float()).dtype == torch.float32
    torch.testing.assert_close(out.double(), puma.fk(q), rtol=0, atol=1e-5)
    assert puma.fk(q).dtype == F64


def test_fk_is_differentiable(planar):
    q = _random_q(planar, 3, seed=8).requires_grad_(True)
    planar.fk(q)[:, 0].sum().backward()
    torch.testing.assert_close(q.grad, planar.jacobian(q.detach())[:, 0, :])


def test_load_unknown_name_lists_available():
    assert {"planar3", "puma560"} <= set(Robot.available())
    with pytest.raises(ValueError, match=r"unknown robot 'ur5'.*planar3.*puma560"):
        Robot.load("ur5")


def test_from_urdf_path_and_end_effector(puma):
    robot = Robot.from_urdf(urdf_dir() / "puma560.urdf", end_effector="link3")
    assert robot.dof == 3 and robot.end_effector == "link3"
    q = _random_q(puma, 4, seed=9)
    # link3 is DH frame 2 rotated by q3: its origin is the elbow, DH frame 2's origin.
    expected = np.stack([puma_fk(qi, upto=2)[:3, 3] for qi in q.numpy()])
    np.testing.assert_allclose(robot.fk(q[:, :3]).numpy(), expected, atol=1e-12)


GENERATED = """<robot name="gen">
  <link name="world"/><link name="tx"/><link name="ty"/><link name="tz"/>
  <link name="r1"/><link name="r2"/><link name="hand"/><link name="other"/>
  <joint name="px" type="prismatic"><parent link="world"/><child link="tx"/>
    <axis xyz="1 0 0"/></joint>
  <joint name="py" type="prismatic"><parent link="tx"/><child link="ty"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="pz" type="prismatic"><parent link="ty"/><child link="tz"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="rz" type="revolute"><parent link="tz"/><child link="r1"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="ry" type="continuous"><parent link="r1"/><child link="r2"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="tool" type="fixed"><parent link="r2"/><child link="hand"/>
    <origin xyz="0.3 0 0"/></joint>
  <joint name="side" type="revolute"><parent link="r1"/><child link="other"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="0" velocity="0"/></joint>
</robot>"""


def test_generated_urdf_without_metadata():
    robot = Robot.from_urdf_string(GENERATED, end_effector="hand", name="skeleton")
    assert robot.name == "skeleton" and robot.joint_names == ["px", "py", "pz", "rz", "ry"]
    assert torch.isinf(robot.joint_limits).all()
    assert robot.joint_is_revolute.tolist() == [False, False, False, True, True]
    assert torch.equal(robot.default_q, torch.zeros(5, dtype=F64))
    assert torch.equal(robot.ik_weights, torch.ones(5, dtype=F64))
    q = torch.tensor([0.1, -0.2, 0.3, 0.5, 0.4], dtype=F64)
    # tip = t + Rz(rz) Ry(ry) (0.3, 0, 0)
    rz, ry = 0.5, 0.4
    tip = np.array([0.1, -0.2, 0.3]) + 0.3 * np.array(
        [math.cos(rz) * math.cos(ry), math.sin(rz) * math.cos(ry), -math.sin(ry)])
    np.testing.assert_allclose(robot.fk(q).numpy(), tip, atol=1e-15)
    with pytest.raises(ValueError, match="several leaf links"):
        Robot.from_urdf_string(GENERATED)


def _random_chain_urdf(seed: int) -> str:
    """A 7-joint chain with tilted, +-z and prismatic axes, rotated origins, fixed joints."""
    rng = np.random.default_rng(seed)
    axes = ["0 0 1", "0 0 -1", "1 0 0", "0 -1 0"] + [
        " ".join(f"{v:.6f}" for v in rng.normal(size=3)) for _ in range(3)]
    types = ["revolute", "prismatic", "revolute", "revolute", "prismatic", "revolute",
             "continuous"]
    links, joints, parent = ['<link name="l0"/>'], [], "l0"
    for i, (axis, kind) in enumerate(zip(axes, types)):
        for tag, joint_type in (("f", "fixed"), ("j", kind)) if i in (2, 5) else (("j", kind),):
            child = f"{tag}{i}"
            xyz = " ".join(f"{v:.4f}" for v in rng.uniform(-0.3, 0.3, 3))
            rpy = " ".join(f"{v:.4f}" for v in rng.uniform(-3, 3, 3))
            limit = ('<limit lower="-2" upper="2" effort="0" velocity="0"/>'
                     if joint_type in ("revolute", "prismatic") else "")
            links.append(f'<link name="{child}"/>')
            joints.append(f'<joint name="{tag}{i}" type="{joint_type}"><parent link="{parent}"/>'
                          f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
                          f'<axis xyz="{axis}"/>{limit}</joint>')
            parent = child
    links.append('<link name="tool"/>')
    joints.append(f'<joint name="tool" type="fixed"><parent link="{parent}"/><child link="tool"/>'
                  '<origin xyz="0.1 0.2 0.3" rpy="0.4 0.5 0.6"/></joint>')
    return f'<robot name="random">{"".join(links)}{"".join(joints)}</robot>'


@pytest.mark.parametrize("seed", [0, 1])
def test_fk_matches_pytorch_kinematics_tree_kernel(seed):
    """The serial product equals pytorch-kinematics' own FK of the same chain, any axes."""
    robot = Robot.from_urdf_string(_random_chain_urdf(seed))
    assert robot.dof == 7
    q = _random_q(robot, 500, seed=seed)
    chain = robot.chain()
    frames = chain.forward_kinematics_tensor(q)[chain.frame_to_idx[robot.joint_links[-1]]]
    tool = torch.tensor([[0.1, 0.2, 0.3]], dtype=F64)  # tail offset, checked through fk
    expected = frames @ robot._tail
    torch.testing.assert_close(robot.fk_pose(q), expected, rtol=0, atol=1e-14)
    torch.testing.assert_close(robot.fk(q) - frames[:, :3, 3],
                               (frames[:, :3, :3] @ tool.T).squeeze(-1), rtol=0, atol=1e-14)
    assert robot.fk_pose(q[:0]).shape == (0, 4, 4)


def test_zero_defaults_are_clipped_to_limits():
    text = GENERATED.replace('<axis xyz="0 0 1"/></joint>\n  <joint name="ry"',
                             '<axis xyz="0 0 1"/><limit lower="0.2" upper="1" effort="0" '
                             'velocity="0"/></joint>\n  <joint name="ry"')
    robot = Robot.from_urdf_string(text, end_effector="hand")
    assert robot.default_q.tolist() == [0, 0, 0, 0.2, 0]


@pytest.mark.parametrize(("text", "message"), [
    ("<robot name='x'><link name='a'></robot>", "malformed URDF"),
    ("<rob name='x'/>", "expected <robot>"),
    ("<robot name='x'><link name='a'/><link name='a'/></robot>", "duplicate link names"),
    ("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>"
     "<child link='b'/></joint></robot>", "child link 'b'"),
    ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'>"
     "<parent link='a'/><child link='b'/></joint></robot>", "type 'floating'"),
    ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='fixed'>"
     "<parent link='a'/><child link='b'/></joint></robot>", "no movable joint"),
])
def test_bad_urdf_text(text, message):
    with pytest.raises(ValueError, match=message):
        Robot.from_urdf_string(text)


def test_bad_metadata():
    # Metadata vectors hold one value per movable joint of the URDF (document order).
    text = GENERATED.replace('<robot name="gen">', '<robot name="gen"><motionlatent>'
                             '<default_q value="0 0 0"/></motionlatent>')
    with pytest.raises(ValueError, match=r"default_q value=.*6 finite numbers"):
        Robot.from_urdf_string(text, end_effector="hand")
    text = GENERATED.replace('<robot name="gen">', '<robot name="gen"><motionlatent>'
                             '<ik_weights value="1 2 3 4 5 -1"/></motionlatent>')
    robot = Robot.from_urdf_string(text, end_effector="hand")  # "side" is not on the chain
    assert robot.ik_weights.tolist() == [1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match="ik_weights must be positive"):
        Robot.from_urdf_string(text, end_effector="other")
    single_chain = GENERATED[:GENERATED.index('  <joint name="side"')].replace(
        '<link name="other"/>', '') + "</robot>"
    text = single_chain.replace('<robot name="gen">', '<robot name="gen"><motionlatent>'
                                '<arm_branch righty="true"/></motionlatent>')
    with pytest.raises(ValueError, match="6-joint revolute arm"):
        Robot.from_urdf_string(text, end_effector="hand")


def test_bad_files_and_end_effector(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        Robot.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ValueError, match=r"unknown end_effector link 'hand2'.*links are"):
        Robot.from_urdf(urdf_dir() / "planar3.urdf", end_effector="hand2")
    with pytest.raises(TypeError, match="URDF XML as a str"):
        Robot.from_urdf_string(b"<robot/>")


def test_bad_joint_values(planar):
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\).*got \(2, 4\)"):
        planar.fk(torch.zeros(2, 4, dtype=F64))
    with pytest.raises(ValueError, match="NaN or inf"):
        planar.jacobian(torch.tensor([0.0, math.nan, 0.0], dtype=F64))
    with pytest.raises(TypeError, match="floating-point"):
        planar.fk_pose(torch.zeros(3, dtype=torch.int64))
