"""The peers of ``bench_sparse.py``: GPy's SparseGPLVM and BayesianGPLVM, GPyTorch's BayesianGPLVM.

Run by ``bench_sparse.py --peers PYTHON`` with the interpreter of a separate venv (GPy and
gpytorch are never motionlatent dependencies), e.g.::

    python3 -m venv .venv-peers
    .venv-peers/bin/pip install -c constraints.txt torch gpytorch GPy

Reads the problem (normalised data ``Y``, initial latents ``Z``, inducing inputs and kernel
hyperparameters of motionlatent's ``SparseGPLVM``) from a ``torch.save`` file of tensors
(read with ``weights_only=True``) and prints one JSON
object:

- ``gpy_sparse_gplvm``: ``GPy.models.SparseGPLVM`` (Titsias' collapsed bound, the objective
  of ``SparseGPLVM``; RBF kernel, Gaussian noise with motionlatent's noise floor) from the
  same start, optimised by GPy's
  default L-BFGS-B until it converges or ``--budget`` seconds: wall and CPU time, evaluations, the
  final bound (``-log_likelihood``, nats, comparable with ``SparseGPLVM.nll``), a (seconds,
  value) trace and the CPU seconds at the same evaluations, reconstruction nMSE in data units;
- ``gpy_bayesian_gplvm``: ``GPy.models.BayesianGPLVM`` (Titsias and Lawrence's variational
  bound: a Gaussian ``q(X)`` per point under a ``N(0, I)`` prior, the RBF kernel's psi
  statistics) from the same latents as ``q(X)``'s mean, a constant ``--gpy-x-variance`` as its
  variance, the same inducing inputs, an ARD RBF kernel started at the same variance and
  length-scale in every latent dimension, the same noise start and floor; GPy's default
  L-BFGS-B, the same figures as ``gpy_sparse_gplvm``. Its ``final_nll`` is the negative
  ELBO, a different objective from the collapsed bound (it adds ``KL(q(X) || p(X))`` and
  the latent variance's expected-kernel terms), so only the nMSE compares: the data decoded
  by the predictive mean at ``q(X)``'s mean, as for GPyTorch's variational latents;
- ``gpytorch_bayesian_gplvm``: ``gpytorch.models.gplvm.BayesianGPLVM`` as in GPyTorch's GPLVM
  tutorial (one variational ``q(u)`` per output dimension, ``VariationalStrategy`` with
  learnt inducing inputs, a shared scaled RBF kernel with one length-scale per latent
  dimension, a Gaussian likelihood per output dimension with the same noise floor,
  ``VariationalELBO``, Adam lr 0.01 on mini-batches of ``--gpytorch-batch``) started from the
  same latents and inducing inputs. ``--gpytorch-latent variational`` (default, the
  tutorial's Bayesian GPLVM): ``VariationalLatentVariable``, ``q(X)`` under a ``N(0, I)``
  prior, decoded at its mean; ``point``: ``PointLatentVariable`` (the model family of
  ``StochasticSparseGPLVM``). Runs ``--gpytorch-steps`` steps or ``--budget`` seconds,
  whichever comes first: wall and CPU time, steps, reconstruction nMSE at the end and at
  the wall times of ``--checkpoints`` (the clock stopped while it is computed).

``--cpu-budget`` makes ``--budget`` the process's CPU seconds for the two GPy peers (wall
seconds otherwise; GPyTorch's budget stays in wall seconds of its steps).

The nMSE is motionlatent's: per-dimension squared error over the data variance, averaged.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def nmse(prediction: np.ndarray, target: np.ndarray) -> float:
    """``motionlatent.evaluation.nmse``: squared error / variance per dimension, averaged.

    As there, a dimension whose variance is below 1e-12 of the largest (a joint that the
    fixed orientation keeps still) is normalised by the mean variance of the others.
    """
    variance = target.var(axis=0)
    constant = variance < 1e-12 * variance.max()
    variance = np.where(constant, variance[~constant].mean(), variance)
    return float((((prediction - target) ** 2).mean(axis=0) / variance).mean())


class _OutOfTime(Exception):
    """Raised from inside GPy's objective when the budget is spent (ends L-BFGS-B)."""


