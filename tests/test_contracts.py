"""Contract suites: every class that shares an interface passes the same tests.

- Control policies (``DiscreteDMP``, ``PeriodicDMP``): fit -> rollout reproduces the
  demonstration, ``estimate_modulation`` of the demonstration itself changes nothing,
  ``modulate`` returns a new policy and leaves the fitted one as it was, shapes ``(B, T, D)``, dtypes follow the data, an unfitted
  policy refuses to roll out, and a fitted one survives ``state_dict`` round trips.
- Latent models (``GPLVM``, ``PCA``): ``Z (N, q)``, ``reconstruct() (N, D)`` in data units,
  ``predict`` of the training latents is the reconstruction, ``project`` of the training data
  lands on latents that decode to (nearly) the reconstruction there.
- IK entry points (``InverseKinematics.solve``, ``solve_ik``, ``Robot.ik``): one solver, so
  the same numbers for the same arguments.
"""

from __future__ import annotations

import math

import pytest
import torch
from helpers.stats import nmse

from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.gplvm import GPLVM, PCA
from motionlatent.kinematics import InverseKinematics, solve_ik
from motionlatent.training import fit_gplvm

DT = 0.02


def _reaches() -> torch.Tensor:
    """Two 2-D minimum-jerk reaches ``(2, 100, 2)``."""
    s = torch.linspace(0, 1, 100, dtype=torch.float64)[:, None]
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    z0 = torch.tensor([[0.0, 0.0], [0.5, -0.2]], dtype=torch.float64)[:, None]
    g = torch.tensor([[1.0, 0.5], [0.3, 0.9]], dtype=torch.float64)[:, None]
    return z0 + (g - z0) * shape


def _figure8() -> torch.Tensor:
    """One period of the paper's figure-8 ``(1, 101, 2)`` (period 2 s at ``DT``)."""
    t = torch.arange(101, dtype=torch.float64) * DT
    return 0.3 * torch.stack([torch.sin(math.pi * t), torch.sin(2 * math.pi * t)], -1)[None]


POLICIES = {
    "discrete": (DiscreteDMP, _reaches),
    "periodic": (PeriodicDMP, _figure8),
}


@pytest.fixture(params=sorted(POLICIES))
def policy_case(request):
    cls, data = POLICIES[request.param]
    return cls, data()


def test_policy_rollout_reproduces_the_demonstration(policy_case):
    cls, Y = policy_case
    policy = cls().fit(Y, dt=DT)
    z, v = policy.rollout()
    assert z.shape == v.shape == Y.shape
    assert nmse(z, Y) < 1e-6


def test_policy_imitating_its_own_demonstration_changes_nothing(policy_case):
    cls, Y = policy_case
    policy = cls().fit(Y, dt=DT)
    z_fit = policy.rollout()[0]
    modulated = policy.modulate(**policy.estimate_modulation(Y))
    assert isinstance(modulated, cls) and modulated is not policy  # a new policy ...
    z = modulated.rollout(num_steps=Y.shape[1])[0]
    # The periodic estimate (amplitude, baseline by least squares) is exact to ~1e-8.
    torch.testing.assert_close(z, z_fit, atol=1e-7, rtol=0)
    torch.testing.assert_close(policy.rollout()[0], z_fit, atol=0, rtol=0)  # ... not an edit


def test_policy_float32_in_float32_out(policy_case):
    cls, Y = policy_case
    z, v = cls().fit(Y.float(), dt=DT).rollout()
    assert z.dtype == v.dtype == torch.float32
    assert nmse(z.double(), Y) < 1e-6


def test_unfitted_policy_refuses_to_roll_out(policy_case):
    cls, _ = policy_case
    with pytest.raises(RuntimeError, match="fit"):
        cls().rollout()


def test_policy_state_dict_round_trip(policy_case):
    cls, Y = policy_case
    policy = cls().fit(Y, dt=DT)
    copy = cls()
    copy.load_state_dict(policy.state_dict())
    torch.testing.assert_close(copy.rollout()[0], policy.rollout()[0], atol=0, rtol=0)


def _curve() -> torch.Tensor:
    """A smooth 1-D curve in 3-D, ``(40, 3)``, off the origin (data units matter)."""
    t = torch.linspace(0, 3, 40, dtype=torch.float64)
    return torch.stack([t.sin(), t.cos(), 0.5 * t], dim=1) + torch.tensor([1.0, -2.0, 3.0])


def _gplvm(Y: torch.Tensor) -> GPLVM:
    return fit_gplvm(GPLVM(Y, latent_dim=2), max_steps=30)


def _pca(Y: torch.Tensor) -> PCA:
    return PCA(2).fit(Y)


LATENT_MODELS = {"gplvm": (_gplvm, 1e-3), "pca": (_pca, 1e-2)}


@pytest.fixture(params=sorted(LATENT_MODELS))
def latent_case(request):
    make, tolerance = LATENT_MODELS[request.param]
    Y = _curve()
    return make(Y), Y, tolerance


def _mean(prediction):
    """``predict`` returns the mean (PCA) or ``(mean, variance)`` (GPLVM)."""
    return prediction[0] if isinstance(prediction, tuple) else prediction


def test_latent_model_shapes_and_reconstruction(latent_case):
    model, Y, tolerance = latent_case
    assert model.Z.shape == (Y.shape[0], 2)
    reconstruction = model.reconstruct()
    assert reconstruction.shape == Y.shape
    assert nmse(reconstruction[None], Y[None]) < tolerance  # in data units, not centred


def test_latent_model_predicts_its_reconstruction_at_the_training_latents(latent_case):
    model, _, _ = latent_case
    with torch.no_grad():
        mean = _mean(model.predict(model.Z.detach()))
        torch.testing.assert_close(mean, model.reconstruct(), atol=1e-8, rtol=0)


def test_latent_model_projects_data_onto_latents_that_decode_to_it(latent_case):
    model, Y, _ = latent_case
    Z = model.project(Y[:5])
    assert Z.shape == (5, 2)
    with torch.no_grad():
        decoded = _mean(model.predict(Z.detach()))
        reconstruction = model.reconstruct()[:5]
    # 1 % of the data's spread: PCA's projection is exact, the GPLVM's a local optimum.
    assert float((decoded - reconstruction).abs().max()) < 0.01 * float(Y.std(0).min())


IK_FORMS = {
    "InverseKinematics.solve": lambda robot, x, **kw: InverseKinematics(
        robot, weights=kw.pop("weights")).solve(x, **kw),
    "solve_ik": solve_ik,
    "Robot.ik": lambda robot, x, **kw: robot.ik(x, **kw),
}


@pytest.mark.parametrize("form", sorted(IK_FORMS))
def test_every_ik_entry_point_gives_the_one_solvers_answer(planar, form):
    targets = torch.tensor([[1.5, 1.0, 0.0], [0.8, -1.2, 0.0], [2.0, 0.3, 0.0]],
                           dtype=torch.float64)
    weights = torch.tensor([4.0, 1.0, 1.0], dtype=torch.float64)
    result = IK_FORMS[form](planar, targets, weights=weights)
    assert bool(result.converged.all())
    torch.testing.assert_close(planar.fk(result.q), targets, atol=1e-9, rtol=0)
    reference = InverseKinematics(planar, weights=weights).solve(targets)
    torch.testing.assert_close(result.q, reference.q, atol=0, rtol=0)
