"""The explorer's computations (no browser): poses, synthesis, bodies from exports."""

from __future__ import annotations

import pytest
import torch

from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.gplvm import GPLVM, init_pca
from motionlatent.export import export_latent_space, load_latent_space
from motionlatent.kinematics import Robot
from motionlatent.viewer import ExplorerSession, RobotBody, body_from_metadata


def test_pose_is_the_decoded_joint_vector_and_its_forward_kinematics(planar_space):
    model, robot = planar_space
    session = ExplorerSession(model, RobotBody(robot))
    z = torch.tensor([0.05, -0.02], dtype=torch.float64)
    pose = session.pose(z)
    with torch.no_grad():
        mean, variance = model.predict(z[None])
    torch.testing.assert_close(pose.joints, mean[0])
    # The last point is the end effector, the first the base; the points are the chain.
    torch.testing.assert_close(pose.points[-1], robot.fk(mean[0]))
    torch.testing.assert_close(pose.points[0], torch.zeros(3, dtype=torch.float64))
    lengths = (pose.points[1:] - pose.points[:-1]).norm(dim=-1)
    assert sorted(x for x in lengths.tolist() if x > 1e-9) == pytest.approx([0.8, 1.0, 1.2])
    assert pose.confidence == pytest.approx(float(1 - variance[0] / model.signal_variance.detach()))


def test_synthesis_is_the_modulated_dmp_rollout_decoded(planar_space):
    model, robot = planar_space
    session = ExplorerSession(model, RobotBody(robot), dt=0.02)
    Z1 = model.Z.detach()[40:80]
    goal = [float(Z1[-1, 0]) + 0.1, float(Z1[-1, 1]) - 0.05]
    result = session.synthesise(1, g=goal)
    expected = DiscreteDMP().fit(Z1[None], dt=0.02).modulate(
        g=torch.tensor([goal], dtype=torch.float64)).rollout()[0][0]
    torch.testing.assert_close(result.Z, expected)
    torch.testing.assert_close(result.Z[-1], torch.tensor(goal, dtype=torch.float64),
                               atol=2e-3, rtol=0)
    torch.testing.assert_close(result.joints, model.predict(expected)[0])
    torch.testing.assert_close(result.points[:, -1], robot.fk(result.joints))
    # Unmodulated, it reproduces the demonstration.
    torch.testing.assert_close(session.synthesise(1).Z, Z1, atol=1e-6, rtol=0)


def test_periodic_policy_is_modulated_by_amplitude_and_baseline(planar_space):
    _, robot = planar_space
    t = torch.linspace(0, 2, 101, dtype=torch.float64)[:, None]  # two periods
    phase = 2 * torch.pi * t
    Y = torch.cat([0.5 + 0.3 * torch.sin(phase), 0.8 + 0.2 * torch.cos(phase),
                   0.1 * torch.sin(2 * phase)], dim=1)
    model = GPLVM(Y, 2, Z_init=init_pca, sequence_lengths=[101])
    session = ExplorerSession(model, RobotBody(robot), policy=PeriodicDMP(), dt=0.02)
    assert set(session.default_parameters(0)) == {"A", "z_m"}
    base = session.synthesise(0)
    half = session.synthesise(0, A=[0.5, 0.5])
    centre = session.default_parameters(0)["z_m"]
    centre = torch.tensor(centre, dtype=torch.float64)
    # A scales the oscillation about z_m exactly.
    torch.testing.assert_close(half.Z - centre, 0.5 * (base.Z - centre))


def test_bad_requests_name_the_problem(planar_space):
    model, robot = planar_space
    session = ExplorerSession(model, RobotBody(robot))
    with pytest.raises(ValueError, match="demonstration 7 does not exist"):
        session.synthesise(7)
    with pytest.raises(ValueError, match="unknown modulation parameter.*'A'"):
        session.synthesise(0, A=[1.0, 1.0])
    with pytest.raises(ValueError, match="two finite numbers"):
        session.pose([0.1, float("nan")])


def test_body_from_an_export_rebuilds_the_robot(planar_space, tmp_path):
    model, robot = planar_space
    export_latent_space(model, tmp_path / "a.pt", metadata={"urdf": robot.urdf_text})
    export_latent_space(model, tmp_path / "b.pt", metadata={"robot": "planar3"})
    for name in ("a.pt", "b.pt"):
        space = load_latent_space(tmp_path / name)
        body = body_from_metadata(space.metadata, space.Y.shape[-1])
        q = torch.tensor([0.2, -0.4, 0.9], dtype=torch.float64)
        torch.testing.assert_close(body.points(q)[-1], robot.fk(q))
    with pytest.raises(ValueError, match="names no body"):
        body_from_metadata({"dataset": "x"}, 3)
    with pytest.raises(ValueError, match="6 joints but .* 3 dimensions"):
        body_from_metadata({"robot": "puma560"}, 3)


def test_a_grid_space_has_nothing_to_synthesise(planar_space):
    model, robot = planar_space
    grid = GPLVM(model.Y.detach() * 1.0, 2, Z_init=init_pca)
    session = ExplorerSession(grid, RobotBody(Robot.load("planar3")))
    assert session.demonstrations == []
    (u0, u1), (v0, v1) = session.bounds()
    assert u1 - u0 == pytest.approx(v1 - v0)  # square: equal aspect


@pytest.mark.mocap
def test_skeleton_from_an_export_poses_like_the_punch_set(tmp_path):
    from motionlatent.data import load_punches, mocap_file
    from motionlatent.viewer import SkeletonBody, skeleton_metadata

    # The CMU excerpt ships (compressed): this runs on every install.
    punches = load_punches(mocap_file("cmu_14_03_excerpt.bvh"))
    model = GPLVM(torch.cat(punches.Y_list), 2, Z_init=init_pca,
                  sequence_lengths=[len(y) for y in punches.Y_list])
    export_latent_space(model, tmp_path / "p.pt",
                        metadata={"skeleton": skeleton_metadata(punches)})
    space = load_latent_space(tmp_path / "p.pt")
    body = body_from_metadata(space.metadata, space.Y.shape[-1])
    Y = punches.Y_list[1]
    # Rebuilt from the BVH text and the joint map: the same skeleton (to BVH text precision).
    torch.testing.assert_close(body.points(Y), punches.joint_positions(Y), atol=1e-6, rtol=0)
    assert body.tip == punches.skeleton.bvh.joint_index(punches.hand)
    direct = SkeletonBody.from_punches(punches)
    # A tree: one segment per joint but the root.
    assert body.segments == direct.segments
    assert len(body.segments) == len(punches.skeleton.bvh.joint_names) - 1