def _gpy_optimize(model, budget: float, cpu_budget: bool) -> dict:
    """GPy's default optimiser (L-BFGS-B) on ``model`` until it converges or the budget ends.

    Every objective + gradient evaluation is recorded as (wall seconds, value) with the
    process's CPU seconds beside it; ``budget`` is in CPU seconds if ``cpu_budget`` else
    wall seconds. Returns the timing and trace figures common to the GPy peers.
    """
    trace: list[tuple[float, float]] = []
    cpu_trace: list[float] = []
    objective = model._objective_grads
    cpu_start = time.process_time()
    start = time.perf_counter()

    def recorded(x):
        value, gradient = objective(x)
        trace.append((time.perf_counter() - start, float(np.asarray(value).reshape(-1)[0])))
        cpu_trace.append(time.process_time() - cpu_start)
        if (cpu_trace[-1] if cpu_budget else trace[-1][0]) > budget:
            raise _OutOfTime
        return value, gradient

    model._objective_grads = recorded
    converged = True
    try:
        model.optimize("lbfgsb", max_iters=100_000, messages=False)
    except _OutOfTime:
        converged = False
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    step = max(1, len(trace) // 200)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "budget": {"seconds": budget, "clock": "cpu" if cpu_budget else "wall"},
        "load_average_end": os.getloadavg(),
        "evaluations": len(trace),
        "s_per_evaluation": wall / max(1, len(trace)),
        "cpu_s_per_evaluation": cpu / max(1, len(trace)),
        "final_nll": -float(np.asarray(model.log_likelihood()).reshape(-1)[0]),
        "converged": converged,
        "trace": trace[::step] + trace[-1:],
        "cpu_trace": cpu_trace[::step] + cpu_trace[-1:],
    }


def _gpy_noise(model, problem: dict) -> None:
    """motionlatent's noise start and floor (1e-5 of the data variance) on a GPy model.

    Without the floor noise-free data drive the noise, and so the bound, without limit,
    and bounds would not compare.
    """
    floor = float(problem["min_noise_variance"])
    model.likelihood.variance.constrain_bounded(floor, 1e6, warning=False)
    model.likelihood.variance[:] = float(problem["noise_variance"])


def _gpy_nmse(model, X: np.ndarray, problem: dict) -> float:
    """nMSE in data units of the model's predictive mean at the ``(N, q)`` latents ``X``."""
    mean, _ = model.predict(X)
    scale, offset = problem["data_scale"], problem["data_mean"]
    return nmse(mean * scale + offset, problem["Y"] * scale + offset)


def gpy_sparse_gplvm(problem: dict, budget: float, cpu_budget: bool = False) -> dict:
    import GPy

    Y, Z = problem["Y"], problem["Z"]
    kernel = GPy.kern.RBF(Z.shape[1], variance=float(problem["signal_variance"]),
                          lengthscale=float(problem["lengthscale"]))
    model = GPy.models.SparseGPLVM(Y, Z.shape[1], X=Z.copy(), kernel=kernel,
                                   num_inducing=problem["inducing"].shape[0])
    model.Z[:] = problem["inducing"]
    _gpy_noise(model, problem)
    load_start = os.getloadavg()
    result = _gpy_optimize(model, budget, cpu_budget)
    return {"version": GPy.__version__, "load_average_start": load_start, **result,
            "recon_nmse": _gpy_nmse(model, np.asarray(model.X), problem)}


