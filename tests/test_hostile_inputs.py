"""Hostile inputs at the public boundary: each ends in a named error or documented behaviour.

One table per class of issue 14: escaping or colliding file names, silent wrong answers,
errors raised inside dependencies, and edge sizes / deep nesting. Every row says what the
input is and what must happen (the exception and the words its message must contain, or
a check of the result). The writers' fault injection is in ``test_writer_faults.py``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from helpers.writer_cases import small_bvh
from motionlatent._io import path_within, safe_filename, unique_filenames
from motionlatent.data import load_punches
from motionlatent.data.bvh import format_bvh, parse_bvh, read_bvh
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.evaluation import nmse
from motionlatent.experiments.punch import PunchResult
from motionlatent.export import MAX_METADATA_DEPTH, export_latent_space
from motionlatent.gplvm import GPLVM
from motionlatent.kinematics import Robot
from motionlatent.training import CSVLogger, GPLVMLitModule, Trainer, fit_latent_space


# ----------------------------------------------------------------------------- builders
def chain_urdf(num_joints: int, *, joint: str | None = None) -> str:
    """A planar chain of revolute z joints, 0.1 m apart along x; ``joint`` replaces the
    first joint's XML (for broken variants)."""
    links = "".join(f'<link name="l{i}"/>' for i in range(num_joints + 1))
    joints = [
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
        f'<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        for i in range(num_joints)
    ]
    if joint is not None:
        joints[0] = joint
    return f'<robot name="chain">{links}{"".join(joints)}</robot>'


def broken_joint(**parts: str) -> str:
    """The first joint of :func:`chain_urdf` with some of its parts replaced."""
    xml = {"name": ' name="j0"', "type": ' type="revolute"', "parent": '<parent link="l0"/>',
           "child": '<child link="l1"/>', "origin": '<origin xyz="0.1 0 0"/>',
           "axis": '<axis xyz="0 0 1"/>',
           "limit": '<limit lower="-3" upper="3" effort="1" velocity="1"/>'}
    xml.update(parts)
    return (f'<joint{xml["name"]}{xml["type"]}>{xml["parent"]}{xml["child"]}{xml["origin"]}'
            f'{xml["axis"]}{xml["limit"]}</joint>')


