"""Benchmark: GPLVM NLL + gradient evaluations and full fits (PCA init, L-BFGS to convergence).

Prints one JSON object:

- ``evaluation``: seconds per NLL + gradient evaluation (the L-BFGS closure) at
  ``(N, D) = (256, 6), (1024, 6), (2000, 63)``: the library's closed-form gradient as the
  trainer calls it (``GPLVM.nll_and_gradient``, no autograd), the same through autograd
  (``nll().backward()``, as with priors) and, as the reference, plain autograd through
  ``cholesky`` + ``cholesky_solve``; beside them, measured interleaved in the same run, the
  linear-algebra floor (``floor_s``: a Cholesky factor and the inverse from it of the same
  ``K``, as torch's ``cholesky`` + ``cholesky_inverse`` and as LAPACK ``potrf`` + ``potri``,
  which the closed form calls) and ``over_floor``, the evaluation's multiple of the lower;
- ``fit``: full fits on those sizes (wall time, L-BFGS iterations and evaluations, time per
  iteration, final NLL, reconstruction nMSE, whether the relative NLL change per trainer
  step fell below 1e-9 three times in a row);
- ``scaling``: the same fit at ``D = 6`` for ``N = 256, 512, 1024, 2000``.

Every figure is the median of ``--repeats`` runs (3). The data are a smooth 2-D manifold:
a regular grid of intrinsic coordinates in ``[-1, 1]^2`` (as the paper's 16 x 16 task-space
grid) mapped to ``D`` dimensions by a fixed random tanh network (seeded), with no noise,
so the fitted noise variance runs to the model's floor (1e-5 of the data variance), as
with IK data.

Run from the repository root: ``python scripts/benchmarks/bench_gplvm.py [--quick]``.
Never collected by pytest.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import torch

from _timing import median_seconds
from scipy.linalg import lapack

from motionlatent._io import write_json
from motionlatent.gplvm import GPLVM, nmse
from motionlatent.training import EarlyStopping, GPLVMLitModule, Trainer
from motionlatent.threads import set_num_threads

GRIDS = {256: (16, 16), 512: (16, 32), 1024: (32, 32), 2000: (40, 50)}


def manifold(num_data: int, data_dim: int, seed: int = 0) -> torch.Tensor:
    """``(N, D)``: a grid in ``[-1, 1]^2`` through a fixed random tanh network."""
    rows, cols = GRIDS[num_data]
    u, v = torch.meshgrid(
        torch.linspace(-1, 1, rows, dtype=torch.float64),
        torch.linspace(-1, 1, cols, dtype=torch.float64),
        indexing="ij",
    )
    z = torch.stack([u.reshape(-1), v.reshape(-1)], dim=1)
    g = torch.Generator().manual_seed(seed)
    hidden = 16
    W1 = 1.5 * torch.randn(2, hidden, generator=g, dtype=torch.float64)
    b1 = torch.randn(hidden, generator=g, dtype=torch.float64)
    W2 = torch.randn(hidden, data_dim, generator=g, dtype=torch.float64) / math.sqrt(hidden)
    return torch.tanh(z @ W1 + b1) @ W2


def autograd_nll(model: GPLVM) -> torch.Tensor:
    """Reference: the same NLL with autograd through the factorisation (no closed form)."""
    K = model.covariance()
    L = torch.linalg.cholesky(K)
    alpha = torch.cholesky_solve(model.Y, L)
    N, D = model.Y.shape
    return (
        D * L.diagonal().log().sum()
        + 0.5 * (model.Y * alpha).sum()
        + 0.5 * N * D * math.log(2 * math.pi)
    )


def seconds_per_evaluation(model: GPLVM, nll, repeats: int) -> float:
    """Median wall time of one autograd closure: zero_grad, NLL, backward."""

    def closure() -> None:
        model.zero_grad()
        nll(model).backward()

    return median_closure_seconds(closure, repeats)


def seconds_per_closed_form_evaluation(model: GPLVM, repeats: int) -> float:
    """Median wall time of the trainer's GPLVM closure: ``nll_and_gradient``, no autograd."""

    def closure() -> None:
        _, gradients = model.nll_and_gradient()
        for parameter, gradient in gradients.items():
            parameter.grad = gradient

    return median_closure_seconds(closure, repeats)


def floor_seconds(model: GPLVM, repeats: int) -> dict:
    """Median seconds of the factor + inverse of ``model``'s ``K``, torch's and LAPACK's.

    Interleaved with the trainer's closure (same ``repeats``), so that the ratio sees the
    same load; the ``K`` is formed once, outside the timing.
    """
    K = model.covariance().detach().clone()

    def torch_floor() -> None:
        torch.cholesky_inverse(torch.linalg.cholesky(K))

    def lapack_floor() -> None:
        factor, _ = lapack.dpotrf(K.numpy().T, lower=0, clean=0, overwrite_a=0)
        lapack.dpotri(factor, lower=0, overwrite_c=1)

    def closure() -> None:
        model.nll_and_gradient()

    timed = {"closed_form": closure, "torch_cholesky_inverse": torch_floor,
             "lapack_potrf_potri": lapack_floor}
    times: dict = {name: [] for name in timed}
    for fn in timed.values():
        fn()
    for _ in range(repeats):
        for name, fn in timed.items():
            times[name].append(median_seconds(fn, 1)[0])
    medians = {name: statistics.median(values) for name, values in times.items()}
    floor = min(medians["torch_cholesky_inverse"], medians["lapack_potrf_potri"])
    return {**{f"{name}_s": value for name, value in medians.items()},
            "over_floor": medians["closed_form"] / floor}


