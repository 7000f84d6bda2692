"""Sparse GPLVMs against the exact model and their own derivable properties.

With ``M = N`` inducing inputs fixed at the training latents, ``Q_nn = K_nn``: the VFE bound,
DTC and FITC all equal the exact log-likelihood, and so do the predictions. ``Q_nn`` is
stationary in ``Z_u`` there (``dQ = dK_fu + dK_uf - dK_uu = 0``) and moves with ``Z`` as
``K_nn`` does, so the gradients w.r.t. ``Z`` and the hyperparameters equal the exact ones and
the gradient w.r.t. ``Z_u`` vanishes.
"""

from __future__ import annotations

import functools

import pytest
import torch

from motionlatent.export import export_latent_space, load_latent_space
from motionlatent.gplvm import (
    APPROXIMATIONS,
    GPLVM,
    GaussianPrior,
    SparseGPLVM,
    StochasticSparseGPLVM,
    inducing_kmeans,
    inducing_subset,
)
from motionlatent.gplvm.kernels import rbf_kernel
from motionlatent.gplvm.sparse import (
    _cross_kernel,
    _gram_add_,
    _solve_lower_,
    sparse_rbf_nll_and_gradient,
)
from motionlatent.training import fit_gplvm
from motionlatent.training.fit import LatentSpaceFitter



# Short fits on purpose: the "stopped at max_steps" advice is not what these tests check.
pytestmark = pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")

def _noisy_spiral(num_points: int = 40) -> torch.Tensor:
    """``(N, 4)``: a noisy 1.5-turn spiral of growing radius (a 1-D curve in 4-D)."""
    t = torch.linspace(0, 1, num_points, dtype=torch.float64)
    angle, radius = 3 * torch.pi * t, 1 + t
    Y = torch.stack([radius * angle.cos(), radius * angle.sin(), 0.5 * (2 * angle).cos(),
                     0.3 * t], dim=1)
    g = torch.Generator().manual_seed(0)
    return Y + 0.02 * torch.randn(Y.shape, generator=g, dtype=Y.dtype)


def cylinder(num_side: int) -> torch.Tensor:
    """``(num_side**2, 6)``: a grid on a curved 2-D sheet in 6-D (noise-free)."""
    s = torch.linspace(-1, 1, num_side, dtype=torch.float64)
    a, b = (g.reshape(-1) for g in torch.meshgrid(s, s, indexing="ij"))
    return torch.stack([torch.cos(2.5 * a), torch.sin(2.5 * a), 1.2 * b,
                        0.3 * torch.sin(2 * a) * b, 0.2 * torch.cos(3 * b), 0.1 * a * b], dim=1)


def _nll(model, **options) -> float:
    with torch.no_grad():
        return float(model.nll(**options))


def _pair(approximation: str, model_cls=SparseGPLVM, **options):
    """An exact GPLVM and a sparse one with ``Z_u = Z`` fixed, same hyperparameters.

    The length-scale is 0.3 x the default (median distance): ``cond(K_uu)`` ~ 1e5, not
    8e12, since the closed-form VFE / DTC works with ``L_uu^-1 (K_uf K_fu) L_uu^-T`` and
    loses digits in proportion to it (at 8e12, 1e-3 nats of 35).
    """
    Y = _noisy_spiral()
    exact = GPLVM(Y, 2, noise_variance=0.05)
    exact = GPLVM(Y, 2, noise_variance=0.05, lengthscale=0.3 * float(exact.lengthscale.detach()))
    Z = exact.Z.detach()
    if model_cls is SparseGPLVM:
        options["approximation"] = approximation
    sparse = model_cls(
        Y, 2, Z_init=Z, num_inducing=Y.shape[0], inducing_init=Z, learn_inducing=False,
        jitter=0.0, noise_variance=0.05, lengthscale=float(exact.lengthscale.detach()),
        **options,
    )
    return exact, sparse