def deep_bvh(depth: int, frames: int = 2, frames_line: str | None = None) -> str:
    """A BVH hierarchy ``depth`` joints deep below the root."""
    lines = ["HIERARCHY", "ROOT Hips", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"]
    for i in range(depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * (depth + 1)
    values = " ".join(["1.5"] * (6 + 3 * depth))
    lines += ["MOTION", frames_line or f"Frames: {frames}", "Frame Time: 0.01"]
    lines += [values] * frames
    return "\n".join(lines) + "\n"


def curve(scale: float = 1.0, shift: float = 0.0) -> torch.Tensor:
    t = torch.linspace(0.0, 6.0, 60, dtype=torch.float64)
    return scale * torch.stack([t.sin(), t.cos(), (2 * t).sin() + shift, t / 6], dim=1)


def demo_dmp() -> DiscreteDMP:
    t = torch.linspace(0.0, 1.0, 50, dtype=torch.float64)
    return DiscreteDMP().fit(torch.stack([t, t ** 2], dim=-1)[None], dt=0.02)


def nested(depth: int) -> dict:
    root: dict = {}
    node = root
    for _ in range(depth):
        node["a"] = {}
        node = node["a"]
    return root


def checkpoint_of(model: GPLVM, path: Path) -> Path:
    trainer = Trainer(max_steps=1, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(model))
    trainer.save_checkpoint(path)
    return path


def resume(model: GPLVM, path: Path) -> None:
    Trainer(max_steps=2, enable_progress_bar=False).fit(GPLVMLitModule(model), ckpt_path=path)


# ------------------------------------------------------ 1. names and paths that escape
def fake_punch_result(labels: list[str]) -> SimpleNamespace:
    """What ``PunchResult.export_bvh`` reads: generated movements, labels, captured ``Y`` and
    ``punches.to_bvh`` (here writing a tiny BVH)."""
    from motionlatent.data.bvh import write_bvh

    Y = [torch.zeros(3, 2, dtype=torch.float64) for _ in labels]
    return SimpleNamespace(
        labels=labels, Y=Y,
        generated=lambda: {f"fitted_{labels[0]}": Y[0]},
        punches=SimpleNamespace(to_bvh=lambda movement, path: write_bvh(small_bvh(0, 3), path)))


@pytest.mark.parametrize("name, safe", [("../../x", "_.._x"), ("left hook", "left_hook"),
                                        ("a\x00b", "a_b"), ("..", None), ("", None),
                                        ("/", None), ("é", None), ("x" * 256, None)])
def test_safe_filename(name, safe) -> None:
    if safe is None:
        with pytest.raises(ValueError, match="punch label"):
            safe_filename(name, "punch label")
    else:
        assert safe_filename(name, "punch label") == safe


@pytest.mark.parametrize("labels", [["../../x", "low"], ["/etc/passwd", "..", "a b\x00c"],
                                    ["..\\..\\win", "~user"]],
                         ids=["dotdot", "absolute", "windows"])
def test_punch_labels_never_leave_the_run_folder(labels, tmp_path) -> None:
    run = tmp_path / "run"
    paths = PunchResult.export_bvh(fake_punch_result(labels), run)
    assert len(paths) == len(labels) + 1
    for path in paths:
        assert path.parent == run.resolve() and path.is_file()
        assert path.name == safe_filename(path.name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("call, error, words", [
    (lambda tmp: PunchResult.export_bvh(fake_punch_result(["a/b", "a_b"]), tmp / "run"),
     ValueError, "both become the file name"),
    (lambda tmp: load_punches(small_bvh(), frame_ranges={"a/b": (0, 50), "a_b": (60, 120)}),
     ValueError, "both become the file name"),
    (lambda tmp: load_punches(small_bvh(), frame_ranges={"///": (0, 50)}),
     ValueError, "gives no usable file name"),
    (lambda tmp: load_punches(small_bvh(), frame_ranges={"x" * 300: (0, 50)}),
     ValueError, "longer than 255 bytes"),
    (lambda tmp: CSVLogger(tmp, "../metrics.csv"), ValueError, "plain file name"),
    (lambda tmp: path_within(tmp / "run", "../x"), ValueError, "lies outside its folder"),
    (lambda tmp: unique_filenames(["", "ok"]), ValueError, "gives no usable file name"),
], ids=["export-collision", "label-collision", "label-empty", "label-long", "logger-escape",
        "path-within", "empty-name"])
def test_bad_names_are_refused_before_anything_is_written(call, error, words, tmp_path) -> None:
    with pytest.raises(error, match=words):
        call(tmp_path)
    assert not (tmp_path / "run").exists()
    assert not any(tmp_path.parent.glob("x*"))


@pytest.mark.slow
def test_a_sweep_override_with_dotdot_stays_in_the_sweep_folder(tmp_path) -> None:
    """Hydra named a sweep job's folder after its overrides, so ``/`` and ``..`` in a value
    made it ``multirun/ESCAPED,...``, outside the sweep folder; jobs are numbered now."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]),
           "MPLBACKEND": "Agg"}
    # The job itself fails (x is no IK option) after Hydra made its folder.
    subprocess.run([sys.executable, "-m", "motionlatent", "-m", "experiment=puma_parallel",
                    "+ik.x=../../../ESCAPED", "hydra/launcher=basic"],
                   cwd=tmp_path, env=env, capture_output=True, timeout=300)
    (sweep,) = (tmp_path / "multirun").iterdir()
    assert [p.name for p in tmp_path.iterdir()] == ["multirun"]
    assert [p.name for p in (tmp_path / "multirun").iterdir()] == [sweep.name]
    jobs = [p.name for p in sweep.iterdir() if p.is_dir()]
    assert jobs == ["0"]


# ----------------------------------------------------------- 2. silent wrong answers
def test_resume_refuses_other_data_of_the_same_shape(tmp_path) -> None:
    path = checkpoint_of(GPLVM(curve(), 2), tmp_path / "a.ckpt")
    with pytest.raises(ValueError, match=r"does not belong.*training data differ"):
        resume(GPLVM(curve(shift=0.5), 2), path)


def test_resume_refuses_other_settings(tmp_path) -> None:
    path = checkpoint_of(GPLVM(curve(), 2), tmp_path / "a.ckpt")
    with pytest.raises(ValueError, match=r"model settings differ"):
        resume(GPLVM(curve(), 2, min_noise_variance=1e-3), path)
    with pytest.raises(ValueError, match=r"model settings differ"):
        resume(GPLVM(curve(), 2, sequence_lengths=[30, 30]), path)


def test_resume_refuses_another_shape_naming_the_entry(tmp_path) -> None:
    path = checkpoint_of(GPLVM(curve(), 2), tmp_path / "a.ckpt")
    with pytest.raises(ValueError, match=r"shapes differ.*model\.Y \(60, 4\) vs \(60, 3\)"):
        resume(GPLVM(curve()[:, :3], 2), path)


def test_resume_refuses_a_checkpoint_without_fingerprint(tmp_path) -> None:
    path = checkpoint_of(GPLVM(curve(), 2), tmp_path / "a.ckpt")
    data = torch.load(path, weights_only=True)
    del data["fingerprint"]
    torch.save(data, path)
    with pytest.raises(ValueError, match="has no fingerprint"):
        resume(GPLVM(curve(), 2), path)


def test_resume_of_the_same_model_and_data_continues(tmp_path) -> None:
    path = checkpoint_of(GPLVM(curve(), 2), tmp_path / "a.ckpt")
    model = GPLVM(curve(), 2)
    trainer = Trainer(max_steps=2, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(model), ckpt_path=path)
    assert trainer.global_step == 2


@pytest.mark.parametrize("perturbation, words", [
    ({10: (float("nan"), 0.0)}, r"perturbation\[10\]\[0\] \(delta_z\) contains NaN or inf"),
    ({10: (0.0, [math.inf, 0.0])}, r"perturbation\[10\]\[1\] \(delta_v\) contains NaN or inf"),
    ({10: (torch.zeros(3), 0.0)}, r"shape \(3,\), which does not broadcast to \(1, 2\)"),
    ({10: (torch.zeros(2, 2), 0.0)}, r"shape \(2, 2\), which does not broadcast to \(1, 2\)"),
    ({10: ("up", 0.0)}, r"delta_z\) must be a number or an array"),
    (lambda step, z, v: (z * math.nan, v), r"perturbation\(0, z, v\)\[0\] \(z\) contains NaN"),
    (lambda step, z, v: (z, v[..., :1].expand(1, 3)), r"\[1\] \(v\) has shape \(1, 3\)"),
], ids=["nan-dz", "inf-dv", "wrong-shape", "wrong-batch", "text", "callable-nan",
        "callable-shape"])
def test_bad_kicks_are_refused(perturbation, words) -> None:
    with pytest.raises((ValueError, TypeError), match=words):
        demo_dmp().rollout(perturbation=perturbation)


def test_periodic_kicks_are_checked_too() -> None:
    t = torch.linspace(0.0, 2.0, 101, dtype=torch.float64)
    dmp = PeriodicDMP().fit(torch.stack([torch.sin(math.pi * t), torch.cos(math.pi * t)], -1)[None],
                            dt=0.02)
    with pytest.raises(ValueError, match="NaN"):
        dmp.rollout(perturbation={5: (0.0, float("nan"))})


def test_a_finite_kick_of_the_right_shape_still_works() -> None:
    dmp = demo_dmp()
    z0, _ = dmp.rollout()
    z, _ = dmp.rollout(perturbation={10: ([0.2, 0.0], 0.0)})
    # Before the kick the stepped rollout equals the closed-form one (up to rounding).
    torch.testing.assert_close(z[:, :10], z0[:, :10], rtol=0, atol=1e-12)
    assert torch.isfinite(z).all()
    assert float((z[0, 10, 0] - z0[0, 10, 0]).detach()) == pytest.approx(0.2, abs=1e-12)


def _reconstruction_nmse(scale: float) -> float:
    Y = curve(scale)[::2]  # 30 points
    model = fit_latent_space(Y, latent_dim=2, max_steps=2)
    return float(((model.reconstruct().detach() - Y) ** 2).mean(0).div(Y.var(0)).mean())


@pytest.fixture(scope="module")
def unit_scale_nmse() -> float:
    return _reconstruction_nmse(1.0)


@pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")
@pytest.mark.parametrize("scale", [1e-15, 1e-10, 1e8, 1e15])
def test_data_far_from_unit_scale_fit_as_well_as_unit_data(scale, unit_scale_nmse) -> None:
    """Below the positivity floors (variance 1e-30) the fit used to return the mean (nMSE
    0.096 here); rescaled by a power of two it fits like unit-scale data (5e-6)."""
    assert _reconstruction_nmse(scale) < max(10 * unit_scale_nmse, 1e-6)
    model = GPLVM(curve(scale), 2)
    # One power of two, the same for every dimension (exact in floating point).
    assert torch.all(model.data_scale == model.data_scale[0])
    assert math.log2(float(model.data_scale[0])).is_integer()
    assert 0.5 <= float(model.Y.var(0, correction=0).mean()) < 2.0 + 1e-12


def test_unit_scale_data_are_not_rescaled() -> None:
    assert torch.equal(GPLVM(curve(), 2).data_scale, torch.ones(4, dtype=torch.float64))


# ------------------------------------------ 3. dependency errors, named at our boundary
@pytest.mark.parametrize("joint, words", [
    (broken_joint(parent=""), r"joint 'j0' needs exactly one <parent link"),
    (broken_joint(child='<child/>'), r"joint 'j0' needs exactly one <child link.* without link="),
    (broken_joint(origin='<origin xyz="0.1 0"/>'), r"joint 'j0': <origin xyz=\"0.1 0\"> must "
                                                   r"hold 3 finite numbers"),
    (broken_joint(origin='<origin xyz="0 0 0" rpy="0 nan 0"/>'),
     r"joint 'j0': <origin rpy=\"0 nan 0\">"),
    (broken_joint(axis='<axis xyz="0 1"/>'), r"joint 'j0': <axis xyz=\"0 1\"> must hold 3"),
    (broken_joint(limit='<limit lower="abc" upper="1" effort="1" velocity="1"/>'),
     r"joint 'j0': <limit lower=\"abc\"> must hold 1 finite number"),
    (broken_joint(name=""), r"joint 1 has no name"),
    (broken_joint(type=""), r"joint 'j0' has no type"),
], ids=["no-parent", "child-without-link", "xyz-two-numbers", "rpy-nan", "axis-two-numbers",
        "limit-text", "no-name", "no-type"])
def test_broken_urdf_joints_are_named(joint, words) -> None:
    with pytest.raises(ValueError, match=rf"URDF <string>: {words}"):
        Robot.from_urdf_string(chain_urdf(2, joint=joint))


def test_a_transmission_joint_is_not_a_chain_joint() -> None:
    """``<transmission><joint name=...>`` has no parent or child: it must not be checked."""
    text = chain_urdf(2).replace("</robot>", '<transmission name="t"><joint name="j0">'
                                 "<hardwareInterface>x</hardwareInterface></joint>"
                                 "</transmission></robot>")
    assert Robot.from_urdf_string(text).dof == 2


@pytest.mark.parametrize("text, words", [
    (deep_bvh(1, frames_line="Frames: " + "9" * 5000),
     r"<string>, line \d+: Frames must be a whole number of at most 12 digits, got "
     r"'9{20}\.\.\. \(5000 characters\)'"),
    (deep_bvh(1, frames_line="Frames: -3"), r"line \d+: Frames must be a whole number"),
    (deep_bvh(1).replace("CHANNELS 3", "CHANNELS 99999"), r"line 9: joint 'j0': CHANNELS count "
                                                          r"must be a whole number from 0 to 6"),
    (deep_bvh(1).replace("Frame Time: 0.01", "Frame Time: nan"), r"Frame Time must be > 0"),
    (deep_bvh(1).replace("OFFSET 0 1 0", "OFFSET 0 1e999 0", 1), r"non-finite number '1e999'"),
], ids=["5000-digit-frames", "negative-frames", "huge-channel-count", "nan-frame-time",
        "infinite-offset"])
def test_malformed_bvh_names_the_line(text, words) -> None:
    with pytest.raises(ValueError, match=words):
        parse_bvh(text)


def test_a_latin1_byte_names_file_line_and_column(tmp_path) -> None:
    path = tmp_path / "take.bvh"
    path.write_bytes(deep_bvh(1).replace("JOINT j0", "JOINT j\xe9").encode("latin-1"))
    with pytest.raises(ValueError, match=rf"{path}, line 6, column 8: byte 0xe9 is not UTF-8"):
        read_bvh(path)


def test_a_latin1_urdf_names_file_line_and_column(tmp_path) -> None:
    path = tmp_path / "arm.urdf"
    path.write_bytes(chain_urdf(2).replace('name="chain"', 'name="ch\xe9"').encode("latin-1"))
    with pytest.raises(ValueError, match=rf"{path}, line 1, column 16: byte 0xe9 is not UTF-8"):
        Robot.from_urdf(path)


# ------------------------------------------------------- 4. edge sizes, deep nesting
@pytest.mark.parametrize("shape, trajectory", [((0, 3), False), ((2, 0, 3), True),
                                               ((0, 5, 3), True), ((0, 4, 4), False)])
def test_ik_of_an_empty_batch_is_empty(planar, puma, shape, trajectory) -> None:
    robot = puma if shape[-1] == 4 else planar
    result = robot.ik(torch.zeros(shape, dtype=torch.float64), trajectory=trajectory)
    batch = shape[:-2] if shape[-1] == 4 else shape[:-1]
    assert result.q.shape == (*batch, robot.dof)
    assert result.converged.shape == result.residual.shape == batch
    assert (result.orientation_residual is None) == (shape[-1] != 4)
    assert (result.on_branch is None) == (robot.branch is None)


def test_projecting_no_points_gives_no_latents() -> None:
    model = GPLVM(curve(), 2)
    assert model.project(torch.zeros(0, 4, dtype=torch.float64)).shape == (0, 2)
    assert model.predict(torch.zeros(0, 2, dtype=torch.float64))[0].shape == (0, 4)


def test_ik_of_an_empty_batch_still_checks_the_target_shape(planar) -> None:
    with pytest.raises(ValueError, match=r"targets must have shape \(\.\.\., 3\)"):
        planar.ik(torch.zeros(0, 2, dtype=torch.float64))


@pytest.mark.parametrize("call, words", [
    (lambda: load_punches(small_bvh(frames=0)), r"has 0 frame\(s\); finding punches needs at "
                                                r"least 3"),
    (lambda: load_punches(small_bvh(frames=2)), r"has 2 frame\(s\)"),
    (lambda: nmse(torch.zeros(0, 3), torch.zeros(0, 3), torch.ones(3)), r"no samples"),
    (lambda: DiscreteDMP().fit(torch.zeros(1, 0, 2, dtype=torch.float64), dt=0.01),
     r"at least 3 samples.*T = 0"),
    (lambda: export_latent_space(GPLVM(curve(), 2), Path("/nonexistent/never.pt"),
                                 metadata=nested(5000)),
     rf"nested more than {MAX_METADATA_DEPTH} levels deep"),
], ids=["take-0-frames", "take-2-frames", "nmse-0-points", "dmp-0-points",
        "metadata-5000-deep"])
def test_empty_or_deep_inputs_are_refused_by_name(call, words) -> None:
    with pytest.raises(ValueError, match=words):
        call()


def test_metadata_at_the_depth_limit_round_trips(tmp_path) -> None:
    from motionlatent.export import load_latent_space

    metadata = nested(MAX_METADATA_DEPTH - 1)
    export_latent_space(GPLVM(curve(), 2), tmp_path / "s.pt", metadata=metadata)
    assert load_latent_space(tmp_path / "s.pt").metadata == metadata


def test_a_chain_of_200_joints_loads_and_computes_exactly() -> None:
    """Deeper than pytorch-kinematics' recursion allows (about 170 joints); checked against
    the closed-form FK and Jacobian of a planar chain of 0.1 m links."""
    limit = sys.getrecursionlimit()
    robot = Robot.from_urdf_string(chain_urdf(200))
    assert sys.getrecursionlimit() == limit
    q = torch.linspace(-0.02, 0.03, 200, dtype=torch.float64)
    angles = torch.cumsum(q, 0)
    # Joint i sits at the sum of the first i + 1 links (link i turned by angles[i - 1]).
    heading = torch.cat([torch.zeros(1, dtype=torch.float64), angles[:-1]])
    x = 0.1 * torch.stack([heading.cos(), heading.sin()], dim=1)  # origin of joint i + 1
    joints = torch.cumsum(x, 0)  # joint i turns about z at joints[i]
    tip = joints[-1]
    torch.testing.assert_close(robot.fk(q)[:2], tip, rtol=0, atol=1e-12)
    jacobian = robot.jacobian(q)
    expected = torch.stack([-(tip[1] - joints[:, 1]), tip[0] - joints[:, 0]])
    torch.testing.assert_close(jacobian[:2], expected, rtol=0, atol=1e-12)
    assert robot.chain(torch.float32).n_joints == 200


def test_a_bvh_1500_joints_deep_round_trips(tmp_path) -> None:
    text = deep_bvh(1500)
    bvh = parse_bvh(text)
    assert len(bvh.joints) == 1501 and bvh.joints[-1].parent == 1499
    written = format_bvh(bvh)
    again = parse_bvh(written)
    assert [(j.name, j.parent, j.channels) for j in again.joints] == [
        (j.name, j.parent, j.channels) for j in bvh.joints]
    assert np.array_equal(again.offsets, bvh.offsets)
    np.testing.assert_allclose(again.motion, bvh.motion, rtol=1e-15, atol=0)
    assert "\n" + "\t" * 1500 + "JOINT j1499\n" in written