def median_closure_seconds(closure, repeats: int) -> float:
    """Median wall time of ``closure()`` over ``repeats`` calls, after one warm-up call."""
    closure()
    return median_seconds(closure, repeats)[0]


def fit_once(Y: torch.Tensor, max_steps: int) -> dict:
    """One fit from PCA until the NLL plateaus (or ``max_steps``); its figures."""
    model = GPLVM(Y, 2)
    stopping = EarlyStopping(min_rel_delta=1e-9, patience=3)
    trainer = Trainer(max_steps=max_steps, callbacks=[stopping], enable_progress_bar=False)
    start = time.perf_counter()
    trainer.fit(GPLVMLitModule(model))
    wall = time.perf_counter() - start
    optimizer = trainer.optimizers[0]
    iterations = optimizer.state[optimizer.param_groups[0]["params"][0]]["n_iter"]
    with torch.no_grad():
        return {
            "wall_s": wall,
            "steps": trainer.global_step,
            "iterations": iterations,
            "evaluations": trainer.num_evaluations,
            "s_per_iteration": wall / iterations,
            "s_per_evaluation": wall / trainer.num_evaluations,
            "final_nll": float(model.nll()),
            "recon_nmse": float(nmse(model.reconstruct(), Y)),
            "noise_variance": float(model.noise_variance),
            "converged": stopping.stopped_step is not None,
        }


def median_fit(Y: torch.Tensor, repeats: int, max_steps: int) -> dict:
    """Median of ``repeats`` fits (convergence flags listed per run)."""
    runs = [fit_once(Y, max_steps) for _ in range(repeats)]
    out = {key: statistics.median(r[key] for r in runs) for key in runs[0] if key != "converged"}
    out["converged"] = [r["converged"] for r in runs]
    out["max_steps"] = max_steps
    return out


def progress(section: str, key: str, value: dict) -> None:
    """One line per finished figure on stderr (the JSON on stdout comes at the end)."""
    print(json.dumps({section: {key: value}}), file=sys.stderr, flush=True)


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch and BLAS threads (1, as the app: 2 made the 256 fit 35 %% slower)",
    )
    parser.add_argument("--quick", action="store_true", help="only N = 256")
    parser.add_argument("--output", default=None, help="also write the JSON to this file")
    parser.add_argument(
        "--max-steps",
        type=int,
        default=100,
        help="trainer steps per fit (20 L-BFGS iterations each) at N <= 1024",
    )
    parser.add_argument(
        "--max-steps-large",
        type=int,
        default=15,
        help="trainer steps per fit at N = 2000 (a cap on wall time)",
    )
    args = parser.parse_args()
    set_num_threads(args.threads)
    # torch imports torch._dynamo when the first optimizer of a process is built (~1.5 s);
    # pay it here so that every timed fit is alike, and report it apart.
    start = time.perf_counter()
    torch.optim.LBFGS([torch.zeros(1, requires_grad=True)])
    first_optimizer_s = time.perf_counter() - start

    sizes = [(256, 6)] if args.quick else [(256, 6), (1024, 6), (2000, 63)]
    scaling_sizes = [] if args.quick else [256, 512, 1024, 2000]
    result: dict = {
        "benchmark": "bench_gplvm",
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "machine": platform.processor() or platform.machine(),
        "repeats": args.repeats,
        "first_optimizer_import_s": first_optimizer_s,
        "evaluation": {},
        "fit": {},
        "scaling": {},
    }
    for num_data, data_dim in sizes:
        Y = manifold(num_data, data_dim)
        model = GPLVM(Y, 2)
        # Median of many closures where they are cheap: single ones vary by 2x on a shared host.
        evaluations = max(args.repeats, {256: 300, 1024: 50}.get(num_data, 5))
        closed_form = seconds_per_closed_form_evaluation(model, evaluations)
        fused = seconds_per_evaluation(model, lambda m: m.nll(), evaluations)
        plain = seconds_per_evaluation(model, autograd_nll, args.repeats)
        result["evaluation"][f"{num_data}x{data_dim}"] = {
            "closed_form_s": closed_form,
            "closed_form_through_autograd_s": fused,
            "autograd_s": plain,
            "speedup": plain / closed_form,
            "floor": floor_seconds(model, evaluations),
            "load_average": os.getloadavg(),
        }
        progress(
            "evaluation", f"{num_data}x{data_dim}", result["evaluation"][f"{num_data}x{data_dim}"]
        )
        steps = args.max_steps if num_data <= 1024 else args.max_steps_large
        result["fit"][f"{num_data}x{data_dim}"] = median_fit(Y, args.repeats, steps)
        progress("fit", f"{num_data}x{data_dim}", result["fit"][f"{num_data}x{data_dim}"])
    for num_data in scaling_sizes:
        key = f"{num_data}x6"
        if key in result["fit"]:
            result["scaling"][key] = result["fit"][key]
            continue
        steps = args.max_steps if num_data <= 1024 else args.max_steps_large
        result["scaling"][key] = median_fit(manifold(num_data, 6), args.repeats, steps)
        progress("scaling", key, result["scaling"][key])
    print(json.dumps(result, indent=1))
    if args.output:
        write_json(args.output, result, indent=1)


if __name__ == "__main__":
    main()