@pytest.mark.parametrize("approximation", APPROXIMATIONS)
def test_inducing_at_the_latents_is_the_exact_model(approximation):
    exact, sparse = _pair(approximation)
    assert _nll(sparse) == pytest.approx(_nll(exact), rel=1e-10)
    Z_new = torch.randn(7, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    mean_e, var_e = exact.predict(Z_new)
    mean_s, var_s = sparse.predict(Z_new)
    torch.testing.assert_close(mean_s, mean_e, rtol=0, atol=1e-9)
    torch.testing.assert_close(var_s, var_e, rtol=0, atol=1e-9)
    torch.testing.assert_close(sparse.reconstruct(), exact.reconstruct(), rtol=0, atol=1e-9)
    torch.testing.assert_close(sparse.confidence(Z_new), exact.confidence(Z_new), atol=1e-9,
                               rtol=0)


@pytest.mark.parametrize("approximation", APPROXIMATIONS)
def test_inducing_at_the_latents_has_the_exact_gradient(approximation):
    exact, sparse = _pair(approximation)
    sparse.inducing.requires_grad_(True)
    exact.nll().backward()
    sparse.nll().backward()
    for name in ("latents", "raw_signal_variance", "raw_lengthscale", "raw_noise_variance"):
        torch.testing.assert_close(
            getattr(sparse, name).grad, getattr(exact, name).grad, rtol=1e-7, atol=1e-7
        )
    # Z_u = Z maximises the bound over Z_u (and is stationary for DTC / FITC).
    scale = exact.latents.grad.abs().max()
    assert float(sparse.inducing.grad.abs().max()) < 1e-7 * float(scale)


def test_stochastic_bound_at_its_initial_q_is_the_collapsed_bound():
    """q(u) starts at the collapsed bound's optimum, where both bounds agree (any M)."""
    Y = cylinder(8)
    collapsed = SparseGPLVM(Y, 2, num_inducing=12)
    stochastic = StochasticSparseGPLVM(Y, 2, num_inducing=12, batch_size=16)
    torch.testing.assert_close(stochastic.inducing, collapsed.inducing)
    assert _nll(stochastic) == pytest.approx(_nll(collapsed), rel=1e-10)
    stochastic.nll().backward()  # the optimum of q: no gradient for m and S
    assert float(stochastic.q_mean.grad.abs().max()) < 1e-6
    assert float(torch.tril(stochastic.q_sqrt.grad).abs().max()) < 1e-6
    mean_c, var_c = collapsed.predict(Y[:5, :2])
    mean_s, var_s = stochastic.predict(Y[:5, :2])
    torch.testing.assert_close(mean_s, mean_c)
    torch.testing.assert_close(var_s, var_c)


def test_optimal_q_update_returns_to_the_collapsed_bound():
    """After q(u) and the rest have moved, optimal_q_ lowers the full bound to the collapsed
    bound at the same state; q_update_every=3 does so on every third training_nll call."""
    Y = cylinder(8)
    stochastic = StochasticSparseGPLVM(Y, 2, num_inducing=12, batch_size=16, q_update_every=3)
    with torch.no_grad():
        stochastic.raw_lengthscale.add_(0.2)
        stochastic.latents.mul_(1.1)
        stochastic.q_mean.mul_(0.9)
    collapsed = SparseGPLVM(Y, 2, num_inducing=12, Z_init=stochastic.Z.detach(),
                            inducing_init=stochastic.inducing.detach())
    collapsed.load_state_dict({k: v for k, v in stochastic.state_dict().items()
                               if not k.startswith("q_")})
    moved = _nll(stochastic)
    assert moved > _nll(collapsed) + 1.0  # the stale q(u) is strictly worse
    stochastic.training_nll()
    stochastic.training_nll()
    assert _nll(stochastic) == pytest.approx(moved, rel=1e-12)  # two calls: q(u) untouched
    stochastic.training_nll()
    assert _nll(stochastic) == pytest.approx(_nll(collapsed), rel=1e-10)
    assert stochastic.sparse_options["q_update_every"] == 3
    with pytest.raises(ValueError, match="q_update_every"):
        StochasticSparseGPLVM(Y, 2, num_inducing=4, q_update_every=-1)
    # "epoch": once per pass over the data, ceil(N / batch_size) calls.
    per_epoch = StochasticSparseGPLVM(Y, 2, num_inducing=4, batch_size=16,
                                      q_update_every="epoch")
    assert per_epoch.q_update_every == -(-Y.shape[0] // 16) and per_epoch.q_update_every > 1
    with pytest.raises(ValueError, match="or 'epoch'"):
        StochasticSparseGPLVM(Y, 2, num_inducing=4, q_update_every="every")


def test_stochastic_minibatches_are_unbiased_and_exact_at_m_equals_n():
    exact, stochastic = _pair("vfe", StochasticSparseGPLVM, batch_size=10)
    assert _nll(stochastic) == pytest.approx(_nll(exact), rel=1e-10)
    # Four disjoint batches of 10: the mean of their N/B-scaled estimates is the full value.
    order = torch.randperm(40, generator=torch.Generator().manual_seed(2))
    estimates = [float(stochastic.minibatch_nll(order[i::4]).detach()) for i in range(4)]
    assert sum(estimates) / 4 == pytest.approx(_nll(stochastic), rel=1e-12)
    assert len(set(estimates)) == 4  # and each batch really differs
    with pytest.raises(ValueError, match="index"):
        stochastic.minibatch_nll(torch.tensor([], dtype=torch.long))


def _moved_stochastic(**options) -> StochasticSparseGPLVM:
    """A stochastic model on a cylinder whose latents, length-scale and q(u) have all moved
    off the start, so that q(u) is not at the optimum for the current state."""
    model = StochasticSparseGPLVM(cylinder(8), 2, num_inducing=12, batch_size=16,
                                  noise_variance=0.05, **options)
    with torch.no_grad():
        model.raw_lengthscale.add_(0.2)
        model.latents.mul_(1.1)
        model.q_mean.mul_(0.9)
        model.q_sqrt.mul_(1.3)
    return model


def _natural_parameters(model: StochasticSparseGPLVM) -> tuple[torch.Tensor, torch.Tensor]:
    """``(S^-1 m, -S^-1 / 2)`` of q(v), computed directly from ``m`` and ``L_S``."""
    with torch.no_grad():
        L_S = torch.tril(model.q_sqrt)
        precision = torch.linalg.inv(L_S @ L_S.T)
        return precision @ model.q_mean, -0.5 * precision


def test_natural_gradient_step_of_one_on_all_points_lands_on_the_optimal_q():
    """rho = 1 replaces theta by theta_hat, which on all points is the collapsed optimum:
    S^-1 = I + A A^T / b3 and m = S A Y / b3, i.e. optimal_q_'s q(u)."""
    stepped, reference = _moved_stochastic(), _moved_stochastic()
    reference.optimal_q_()
    assert _nll(stepped) > _nll(reference) + 1.0  # the moved q(u) is strictly worse
    stepped.natural_gradient_step_(lr=1.0)
    torch.testing.assert_close(stepped.q_mean, reference.q_mean, rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(torch.tril(stepped.q_sqrt), torch.tril(reference.q_sqrt),
                               rtol=1e-8, atol=1e-10)
    assert _nll(stepped) == pytest.approx(_nll(reference), rel=1e-10)


def test_natural_gradient_step_on_a_batch_is_the_batch_optimum_and_a_convex_combination():
    """On a batch, rho = 1 lands where the N / B-scaled minibatch_nll has zero gradient in
    q(u); a step of rho is (1 - rho) theta + rho theta_hat in natural parameters."""
    index = torch.tensor([0, 5, 9, 20, 33, 41, 50, 63])
    full = _moved_stochastic()
    full.natural_gradient_step_(index, lr=1.0)
    full.zero_grad()
    full.minibatch_nll(index).backward()
    assert float(full.q_mean.grad.abs().max()) < 1e-8
    assert float(torch.tril(full.q_sqrt.grad).abs().max()) < 1e-8
    # Not the full-data optimum: the batch's N / B-scaled estimate differs from it.
    assert not torch.allclose(full.q_mean, _moved_stochastic().q_mean, atol=1e-3)
    partial = _moved_stochastic()
    before = _natural_parameters(partial)
    partial.natural_gradient_step_(index, lr=0.3)
    target = _natural_parameters(full)
    for got, start, end in zip(_natural_parameters(partial), before, target, strict=True):
        torch.testing.assert_close(got, 0.7 * start + 0.3 * end, rtol=1e-7, atol=1e-7)


def _quadratic_curve(num_points: int = 60) -> torch.Tensor:
    """``(N, 3)``: points on the parabola ``(t, t^2, t^2 / 2)``, a little noise."""
    t = torch.linspace(-1, 1, num_points, dtype=torch.float64)
    Y = torch.stack([t, t.pow(2), 0.5 * t.pow(2)], dim=1)
    return Y + 0.01 * torch.randn(Y.shape, generator=torch.Generator().manual_seed(4),
                                  dtype=Y.dtype)


def test_natural_gradient_steps_on_all_points_never_worsen_the_bound():
    """In q(u) the bound is -KL(q || q_hat) + const, a Bregman divergence that falls along the
    segment from theta to theta_hat: any rho in (0, 1] improves it, larger rho more, and
    k steps of rho leave (1 - rho)^k of the natural-parameter gap."""
    def moved() -> StochasticSparseGPLVM:
        model = StochasticSparseGPLVM(_quadratic_curve(), 1, num_inducing=8, batch_size=60,
                                      noise_variance=0.02)
        with torch.no_grad():
            model.q_mean.mul_(0.5).add_(0.3)
            model.q_sqrt.mul_(3.0)
        return model
    start = _nll(moved())
    values = []
    for rho in (0.1, 0.5, 1.0):
        model = moved()
        model.natural_gradient_step_(lr=rho)
        values.append(_nll(model))
    assert start > values[0] > values[1] > values[2]
    optimum = moved()
    optimum.optimal_q_()
    assert values[2] == pytest.approx(_nll(optimum), rel=1e-10)
    model = moved()
    history = [_nll(model)]
    for _ in range(4):
        model.natural_gradient_step_(lr=0.5)
        history.append(_nll(model))
    assert all(a > b for a, b in zip(history, history[1:]))
    gap = [e - t for e, t in zip(_natural_parameters(moved()), _natural_parameters(optimum),
                                 strict=True)]
    for got, want, g in zip(_natural_parameters(model), _natural_parameters(optimum), gap,
                            strict=True):
        torch.testing.assert_close(got - want, g / 16, rtol=1e-6, atol=1e-8)


def test_natural_gradient_training_freezes_q_to_adam_and_improves_the_bound():
    """With natural_gradient_lr, q(u) has no gradient (Adam moves the rest) but each
    training_nll call steps it: after training it moved and the full bound fell."""
    Y = cylinder(10)
    model = StochasticSparseGPLVM(Y, 2, num_inducing=20, batch_size=25,
                                  natural_gradient_lr=0.2)
    assert not model.q_mean.requires_grad and not model.q_sqrt.requires_grad
    q_start, before = model.q_mean.detach().clone(), _nll(model)
    fit_gplvm(model, optimizer=functools.partial(torch.optim.Adam, lr=0.01), max_steps=150,
              patience=200, seed=0)
    assert model.q_mean.grad is None and model.q_sqrt.grad is None
    assert model.latents.grad is not None
    assert not torch.allclose(model.q_mean, q_start, atol=1e-3)
    assert _nll(model) < before
    # One training_nll call = one step of rho on its batch: replay it by hand.
    replay = StochasticSparseGPLVM(Y, 2, num_inducing=20, batch_size=25,
                                   natural_gradient_lr=0.2)
    replay.load_state_dict(model.state_dict())
    torch.manual_seed(7)
    model.training_nll()
    torch.manual_seed(7)
    replay.natural_gradient_step_(torch.randperm(100)[:25])
    torch.testing.assert_close(model.q_mean, replay.q_mean, rtol=1e-10, atol=1e-12)


def test_natural_gradient_options_round_trip_and_bad_values_raise(tmp_path):
    model = StochasticSparseGPLVM(cylinder(6), 2, num_inducing=8, batch_size=10,
                                  natural_gradient_lr=0.25, q_update_every=4)
    torch.manual_seed(0)
    for _ in range(3):
        model.training_nll()
    path = export_latent_space(model, tmp_path / "natural.pt")
    loaded = load_latent_space(path)
    assert type(loaded) is StochasticSparseGPLVM
    assert loaded.sparse_options == model.sparse_options
    assert loaded.natural_gradient_lr == 0.25 and not loaded.q_sqrt.requires_grad
    torch.testing.assert_close(loaded.q_mean, model.q_mean, rtol=0, atol=0)
    Z_new = torch.linspace(-1, 1, 10, dtype=torch.float64).reshape(5, 2)
    for got, want in zip(loaded.predict(Z_new), model.predict(Z_new), strict=True):
        assert torch.equal(got, want)
    Y = cylinder(4)
    for bad in (-0.1, 1.5, True, "0.1", float("nan")):
        with pytest.raises(ValueError, match="natural_gradient_lr"):
            StochasticSparseGPLVM(Y, 2, num_inducing=4, natural_gradient_lr=bad)
    adam_q = StochasticSparseGPLVM(Y, 2, num_inducing=4)
    with pytest.raises(ValueError, match=r"lr \(natural_gradient_lr if None\) must be in"):
        adam_q.natural_gradient_step_()  # its natural_gradient_lr is 0: no step size


@pytest.mark.parametrize("approximation", ["vfe", "dtc"])
def test_closed_form_gradient_matches_autograd(approximation):
    """The fused Psi-statistics bound against the same bound written with autograd."""
    Y = _noisy_spiral(30)
    model = SparseGPLVM(Y, 2, num_inducing=7, approximation=approximation, jitter=1e-4,
                        noise_variance=0.03)
    with torch.no_grad():
        model.inducing.add_(0.05 * torch.randn(7, 2, generator=torch.Generator().manual_seed(3),
                                               dtype=torch.float64))
        model.raw_signal_variance.add_(0.3)
    assert model.has_closed_form_gradient
    value, gradients = model.nll_and_gradient()
    model.zero_grad()
    reference = model.data_nll_autograd()
    reference.backward()
    assert float(value) == pytest.approx(float(reference.detach()), rel=1e-11)
    assert set(gradients) == {p for p in model.parameters() if p.requires_grad}
    for parameter, gradient in gradients.items():
        torch.testing.assert_close(gradient, parameter.grad, rtol=1e-8, atol=1e-9)
    # Through autograd (as with priors): one node, same gradient.
    model.zero_grad()
    model.nll().backward()
    for parameter, gradient in gradients.items():
        torch.testing.assert_close(parameter.grad, gradient, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("transpose", [False, True])
def test_in_place_triangular_solve_is_torchs(transpose, dtype):
    """BLAS trsm on the row-major block: ``L^-1 B`` / ``L^-T B`` as torch solves it, in B."""
    g = torch.Generator().manual_seed(1)
    A = torch.randn(6, 6, generator=g, dtype=torch.float64)
    L = torch.linalg.cholesky(A @ A.T + 6 * torch.eye(6, dtype=torch.float64)).to(dtype)
    B = torch.randn(6, 11, generator=g, dtype=torch.float64).to(dtype)
    want = torch.linalg.solve_triangular(L.mT if transpose else L, B, upper=transpose)
    block = B.clone()
    got = _solve_lower_(L, block, transpose=transpose)
    assert got.data_ptr() == block.data_ptr()
    tolerance = 1e-12 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(got, want, rtol=tolerance, atol=tolerance)
    # A non-contiguous block (a column slice) takes torch's solve, written back the same.
    wide = torch.zeros(6, 13, dtype=dtype)
    wide[:, 1:12] = B
    torch.testing.assert_close(_solve_lower_(L, wide[:, 1:12], transpose), want,
                               rtol=tolerance, atol=tolerance)
    assert bool((wide[:, 0] == 0).all()) and bool((wide[:, 12] == 0).all())


def test_fused_cross_kernel_is_the_rbf_kernel():
    """One product of augmented inputs and an ``exp``: ``rbf_kernel``'s values, including a
    point on an inducing input (distance 0, where the exponent is clamped at ``log b1``)."""
    g = torch.Generator().manual_seed(2)
    inducing = torch.randn(7, 2, generator=g, dtype=torch.float64)
    Z = torch.cat([3 * torch.randn(40, 2, generator=g, dtype=torch.float64), inducing[:1]])
    for b1, b2 in [(1.0, 1.0), (0.3, 0.2), (5.0, 3.0)]:
        got = _cross_kernel(inducing, Z, b1, b2)
        want = b1 * torch.exp(-torch.cdist(inducing, Z).pow(2) / (2 * b2**2))
        torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-300)
        torch.testing.assert_close(got, rbf_kernel(inducing, Z, b1, b2), rtol=1e-12, atol=0)
        assert float(got[0, -1]) <= b1


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_gram_add_accumulates_v_times_its_transpose(dtype):
    """BLAS syrk fills one triangle; the sum must be the whole symmetric ``V V^T``, added
    to what ``out`` held; a non-contiguous ``V`` takes ``addmm`` with the same result."""
    g = torch.Generator().manual_seed(3)
    V = torch.randn(5, 9, generator=g, dtype=torch.float64).to(dtype)
    start = torch.randn(5, 5, generator=g, dtype=torch.float64).to(dtype)
    want = start + V @ V.T
    tolerance = 1e-12 if dtype == torch.float64 else 1e-5
    out = start.clone()
    assert _gram_add_(V, out) is out
    torch.testing.assert_close(out, want, rtol=tolerance, atol=tolerance)
    wide = torch.zeros(5, 11, dtype=dtype)
    wide[:, 1:10] = V
    torch.testing.assert_close(_gram_add_(wide[:, 1:10], start.clone()), want,
                               rtol=tolerance, atol=tolerance)


def test_chunked_evaluation_is_the_same_sum():
    """Two passes over chunks of 7 of 30 points (the last one short) give the same numbers."""
    model = SparseGPLVM(_noisy_spiral(30), 2, num_inducing=6, noise_variance=0.03)
    arguments = (model.latents, model.inducing, model.raw_signal_variance,
                 model.raw_lengthscale, model.raw_noise_variance, model.Y,
                 float(model.min_noise_variance), model.jitter, True)
    whole_value, whole = sparse_rbf_nll_and_gradient(*arguments)
    chunked_value, chunked = sparse_rbf_nll_and_gradient(*arguments, chunk_size=7)
    assert float(chunked_value) == pytest.approx(float(whole_value), rel=1e-13)
    for got, want in zip(chunked, whole, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-11, atol=1e-12)


class _Call(torch.nn.Module):
    def __init__(self, model, fn):
        super().__init__()
        self.model, self.fn = model, fn

    def forward(self):
        return self.fn(self.model)


def _as_function(model, names, fn):
    """``fn(model)`` as a function of the named parameters (for gradcheck)."""
    call = _Call(model, fn)

    def value(*tensors):
        replaced = {f"model.{n}": t for n, t in zip(names, tensors, strict=True)}
        return torch.func.functional_call(call, replaced, ())

    return value


@pytest.mark.parametrize("approximation", APPROXIMATIONS)
def test_gradients_match_finite_differences(approximation):
    """M < N, learnable inducing inputs: autograd through the O(N M^2) bound vs differences."""
    Y = _noisy_spiral(20)
    model = SparseGPLVM(Y, 2, num_inducing=6, approximation=approximation, noise_variance=0.05)
    names = ["latents", "inducing", "raw_signal_variance", "raw_lengthscale",
             "raw_noise_variance"]
    inputs = tuple(getattr(model, n).detach().clone().requires_grad_(True) for n in names)
    assert torch.autograd.gradcheck(
        _as_function(model, names, lambda m: m.nll()), inputs, eps=1e-6, atol=1e-5, rtol=1e-4
    )


def test_stochastic_gradients_match_finite_differences():
    model = StochasticSparseGPLVM(_noisy_spiral(20), 2, num_inducing=5, noise_variance=0.05)
    index = torch.tensor([0, 3, 4, 9, 15])
    names = ["latents", "inducing", "q_mean", "q_sqrt", "raw_lengthscale"]
    start = [getattr(model, n).detach().clone() for n in names]
    # Move q off its optimum, where the q gradients would vanish.
    start[2] = start[2] + 0.1
    start[3] = start[3] * 0.9
    inputs = tuple(t.requires_grad_(True) for t in start)
    value = _as_function(model, names, lambda m: m.minibatch_nll(index))
    assert torch.autograd.gradcheck(value, inputs, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_vfe_is_an_upper_bound_on_the_exact_nll_and_tightens_with_m():
    Y = cylinder(8)
    exact = GPLVM(Y, 2)
    values = [_nll(SparseGPLVM(Y, 2, Z_init=exact.Z.detach(), num_inducing=m,
                               inducing_init=inducing_subset))
              for m in (4, 16, 64)]
    assert all(v >= _nll(exact) for v in values)
    assert values[0] > values[1] > values[2]
    # FITC / DTC are approximations, not bounds: only the VFE claim is tested.


def test_inducing_initialisations():
    Z = torch.cat([torch.zeros(50, 2), torch.ones(50, 2) * 5]).double()
    Z = Z + 0.1 * torch.randn(100, 2, generator=torch.Generator().manual_seed(0),
                              dtype=torch.float64)
    centres = inducing_kmeans(Z, 2)
    expected = torch.stack([Z[:50].mean(0), Z[50:].mean(0)])
    torch.testing.assert_close(centres[centres[:, 0].argsort()], expected)
    subset = inducing_subset(Z, 5)
    torch.testing.assert_close(subset, Z[[0, 25, 50, 74, 99]])  # round(linspace(0, 99, 5))
    torch.testing.assert_close(inducing_subset(Z, 100), Z)


def test_fit_reconstructs_and_projects_like_the_interface_says():
    Y = cylinder(10)
    model = fit_gplvm(SparseGPLVM(Y, 2, num_inducing=30), max_steps=30)
    with torch.no_grad():
        recon = model.reconstruct()
        assert recon.shape == Y.shape
        assert float(((recon - Y).pow(2).mean(0) / Y.var(0)).mean()) < 1e-3
        mean, variance = model.predict(model.Z.detach()[:4])
        assert mean.shape == (4, 6) and variance.shape == (4,)
        conf = model.confidence(torch.tensor([[0.0, 0.0], [1e3, 1e3]], dtype=torch.float64))
        assert 0.0 <= float(conf[1]) < 1e-6 and float(conf[0]) <= 1.0
        Z_star = model.project(Y[[3, 40]])
        torch.testing.assert_close(model.predict(Z_star)[0], Y[[3, 40]], atol=0.05, rtol=0)
        # The trained inducing inputs moved (learnable by default).
        assert not torch.equal(model.inducing, inducing_kmeans(model.Z.detach(), 30))


def test_fitter_priors_and_closed_form_api():
    Y = cylinder(6)
    fitter = LatentSpaceFitter(
        model=functools.partial(SparseGPLVM, latent_dim=2, num_inducing=10,
                                prior=GaussianPrior(variance=1.0)),
        trainer={"max_steps": 3},
    )
    model = fitter(Y)
    assert isinstance(model, SparseGPLVM)
    with_prior, without = _nll(model), _nll(model, include_prior=False)
    assert with_prior - without == pytest.approx(
        float(model.priors[0].nll(model.Z, None).detach()), rel=1e-12
    )
    value, gradients = model.nll_and_gradient()
    model.zero_grad()
    model.nll().backward()
    assert float(value) == with_prior
    for parameter, gradient in gradients.items():
        torch.testing.assert_close(gradient, parameter.grad)


def test_stochastic_training_improves_the_full_bound():
    Y = cylinder(10)
    model = StochasticSparseGPLVM(Y, 2, num_inducing=20, batch_size=25)
    before = _nll(model)
    fit_gplvm(model, optimizer=functools.partial(torch.optim.Adam, lr=0.01), max_steps=150,
              patience=200, seed=0)
    assert _nll(model) < before


@pytest.mark.parametrize("model_cls", [SparseGPLVM, StochasticSparseGPLVM])
def test_export_round_trip(model_cls, tmp_path):
    model = model_cls(cylinder(6), 2, num_inducing=8, learn_inducing=False)
    with torch.no_grad():
        model.inducing.add_(0.01)  # not where the constructor would put it
        model.raw_lengthscale.add_(0.2)
    path = export_latent_space(model, tmp_path / "sparse.pt", metadata={"n": 1})
    loaded = load_latent_space(path)
    assert type(loaded) is model_cls
    assert loaded.num_inducing == 8 and loaded.learn_inducing is False
    Z_new = torch.linspace(-1, 1, 10, dtype=torch.float64).reshape(5, 2)
    for got, want in zip(loaded.predict(Z_new), model.predict(Z_new), strict=True):
        assert torch.equal(got, want)
    assert torch.equal(loaded.nll(), model.nll())


def test_bad_arguments_raise_naming_them():
    Y = cylinder(4)
    with pytest.raises(ValueError, match="num_inducing"):
        SparseGPLVM(Y, 2, num_inducing=17)
    with pytest.raises(ValueError, match="approximation"):
        SparseGPLVM(Y, 2, num_inducing=4, approximation="pitc")
    with pytest.raises(ValueError, match=r"inducing_init must have shape \(4, 2\)"):
        SparseGPLVM(Y, 2, num_inducing=4, inducing_init=torch.zeros(3, 2))
    with pytest.raises(ValueError, match="jitter"):
        SparseGPLVM(Y, 2, num_inducing=4, jitter=-1.0)
    with pytest.raises(ValueError, match="vfe"):
        StochasticSparseGPLVM(Y, 2, num_inducing=4, approximation="fitc")
    with pytest.raises(ValueError, match="batch_size"):
        StochasticSparseGPLVM(Y, 2, num_inducing=4, batch_size=0)