def gpy_bayesian_gplvm(problem: dict, budget: float, cpu_budget: bool = False,
                       x_variance: float = 0.01) -> dict:
    """``GPy.models.BayesianGPLVM`` from the shared start; ``x_variance``: ``q(X)``'s at it.

    ``q(X)`` starts at the shared latents with the same variance for every point and
    dimension (GPy's own default draws it from U(0, 0.1)); the kernel is ARD with the
    shared length-scale in each dimension. nMSE: the predictive mean at ``q(X)``'s mean.
    """
    import GPy

    Y, Z = problem["Y"], problem["Z"]
    q = Z.shape[1]
    kernel = GPy.kern.RBF(q, variance=float(problem["signal_variance"]),
                          lengthscale=np.full(q, float(problem["lengthscale"])), ARD=True)
    model = GPy.models.BayesianGPLVM(Y, q, X=Z.copy(), X_variance=np.full(Z.shape, x_variance),
                                     Z=problem["inducing"].copy(), kernel=kernel,
                                     num_inducing=problem["inducing"].shape[0])
    _gpy_noise(model, problem)
    load_start = os.getloadavg()
    result = _gpy_optimize(model, budget, cpu_budget)
    return {"version": GPy.__version__, "load_average_start": load_start,
            "objective": "negative ELBO (not the collapsed bound)",
            "x_variance_start": x_variance, **result,
            "x_variance_final_median": float(np.median(np.asarray(model.X.variance))),
            "recon_nmse": _gpy_nmse(model, np.asarray(model.X.mean), problem)}


