"""Benchmark: sparse GPLVM fits of N = 10^5 skeleton frames under one wall-clock budget.

Issue 15's target is "N = 10^5 in <= 10 min" on one CPU process. Three ways to spend the
budget on the same data (``bench_sparse.skeleton_movements``, D = 74, unit-variance
channels), the same start (PCA latents, k-means inducing inputs, M = ``--num-inducing``),
one thread:

- ``stochastic``: ``StochasticSparseGPLVM`` with batches of 1000, Adam lr 0.01 and the
  ``trainer=adam_stochastic`` plateau test until the budget; ``q(u)`` by Adam with
  ``q_update_every="epoch"`` unless ``--natural-gradient-lr`` (the flags' defaults are the
  preset before issue 15's natural gradients; ``--natural-gradient-lr 0.1 --q-update-every
  0`` is ``model=sparse_gplvm_stochastic`` since);
- ``coarse``: the collapsed ``SparseGPLVM`` by ``fit_gplvm(coarse_stride=k)`` (L-BFGS on
  every ``k``-th frame, then on all) until the budget;
- ``coarse_stochastic``: the coarse collapsed fit, then ``StochasticSparseGPLVM`` started
  from it (``initialise_from_coarse``: hyperparameters, inducing inputs, nearest-neighbour
  latents, the optimal ``q(u)``) and Adam as ``stochastic`` for the rest of the budget;
- ``first_step`` (a diagnostic, not a fit): ``coarse_stochastic``'s start after a coarse
  fit of ``--budget``, then from that same state one Adam step (lr 0.01, one seeded batch of
  1000) on each parameter group alone (``q_mean``, ``q_sqrt``, latents, inducing inputs,
  hyperparameters), on all of them, and a natural-gradient step on ``q(u)``
  (``--natural-gradient-lr``, default 0.1 here) followed by Adam's step on the rest: which
  parameter's first step ruins the coarse start.

``--coarse-budget`` ends the coarse fit of ``coarse_stochastic`` after that many seconds,
leaving the rest of the budget to the stochastic phase. ``--freeze-inducing`` keeps a stochastic model's inducing inputs where they start (the
coarse fit's, for ``coarse_stochastic``). ``--natural-gradient-lr rho`` trains ``q(u)`` of the stochastic methods by natural-gradient
steps of size ``rho`` (``StochasticSparseGPLVM(natural_gradient_lr=rho)``; Adam then has
only the latents, inducing inputs and hyperparameters); ``--q-update-every`` (default
``epoch``, the preset's) its analytic ``q(u)`` resets.

At ``--checkpoints`` seconds of the budget (and at its end) each records the reconstruction
nMSE (``motionlatent.evaluation.nmse`` of ``reconstruct()``, data units, as
``bench_sparse.py``) and the collapsed bound at the current latents and hyperparameters
(``SparseGPLVM.nll()``, the same objective for all three; a stochastic model's ``q(u)`` is
not used by it). The time these evaluations take is left out of the budget clock (wall
seconds, or with ``--cpu-budget`` this process's CPU seconds, which a loaded shared machine
inflates least); wall and CPU seconds of the whole run, these evaluations included, are
reported with the load average. Prints one JSON object.

Run from the repository root: ``python scripts/benchmarks/bench_sparse_budget.py --method
coarse``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

from bench_sparse import skeleton_movements

from motionlatent._io import save_torch, write_json
from motionlatent.data import mocap_file
from motionlatent.evaluation import nmse
from motionlatent.gplvm import SparseGPLVM, StochasticSparseGPLVM
from motionlatent.threads import set_num_threads
from motionlatent.training import (Callback, coarse_copy, default_optimizer, fit_gplvm,
                                   initialise_from_coarse)


def collapsed_nll(model: SparseGPLVM) -> float:
    """The collapsed (VFE) bound's NLL at ``model``'s latents, inducing inputs and
    hyperparameters (a stochastic model's ``q(u)`` left out)."""
    with torch.no_grad():
        if type(model) is SparseGPLVM:
            return float(model.nll())
        collapsed = SparseGPLVM(model.Y, model.latent_dim, Z_init=model.Z.detach(),
                                num_inducing=model.num_inducing,
                                inducing_init=model.inducing.detach())
        collapsed.Y = model.Y
        collapsed.load_state_dict(
            {k: v for k, v in model.state_dict().items() if not k.startswith("q_")},
            strict=True)
        return float(collapsed.nll())


class Budget:
    """A clock that leaves out the checkpoint evaluations, and the checkpoints.

    ``clock``: ``time.perf_counter`` (wall seconds) or ``time.process_time`` (this process's
    CPU seconds: what a loaded shared machine inflates least).
    """

    def __init__(self, seconds: float, checkpoints: list[float],
                 clock=time.perf_counter) -> None:
        self.seconds = seconds
        self.pending = sorted(c for c in checkpoints if c < seconds)
        self.records: list[dict] = []
        self.paused = 0.0
        self.clock = clock
        self.cpu_start = time.process_time()
        self.wall_start = time.perf_counter()
        self.start = clock()

    def elapsed(self) -> float:
        return self.clock() - self.start - self.paused

    def over(self) -> bool:
        return self.elapsed() > self.seconds

    def record(self, model: SparseGPLVM, phase: str, at: float | None = None) -> None:
        begin = self.clock()
        with torch.no_grad():
            recon = float(nmse(model.reconstruct(), model.Y * model.data_scale
                               + model.data_mean))
        self.records.append({
            "budget_s": at, "elapsed_s": self.elapsed(), "phase": phase,
            "wall_s": time.perf_counter() - self.wall_start,
            "num_data": model.num_data, "recon_nmse": recon,
            "collapsed_nll": collapsed_nll(model),
            "cpu_s": time.process_time() - self.cpu_start,
            "load_average": os.getloadavg(),
        })
        print(json.dumps(self.records[-1]), file=sys.stderr, flush=True)
        self.paused += self.clock() - begin

    def check(self, model: SparseGPLVM, phase: str) -> None:
        while self.pending and self.elapsed() >= self.pending[0]:
            self.record(model, phase, self.pending.pop(0))


class StopAtBudget(Callback):
    """Checkpoints after every Adam step; stops the trainer when the budget is spent."""

    def __init__(self, budget: Budget, model: SparseGPLVM, phase: str) -> None:
        self.budget, self.model, self.phase = budget, model, phase

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.budget.check(self.model, self.phase)
        if self.budget.over():
            trainer.should_stop = True


def lbfgs_fit(model: SparseGPLVM, budget: Budget, stride: int | None, min_rel_delta: float,
              phase: str = "full") -> dict:
    """``fit_gplvm`` with L-BFGS (coarse-to-fine if ``stride``) until converged or the budget.

    Every evaluation checks the budget (a zero gradient once it is spent ends L-BFGS's step,
    as ``bench_sparse.traced_fit`` does); checkpoints during the coarse fit record the
    coarse model. ``phase``: what checkpoints of ``model`` itself are called.
    """
    counts = {"coarse": 0, phase: 0}
    evaluate = SparseGPLVM.nll_and_gradient

    def recorded(self):
        value, gradients = evaluate(self)
        now = phase if self is model else "coarse"
        counts[now] += 1
        budget.check(self, now)
        if budget.over():
            gradients = {p: torch.zeros_like(g) for p, g in gradients.items()}
        return value, gradients

    SparseGPLVM.nll_and_gradient = recorded
    try:
        fit_gplvm(model, optimizer=default_optimizer, max_steps=100_000,
                  min_rel_delta=min_rel_delta, patience=3, num_threads=1,
                  coarse_stride=stride, enable_progress_bar=False)
    finally:
        SparseGPLVM.nll_and_gradient = evaluate
    return {"evaluations": counts, "converged": not budget.over()}


def adam_fit(model: StochasticSparseGPLVM, budget: Budget, phase: str) -> dict:
    """``trainer=adam_stochastic``'s settings (Adam lr 0.01, min_rel_delta 1e-8, patience
    200) with ``max_steps`` left to the budget."""
    fit_gplvm(model, optimizer=functools.partial(torch.optim.Adam, lr=0.01),
              max_steps=10_000_000, min_rel_delta=1e-8, patience=200, seed=0, num_threads=1,
              callbacks=[StopAtBudget(budget, model, phase)], enable_progress_bar=False)
    return {"training_calls": model._training_calls, "converged": not budget.over()}


def first_step(model: StochasticSparseGPLVM, budget: Budget, rho: float) -> dict:
    """One step on each parameter group alone from ``model``'s state (see the docstring).

    Each row: the group, the largest change of its entries, and the checkpoint record
    (nMSE of ``reconstruct()`` with the stepped ``q(u)``, the collapsed bound) plus the full
    bound ``nll()`` after the step.
    """
    state = {k: v.clone() for k, v in model.state_dict().items()}
    trainable = {name: p.requires_grad for name, p in model.named_parameters()}
    named = dict(model.named_parameters())
    groups = {
        "q_mean": ["q_mean"], "q_sqrt": ["q_sqrt"], "latents": ["latents"],
        "inducing": ["inducing"],
        "hyperparameters": [n for n in named if n.rsplit(".", 1)[-1].startswith("raw_")],
    }
    rest = [n for n in named if n not in ("q_mean", "q_sqrt")]
    groups["all"] = list(named)
    torch.manual_seed(0)
    index = torch.randperm(model.num_data)[:1000]
    rows = []

    def row(name: str, names: list[str], natural: bool) -> None:
        model.load_state_dict(state)
        for n, p in named.items():
            p.requires_grad_(n in names)
        if natural:
            model.natural_gradient_step_(index, lr=rho)
        model.zero_grad()
        model.minibatch_nll(index).backward()
        torch.optim.Adam([named[n] for n in names], lr=0.01).step()
        change = max(float((named[n].detach() - state[n]).abs().max()) for n in
                     (names + ["q_mean", "q_sqrt"] if natural else names))
        budget.record(model, name)
        with torch.no_grad():
            budget.records[-1]["nll"] = float(model.nll())
        rows.append({"step": name, "max_abs_change": change, **budget.records[-1]})

    budget.record(model, "start")
    with torch.no_grad():
        rows.append({"step": "start", "nll": float(model.nll()), **budget.records[-1]})
    for name, names in groups.items():
        row(f"adam_{name}", names, natural=False)
    row(f"natural_{rho}_then_adam_rest", rest, natural=True)
    row(f"natural_{rho}_then_adam_rest_but_inducing", [n for n in rest if n != "inducing"],
        natural=True)
    # The inducing step again, then q(u) back at its optimum: what is left of the damage
    # once q(u) follows the moved inducing inputs.
    row("adam_inducing", ["inducing"], natural=False)
    model.optimal_q_()
    budget.record(model, "adam_inducing_then_optimal_q")
    rows.append({"step": "adam_inducing_then_optimal_q", **budget.records[-1]})
    model.load_state_dict(state)
    with torch.no_grad():
        inducing = model.inducing.detach()
        distance = torch.cdist(inducing, inducing) + torch.diag(
            torch.full((model.num_inducing,), float("inf"), dtype=inducing.dtype))
        L_uu = model._inducing_factor(model.signal_variance, model.lengthscale)
        scales = {
            "lengthscale": float(model.lengthscale),
            "latent_std": model.Z.detach().std(dim=0).tolist(),
            "inducing_nearest_distance_median": float(distance.min(dim=1).values.median()),
            "inducing_nearest_distance_min": float(distance.min()),
            "K_uu_condition": float(torch.linalg.cond(L_uu @ L_uu.T)),
            "q_mean_abs_median": float(model.q_mean.detach().abs().median()),
        }
    for n, p in named.items():
        p.requires_grad_(trainable[n])
    return {"batch": 1000, "adam_lr": 0.01, "natural_gradient_lr": rho, "rows": rows,
            "start_scales": scales}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=("stochastic", "coarse", "coarse_stochastic",
                                             "first_step"), required=True)
    parser.add_argument("--natural-gradient-lr", type=float, default=None,
                        help="natural-gradient steps of this size on q(u) (stochastic "
                        "methods; default 0: Adam on q(u), the preset; first_step: 0.1)")
    parser.add_argument("--coarse-budget", type=float, default=None,
                        help="coarse_stochastic / first_step: stop the coarse fit after this "
                        "many seconds of the budget (default: the whole budget)")
    parser.add_argument("--freeze-inducing", action="store_true",
                        help="stochastic methods: keep the inducing inputs where they start "
                        "(learn_inducing=False)")
    parser.add_argument("--q-update-every", default="epoch",
                        help="StochasticSparseGPLVM's q_update_every (an int or 'epoch')")
    parser.add_argument("--num-data", type=int, default=100_000)
    parser.add_argument("--num-inducing", type=int, default=100)
    parser.add_argument("--budget", type=float, default=600.0,
                        help="seconds (wall, or CPU with --cpu-budget)")
    parser.add_argument("--cpu-budget", action="store_true",
                        help="count --budget and --checkpoints in this process's CPU seconds")
    parser.add_argument("--checkpoints", default="120,300", help="seconds, comma-separated")
    parser.add_argument("--coarse-stride", type=int, default=10)
    parser.add_argument("--min-rel-delta", type=float, default=1e-7,
                        help="the L-BFGS fits' plateau test (bench_sparse.py's default)")
    parser.add_argument("--bvh", default=None)
    parser.add_argument("--cache", default=None, help="folder to keep the generated data in")
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    set_num_threads(1)
    torch.optim.LBFGS([torch.zeros(1, requires_grad=True)])  # torch._dynamo import, once
    bvh = Path(args.bvh) if args.bvh else mocap_file("cmu_14_03_excerpt.bvh")
    cache = Path(args.cache) / f"skeleton_{args.num_data}.pt" if args.cache else None
    if cache is not None and cache.is_file():
        Y = torch.load(cache)
    else:
        Y = skeleton_movements(bvh, args.num_data)[: args.num_data]
        if cache is not None:
            save_torch(Y, cache)
    result: dict = {
        "benchmark": "bench_sparse_budget", "method": args.method, "torch": torch.__version__,
        "threads": torch.get_num_threads(), "machine": platform.processor()
        or platform.machine(), "num_data": args.num_data, "data_dim": Y.shape[1],
        "num_inducing": args.num_inducing, "budget_s": args.budget,
        "budget_clock": "cpu" if args.cpu_budget else "wall",
        "coarse_stride": args.coarse_stride, "min_rel_delta": args.min_rel_delta,
        "coarse_budget_s": args.coarse_budget,
        "load_average_start": os.getloadavg(),
    }
    budget = Budget(args.budget, [float(c) for c in args.checkpoints.split(",") if c],
                    time.process_time if args.cpu_budget else time.perf_counter)
    options = {"num_inducing": args.num_inducing, "scale_data": True}
    rho = args.natural_gradient_lr
    if rho is None:
        rho = 0.1 if args.method == "first_step" else 0.0
    q_update_every = (args.q_update_every if args.q_update_every == "epoch"
                      else int(args.q_update_every))
    stochastic = functools.partial(
        StochasticSparseGPLVM, Y, 2, batch_size=1000, q_update_every=q_update_every,
        natural_gradient_lr=0.0 if args.method == "first_step" else rho,
        learn_inducing=not args.freeze_inducing, **options)
    result.update(natural_gradient_lr=rho, q_update_every=args.q_update_every,
                  freeze_inducing=args.freeze_inducing)
    if args.method == "stochastic":
        torch.manual_seed(0)
        model = stochastic()
        result["fit"] = adam_fit(model, budget, "stochastic")
    elif args.method == "coarse":
        model = SparseGPLVM(Y, 2, **options)
        result["fit"] = lbfgs_fit(model, budget, args.coarse_stride, args.min_rel_delta)
    else:
        source = SparseGPLVM(Y, 2, **options)
        coarse, index = coarse_copy(source, args.coarse_stride)
        budget.seconds = args.coarse_budget or args.budget  # the coarse fit's share
        result["coarse_fit"] = lbfgs_fit(coarse, budget, None, args.min_rel_delta, "coarse")
        budget.seconds = args.budget
        torch.manual_seed(0)
        model = stochastic()
        initialise_from_coarse(model, coarse, index)
        result["coarse_end_s"] = budget.elapsed()
        if args.method == "first_step":
            budget.pending = []
            result["first_step"] = first_step(model, budget, rho)
        else:
            result["fit"] = adam_fit(model, budget, "stochastic")
    budget.record(model, "end", args.budget)
    result.update(
        wall_s=budget.records[-1]["wall_s"], cpu_s=budget.records[-1]["cpu_s"], checkpoints=budget.records,
        final_recon_nmse=budget.records[-1]["recon_nmse"],
        final_collapsed_nll=budget.records[-1]["collapsed_nll"],
        load_average_end=os.getloadavg(),
    )
    if isinstance(model, StochasticSparseGPLVM):
        with torch.no_grad():
            result["final_nll"] = float(model.nll())
            model.optimal_q_()
            result["final_recon_nmse_optimal_q"] = float(nmse(
                model.reconstruct(), model.Y * model.data_scale + model.data_mean))
    text = json.dumps(result, indent=1)
    print(text)
    if args.output:
        write_json(args.output, result)


if __name__ == "__main__":
    main()
