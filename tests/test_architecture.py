"""The seams between the layers: a model that describes itself, trainer choices, a pipeline
that takes a fitted model, runners that check their data, an IK solver that owns its caches."""

from __future__ import annotations

import functools

import pytest
import torch

from motionlatent.data.synthetic import grid, parallel_reaches
from motionlatent.dmp import DiscreteDMP
from motionlatent.experiments.runners import ExperimentSetup, grid_runner, trajectory_runner
from motionlatent.export import load_latent_space
from motionlatent.gplvm import (
    GPLVM,
    DynamicsPrior,
    KernelBackConstraint,
    positive_parameter,
    softplus,
)
from motionlatent.gplvm.serialization import latent_space_payload
from motionlatent.kinematics.ik import solver as ik_solver
from motionlatent.pipeline import run_latent_pipeline
from motionlatent.training import LatentSpaceFitter, fit_gplvm, fit_latent_space, fit_options


def _curve(num: int = 30) -> torch.Tensor:
    t = torch.linspace(0, 3, num, dtype=torch.float64)
    return torch.stack([t.sin(), (2 * t).cos(), 0.5 * t], dim=1)


def test_gplvm_config_describes_the_model_and_rebuilds_it(tmp_path):
    model = GPLVM(_curve(), 2, prior=DynamicsPrior(weight=2.0), sequence_lengths=[10, 20],
                  scale_data=True)
    config = model.config
    assert config == {
        "_target_": "motionlatent.gplvm.GPLVM", "latent_dim": 2, "num_data": 30,
        "data_dim": 3, "scale_data": True, "dtype": "float64", "sequence_lengths": [10, 20],
        "prior": [DynamicsPrior(weight=2.0).config], "back_constraint": None,
    }
    assert config["prior"][0]["weight"] == 2.0
    assert latent_space_payload(model)["model"] == config
    constrained = GPLVM(_curve(), 2, back_constraint=KernelBackConstraint(ridge=1e-3))
    assert constrained.config["back_constraint"] == {
        "_target_": "motionlatent.gplvm.KernelBackConstraint", "lengthscale": None,
        "ridge": 1e-3}
    torch.save(latent_space_payload(model), tmp_path / "space.pt")
    assert load_latent_space(tmp_path / "space.pt").config == config


def test_positive_parameter_is_the_raw_value_of_a_softplus():
    for value in (1e-8, 0.3, 250.0):
        raw = positive_parameter(value)
        assert isinstance(raw, torch.nn.Parameter) and raw.dtype == torch.float64
        assert float(softplus(raw.detach())) == pytest.approx(value, rel=1e-12)
    with pytest.raises(ValueError, match="positive"):
        positive_parameter(0.0)


def test_trainer_choices_are_mappings_or_fit_gplvm_partials():
    assert fit_options(None) == {}
    assert fit_options({"max_steps": 3}) == {"max_steps": 3}
    assert fit_options(functools.partial(fit_gplvm, max_steps=3, patience=1)) == {
        "max_steps": 3, "patience": 1}
    assert LatentSpaceFitter(trainer=functools.partial(fit_gplvm, max_steps=2)).trainer == {
        "max_steps": 2}
    for bad in (functools.partial(fit_latent_space, max_steps=3),
                functools.partial(fit_gplvm, None), [("max_steps", 3)]):
        with pytest.raises(TypeError, match="fit_gplvm"):
            fit_options(bad)


def _movements():
    reaches = parallel_reaches(num_reaches=4, num_steps=30)
    x = list(reaches.x)
    q = [torch.cat([xi, xi[:, :1] ** 2], dim=1) for xi in x]  # a (T, 4) "joint" space
    return q, x, reaches.dt


def test_latent_pipeline_takes_a_fitted_model_like_a_factory():
    q, x, dt = _movements()
    fitter = LatentSpaceFitter(trainer={"max_steps": 5})
    common = dict(dt=dt, to_task=lambda v: v[..., :3], representative=0, held_out=None,
                  neighbours=(1, 2))
    by_factory = run_latent_pipeline(q, x, fit_model=fitter, policy=DiscreteDMP(), **common)
    model = fitter(torch.cat(q), sequence_lengths=[len(v) for v in q])
    by_model = run_latent_pipeline(q, x, model=model, policy=DiscreteDMP(), **common)
    torch.testing.assert_close(by_model.q_interpolated, by_factory.q_interpolated)
    assert by_model.model is model
    with pytest.raises(ValueError, match="exactly one"):
        run_latent_pipeline(q, x, fit_model=fitter, model=model, policy=DiscreteDMP(),
                            **common)
    with pytest.raises(ValueError, match="other data"):
        run_latent_pipeline(q[:3], x[:3], model=model, policy=DiscreteDMP(), **common)


def test_runners_refuse_another_kind_of_data_set(puma, tmp_path):
    setup = ExperimentSetup(robot=puma, dataset=grid(rows=3, cols=3), fitter=LatentSpaceFitter(),
                            policy=DiscreteDMP())
    with pytest.raises(TypeError, match="trajectories runner needs a TrajectoryDataset"):
        trajectory_runner(setup, tmp_path, representative=0, held_out=1)
    setup.dataset = parallel_reaches()
    with pytest.raises(TypeError, match="grid runner needs a GridDataset.*TrajectoryDataset"):
        grid_runner(setup, tmp_path)


def test_ik_solvers_of_one_robot_share_the_seed_tables(monkeypatch):
    from motionlatent.kinematics import Robot

    robot = Robot.load("puma560")  # a fresh robot: its caches start empty
    calls = []
    original = ik_solver.seed_tables
    monkeypatch.setattr(ik_solver, "seed_tables",
                        lambda *args: calls.append(args) or original(*args))
    assert robot.ik_solver() is robot.ik_solver()
    target = robot.fk(robot.default_q) + torch.tensor([0.02, -0.03, 0.01], dtype=torch.float64)
    first = robot.ik(target, orientation=robot.default_rotation, q0=None)
    second = robot.ik(target, orientation=robot.default_rotation, tol=1e-8)
    assert bool(first.converged) and bool(second.converged)
    assert len(calls) == 1  # the first seed comes from the tables, drawn once for both