def gpytorch_bayesian_gplvm(problem: dict, steps: int, budget: float, batch_size: int = 100,
                            latent: str = "variational",
                            checkpoints: tuple[float, ...] = ()) -> dict:
    import gpytorch
    import torch
    from gpytorch.models.gplvm import (
        BayesianGPLVM,
        PointLatentVariable,
        VariationalLatentVariable,
    )
    from gpytorch.priors import NormalPrior
    from gpytorch.variational import CholeskyVariationalDistribution, VariationalStrategy

    torch.set_num_threads(1)
    torch.manual_seed(0)
    Y = torch.tensor(problem["Y"])
    Z = torch.tensor(problem["Z"])
    N, D = Y.shape
    M, q = problem["inducing"].shape
    if latent == "variational":
        prior = NormalPrior(torch.zeros(N, q, dtype=Y.dtype), torch.ones(N, q, dtype=Y.dtype))
        latents = VariationalLatentVariable(N, D, q, torch.nn.Parameter(Z.clone()), prior)
    elif latent == "point":
        latents = PointLatentVariable(N, q, torch.nn.Parameter(Z.clone()))
    else:
        raise ValueError(f"latent must be 'variational' or 'point', got {latent!r}")

    class Model(BayesianGPLVM):
        def __init__(self):
            batch = torch.Size([D])
            inducing = torch.tensor(problem["inducing"])[None].repeat(D, 1, 1)
            q_u = CholeskyVariationalDistribution(M, batch_shape=batch)
            q_f = VariationalStrategy(self, inducing, q_u, learn_inducing_locations=True)
            super().__init__(latents, q_f)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=q))

        def forward(self, X):
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(X), self.covar_module(X)
            )

    scale, offset = problem["data_scale"], problem["data_mean"]

    def reconstruction_nmse(model) -> float:
        """nMSE of the data decoded at the latents' mean (``q(X)``'s mean, or the points)."""
        model.eval()
        with torch.no_grad():
            X = model.X.q_mu if latent == "variational" else model.X.X
            mean = torch.cat([model(X[i:i + 1000]).mean.T for i in range(0, N, 1000)])
        model.train()
        return nmse(mean.numpy() * scale + offset, problem["Y"] * scale + offset)

    with gpytorch.settings.cholesky_jitter(double_value=1e-6):
        model = Model().double()
        likelihood = gpytorch.likelihoods.GaussianLikelihood(
            batch_shape=torch.Size([D]),
            noise_constraint=gpytorch.constraints.GreaterThan(float(problem["min_noise_variance"])),
        )
        likelihood = likelihood.double()
        elbo = gpytorch.mlls.VariationalELBO(likelihood, model, num_data=N)
        optimizer = torch.optim.Adam(
            [{"params": model.parameters()}, {"params": likelihood.parameters()}], lr=0.01
        )
        batch_size = min(batch_size, N)
        pending = sorted(checkpoints)
        at_checkpoints = []
        elapsed, cpu = 0.0, 0.0
        for step in range(1, steps + 1):
            started, cpu_started = time.perf_counter(), time.process_time()
            index = torch.randperm(N)[:batch_size]
            optimizer.zero_grad()
            output = model(model.sample_latent_variable()[index])
            loss = -elbo(output, Y[index].T).sum()
            loss.backward()
            optimizer.step()
            elapsed += time.perf_counter() - started
            cpu += time.process_time() - cpu_started
            while pending and elapsed >= pending[0]:
                at_checkpoints.append({"wall_s": elapsed, "cpu_s": cpu, "steps": step,
                                       "recon_nmse": reconstruction_nmse(model)})
                pending.pop(0)
            if elapsed > budget:
                break
        recon = reconstruction_nmse(model)
    return {
        "version": gpytorch.__version__,
        "latent": latent,
        "wall_s": elapsed,
        "cpu_s": cpu,
        "steps": step,
        "batch_size": batch_size,
        "final_loss": float(loss.detach()),
        "recon_nmse": recon,
        "checkpoints": at_checkpoints,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem")
    parser.add_argument("--budget", type=float, default=300.0)
    parser.add_argument("--gpytorch-steps", type=int, default=3000)
    parser.add_argument("--gpytorch-batch", type=int, default=100,
                        help="mini-batch size (the tutorial's 100)")
    parser.add_argument("--gpytorch-latent", choices=("variational", "point"),
                        default="variational")
    parser.add_argument("--checkpoints", default="",
                        help="comma-separated wall times (s) of intermediate GPyTorch nMSEs")
    parser.add_argument("--cpu-budget", action="store_true",
                        help="--budget in CPU seconds for the GPy peers (else wall seconds)")
    parser.add_argument("--gpy-x-variance", type=float, default=0.01,
                        help="GPy BayesianGPLVM's q(X) variance at the start")
    parser.add_argument("--only", default="gpy,gpytorch",
                        help="comma-separated peers to run: gpy, gpy_bayesian, gpytorch")
    args = parser.parse_args()
    import torch

    problem = {k: v.numpy() for k, v in torch.load(args.problem, weights_only=True).items()}
    checkpoints = tuple(float(t) for t in args.checkpoints.split(",") if t)
    runs = {
        "gpy": ("gpy_sparse_gplvm", lambda: gpy_sparse_gplvm(problem, args.budget,
                                                             args.cpu_budget)),
        "gpy_bayesian": ("gpy_bayesian_gplvm", lambda: gpy_bayesian_gplvm(
            problem, args.budget, args.cpu_budget, args.gpy_x_variance)),
        "gpytorch": ("gpytorch_bayesian_gplvm", lambda: gpytorch_bayesian_gplvm(
            problem, args.gpytorch_steps, args.budget, args.gpytorch_batch,
            args.gpytorch_latent, checkpoints)),
    }
    result = {}
    for key in args.only.split(","):
        if key not in runs:
            raise SystemExit(f"--only: unknown peer {key!r} (gpy, gpy_bayesian, gpytorch)")
        name, run = runs[key]
        try:
            result[name] = run()
        except Exception as err:  # a peer that cannot run is reported, not fatal
            result[name] = {"error": f"{type(err).__name__}: {err}"}
        print(json.dumps({name: {k: v for k, v in result[name].items()
                                 if k not in ("trace", "cpu_trace")}}),
              file=sys.stderr, flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
