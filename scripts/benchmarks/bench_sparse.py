"""Benchmark: sparse GPLVMs at N = 10^3, 10^4, 10^5 on simulated PUMA and skeleton motion.

Prints one JSON object (progress lines go to stderr). Two data sets, many generated
movements each, stacked until they reach the largest N (the first N frames are used):

- ``puma``: minimum-jerk reaches, stars and figure-8s (``motionlatent.data.synthetic``) at
  random placements and rotations in the PUMA 560's workspace, through ``Robot.ik``
  (trajectory mode, the default orientation); movements with an unconverged point are
  dropped. ``D = 6`` joint angles [rad].
- ``skeleton``: the moving channels of a BVH capture (``--bvh``, else ``cmu_14_03_excerpt.bvh``
  found by ``motionlatent.data.mocap_file``: ``$MOTIONLATENT_MOCAP_DIR``, else the copy the
  package ships; a ``--bvh`` that is absent is skipped with the reason) driven through generated
  movements: each is a random segment of the capture replayed at a random speed (0.5-2x,
  100 frames, linear interpolation) plus a smooth random offset per channel (a half sine
  of 0.1 channel standard deviations). ``D = 74`` for the CMU excerpt; each channel is scaled
  to unit variance (``scale_data=True``), as rotations [rad] and root positions [file
  units] differ in scale.

For each data set and N (PCA init, float64, one thread):

- ``evaluation``: seconds per NLL + gradient evaluation of ``SparseGPLVM`` (VFE, closed
  form) at ``M = 50, 100, 200``, and the log-log slope of time vs N at each M;
- ``fit`` (N <= 10^4): ``fit_gplvm`` (L-BFGS, strong Wolfe) of ``SparseGPLVM`` with
  ``M = --num-inducing`` from k-means inducing inputs until the relative bound change per
  trainer step (20 iterations) stays below ``--min-rel-delta`` three times ("converged"), or
  ``--fit-budget`` seconds: wall time, the process's CPU time (what the shared machine's
  load inflates least), evaluations, final ``nll``, reconstruction nMSE (``motionlatent.
  evaluation.nmse``, data units), the load average; ``--history`` sets the L-BFGS pairs
  (default the library's 600; at N = 10^4 a direction from 600 pairs of 20,200 numbers
  costs about 0.8 of an evaluation, from 50 about 0.08); ``--coarse-stride k`` fits by
  ``fit_gplvm(coarse_stride=k)`` (every ``k``-th point first; the data are 100-frame
  movements, so every ``k``-th row is every ``k``-th frame of each for ``k`` dividing 100),
  ``--coarse-stride 50,10`` by several levels, coarsest first; the coarse fits' evaluations
  counted apart (per level too), their time in the trace's; ``--cpu-budget`` makes
  ``--fit-budget`` the process's CPU seconds (on a shared machine its wall seconds buy
  less and less as the load grows); each level's CPU inside its evaluations and inside
  the L-BFGS directions is recorded; ``--inverse-hessian`` sets ``CompactLBFGS``'s
  direction form (default ``auto``, what ``fit_gplvm`` itself uses: dense on the levels of
  at most ``lbfgs.DENSE_MAX_PARAMETERS_PER_PAIR`` parameters per pair, compact on every
  larger one, which includes every full fit here);
- ``stochastic`` (N = 10^5): ``StochasticSparseGPLVM`` with Adam (lr 0.01, batch
  ``--batch-size``) for ``--stochastic-steps`` steps, ``q(u)`` reset to its optimum every
  ``--q-update-every`` steps if set: wall time, final full bound, the
  collapsed bound at the learnt latents and hyperparameters (the gap is how far ``q(u)`` is
  from its optimum), reconstruction nMSE;
- ``exact`` (N <= 2000): the exact ``GPLVM``'s evaluation time and fit on the same data.

``bench_sparse_budget.py`` compares the stochastic model with coarse-to-fine collapsed fits
at N = 10^5 under one wall or CPU budget.

``--peers PYTHON`` runs ``bench_sparse_peers.py`` with that interpreter (a separate venv with
GPy and GPyTorch; never project dependencies) on the same normalised data, initial latents and
inducing inputs and adds its figures beside ours, plus, for GPy's ``SparseGPLVM`` (the same
collapsed bound), the wall and CPU time each needs to first reach the worse of the two final
bounds. ``--peer-only`` picks the peers (``gpy``, ``gpy_bayesian``: GPy's ``BayesianGPLVM``,
``gpytorch``), ``--cpu-budget`` makes ``--peer-budget`` CPU seconds for the GPy peers too,
``--gpytorch-*`` set GPyTorch's run (see
``bench_sparse_peers.py``), and with ``--cache`` the problem the peers start from is kept
there (``{data}_{N}_problem.pt``) to rerun one alone:
``.venv-peers/bin/python scripts/benchmarks/bench_sparse_peers.py FILE --only gpytorch``.

Run from the repository root: ``python scripts/benchmarks/bench_sparse.py [--quick]``.
Timings drift 2x with the machine's load: compare ratios within one run.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from _timing import median_seconds

import motionlatent as ml
from motionlatent._io import save_torch, write_json
from motionlatent.data import mocap_file, read_bvh
from motionlatent.evaluation import nmse
from motionlatent.gplvm import GPLVM, SparseGPLVM, StochasticSparseGPLVM
from motionlatent.threads import set_num_threads
from motionlatent.training import CompactLBFGS, default_optimizer, fit_gplvm
from motionlatent.training import lbfgs

HERE = Path(__file__).resolve().parent
PUMA_PLACEMENT = {"centre": (0.62, 0.0, -0.05), "plane_axes": ((0, 1, 0), (0, 0, 1))}


def progress(**record) -> None:
    """One JSON line per finished figure on stderr."""
    print(json.dumps(record), file=sys.stderr, flush=True)


def puma_movements(num_frames: int, seed: int = 0) -> torch.Tensor:
    """``(>= num_frames, 6)`` PUMA joint paths of generated task-space movements (IK)."""
    robot = ml.Robot.load("puma560")
    chunks, total, batch = [], 0, 0
    while total < num_frames:
        movements = []
        for k in range(10):  # 10 placements per IK batch: 6 reaches, 10 star rays, 3 figure-8s
            s = seed + 1000 * batch + k
            jitter = {"placement_jitter": 0.08, "rotation_jitter": math.pi, "seed": s}
            movements.append(ml.parallel_reaches(spacing=0.04, length=0.25, **jitter,
                                                 **PUMA_PLACEMENT).x)
            movements.append(ml.star(scale=0.08, **jitter, **PUMA_PLACEMENT).x)
            fig8 = ml.figure8(num_steps=100, scale=0.4, **jitter, **PUMA_PLACEMENT).x
            movements.append(fig8)
        x = torch.cat(movements)
        result = robot.ik(x, orientation=robot.default_rotation, trajectory=True)
        good = result.converged.all(dim=-1)
        q = result.q[good].reshape(-1, 6)
        chunks.append(q)
        total += q.shape[0]
        batch += 1
        progress(data="puma", frames=total, kept=int(good.sum()), movements=int(good.numel()))
    return torch.cat(chunks)


def skeleton_movements(bvh_path: Path, num_frames: int, seed: int = 0) -> torch.Tensor:
    """``(>= num_frames, D)`` moving channels of ``bvh_path`` replayed as random movements."""
    motion = torch.from_numpy(read_bvh(bvh_path).motion.copy())
    motion = motion[:, motion.std(dim=0) > 1e-8]
    frames, channels = motion.shape
    std = motion.std(dim=0)
    g = torch.Generator().manual_seed(seed)
    steps = 100
    t = torch.linspace(0, 1, steps, dtype=torch.float64)
    out, total = [], 0
    while total < num_frames:
        speed = 0.5 + 1.5 * float(torch.rand(1, generator=g, dtype=torch.float64))
        span = min(frames - 1, int(round(steps * speed)))
        start = int(torch.randint(0, frames - span, (1,), generator=g))
        position = start + t * span
        low = position.floor().long().clamp_max(frames - 2)
        weight = (position - low)[:, None]
        path = (1 - weight) * motion[low] + weight * motion[low + 1]
        offset = 0.1 * std * torch.randn(channels, generator=g, dtype=torch.float64)
        out.append(path + torch.sin(math.pi * t)[:, None] * offset)
        total += steps
    return torch.cat(out)


def log_log_slope(sizes: list[int], seconds: list[float]) -> float:
    """Least-squares slope of log(seconds) against log(N)."""
    x, y = np.log(sizes), np.log(seconds)
    return float(np.polyfit(x, y, 1)[0])


def evaluation_seconds(model: GPLVM, repeats: int) -> float:
    """Median seconds of ``nll_and_gradient`` (the trainer's closure), after one warm-up."""
    model.nll_and_gradient()
    return median_seconds(model.nll_and_gradient, repeats)[0]


def traced_fit(model: GPLVM, budget_s: float, min_rel_delta: float,
               history: int | None = None, coarse_stride: int | list[int] | None = None,
               coarse_min_rel_delta: float | None = None, cpu_budget: bool = False,
               inverse_hessian: str = "auto") -> dict:
    """Fit with L-BFGS; record (seconds, nll) at every evaluation; stop at the budget.

    ``history``: L-BFGS pairs (``None``: :data:`motionlatent.training.default_optimizer`'s).
    ``coarse_stride``: ``fit_gplvm``'s coarse-to-fine option (one stride or several levels);
    the coarse fits' evaluations are counted apart (``coarse``, and per level by its number
    of points in ``coarse["levels"]``) and their time is in every later trace entry.
    ``cpu_trace`` holds the process's CPU seconds at the same evaluations as ``trace``.
    ``cpu_budget``: ``budget_s`` is in the process's CPU seconds (else wall seconds).
    ``inverse_hessian``: ``CompactLBFGS``'s direction form.
    Each level (and the full fit, ``evaluation_cpu_s`` / ``direction_cpu_s`` at the top)
    also gets the CPU seconds inside its evaluations and inside ``CompactLBFGS``'s
    inverse-Hessian products (by form: ``compact``, ``dense``), the products counted to
    the model evaluated last.
    """
    trace: list[tuple[float, float]] = []
    cpu_trace: list[float] = []
    coarse: dict = {"evaluations": 0, "levels": {}}
    cls = type(model)
    evaluate = cls.nll_and_gradient
    optimizer = functools.partial(default_optimizer, inverse_hessian=inverse_hessian,
                                  **({} if history is None else {"history_size": history}))
    full = {"evaluation_cpu_s": 0.0, "direction_cpu_s": {}}
    current = [full]  # the figures of the model evaluated last
    products = {name: getattr(CompactLBFGS, name)
                for name in ("_inverse_hessian_times", "_dense_inverse_hessian_times")}

    def timed_product(name: str, form: str):
        def product(*args, **kwargs):
            began = time.process_time()
            try:
                return products[name](*args, **kwargs)
            finally:
                spent = current[0].setdefault("direction_cpu_s", {})
                spent[form] = spent.get(form, 0.0) + time.process_time() - began
        return staticmethod(product)

    load_start = os.getloadavg()
    cpu_start = time.process_time()
    start = time.perf_counter()

    def recorded(self):
        began = time.process_time()
        value, gradients = evaluate(self)
        spent = time.process_time() - began
        now = time.perf_counter() - start
        cpu = time.process_time() - cpu_start
        if self is model:
            trace.append((now, float(value)))
            cpu_trace.append(cpu)
            current[0] = full
        else:  # a coarse copy
            figures = dict(final_nll=float(value), wall_s=now, cpu_s=cpu)
            coarse.update(evaluations=coarse["evaluations"] + 1, **figures)
            level = coarse["levels"].setdefault(
                str(self.num_data), {"evaluations": 0, "evaluation_cpu_s": 0.0})
            level.update(evaluations=level["evaluations"] + 1, **figures)
            current[0] = level
        current[0]["evaluation_cpu_s"] += spent
        if (cpu if cpu_budget else now) > budget_s:  # out of time: a zero gradient ends the step
            gradients = {p: torch.zeros_like(g) for p, g in gradients.items()}
        return value, gradients

    cls.nll_and_gradient = recorded
    CompactLBFGS._inverse_hessian_times = timed_product("_inverse_hessian_times", "compact")
    CompactLBFGS._dense_inverse_hessian_times = timed_product("_dense_inverse_hessian_times",
                                                              "dense")
    try:
        # One thread as everywhere in this benchmark: fit_gplvm's "auto" would give a model of
        # N >= 4096 points every core, and with two threads on the shared 2-core machine an
        # N = 10^4 evaluation took 0.26 s of CPU instead of 0.05 s.
        fit_gplvm(model, optimizer=optimizer, max_steps=100_000, min_rel_delta=min_rel_delta,
                  patience=3, num_threads=1, coarse_stride=coarse_stride,
                  coarse_min_rel_delta=coarse_min_rel_delta)
    finally:
        cls.nll_and_gradient = evaluate
        for name, product in products.items():
            setattr(CompactLBFGS, name, staticmethod(product))
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    with torch.no_grad():
        recon = nmse(model.reconstruct(), model.Y * model.data_scale + model.data_mean)
    step = max(1, len(trace) // 200)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "budget": {"seconds": budget_s, "clock": "cpu" if cpu_budget else "wall"},
        "load_average": [load_start, os.getloadavg()],
        "history": history,
        "coarse_stride": coarse_stride,
        "coarse": coarse if coarse_stride else None,
        "coarse_min_rel_delta": coarse_min_rel_delta,
        "inverse_hessian": inverse_hessian,
        "dense_max_parameters_per_pair": lbfgs.DENSE_MAX_PARAMETERS_PER_PAIR,
        **full,
        "evaluations": len(trace),
        "s_per_evaluation": wall / len(trace),
        "first_nll": trace[0][1],
        "final_nll": trace[-1][1],
        "recon_nmse": float(recon),
        "converged": (cpu_trace[-1] if cpu_budget else trace[-1][0]) <= budget_s,
        "noise_variance": float(model.noise_variance.detach()),
        "trace": trace[::step] + [trace[-1]],
        "cpu_trace": cpu_trace[::step] + [cpu_trace[-1]],
    }


def stochastic_fit(Y: torch.Tensor, scale_data: bool, num_inducing: int, batch_size: int,
                   steps: int, q_update_every: int = 0) -> dict:
    """Adam on mini-batches of the uncollapsed bound; the full and collapsed bounds after."""
    torch.manual_seed(0)
    start = time.perf_counter()
    model = StochasticSparseGPLVM(Y, 2, num_inducing=num_inducing, batch_size=batch_size,
                                  scale_data=scale_data, q_update_every=q_update_every)
    setup = time.perf_counter() - start
    fit_gplvm(model, optimizer=lambda p: torch.optim.Adam(p, lr=0.01), max_steps=steps,
              min_rel_delta=0.0, patience=steps + 1, seed=0, num_threads=1)
    wall = time.perf_counter() - start
    with torch.no_grad():
        full = float(model.nll())
        collapsed = SparseGPLVM(Y, 2, Z_init=model.Z.detach(), num_inducing=num_inducing,
                                inducing_init=model.inducing.detach(), scale_data=scale_data)
        collapsed.load_state_dict(
            {k: v for k, v in model.state_dict().items() if not k.startswith("q_")},
            strict=True,
        )
        recon = nmse(model.reconstruct(), Y)
        return {
            "wall_s": wall,
            "setup_s": setup,
            "steps": steps,
            "batch_size": batch_size,
            "q_update_every": q_update_every,
            "epochs": steps * batch_size / Y.shape[0],
            "final_nll": full,
            "collapsed_nll_at_result": float(collapsed.nll()),
            "recon_nmse": float(recon),
        }


def run_peers(python: str, Y: torch.Tensor, model: SparseGPLVM, budget_s: float,
              peer_args: list[str], keep: Path | None = None) -> dict:
    """``bench_sparse_peers.py`` under ``python`` on the model's data and initial state.

    ``peer_args``: its further command-line arguments; ``keep``: also save the problem file
    (the tensors both sides start from) there, to rerun a peer alone.
    """
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "problem.pt" if keep is None else keep
        problem = {
            "Y": model.Y, "Z": model.Z.detach(), "inducing": model.inducing.detach(),
            "signal_variance": model.signal_variance.detach(),
            "lengthscale": model.lengthscale.detach(),
            "noise_variance": model.noise_variance.detach(),
            "min_noise_variance": model.min_noise_variance,
            "data_scale": model.data_scale, "data_mean": model.data_mean,
        }
        save_torch(problem, data)
        command = [python, str(HERE / "bench_sparse_peers.py"), str(data), "--budget",
                   str(budget_s), *peer_args]
        done = subprocess.run(command, capture_output=True, text=True,
                              env={**os.environ, "OMP_NUM_THREADS": "1",
                                   "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    if done.returncode != 0:
        return {"error": f"exit {done.returncode}: {done.stderr[-2000:]}"}
    return json.loads(done.stdout)


def time_to_reach(trace: list, target: float, cpu_trace: list | None = None) -> float | None:
    """First time (s) at which a (seconds, nll) trace is at or below ``target``.

    With ``cpu_trace`` (CPU seconds at the same entries) the CPU time of that entry.
    """
    times = [t for t, _ in trace] if cpu_trace is None else cpu_trace
    return next((t for t, (_, v) in zip(times, trace, strict=True) if v <= target), None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--num-inducing", type=int, default=100)
    parser.add_argument("--eval-inducing", default="50,100,200")
    parser.add_argument("--repeats", type=int, default=5, help="evaluations per timing")
    parser.add_argument("--fit-budget", type=float, default=300.0, help="seconds per fit")
    parser.add_argument("--cpu-budget", action="store_true",
                        help="--fit-budget in the process's CPU seconds (else wall seconds)")
    parser.add_argument("--min-rel-delta", type=float, default=1e-7)
    parser.add_argument("--history", type=int, default=None,
                        help="L-BFGS pairs of the fits (default: the library's)")
    parser.add_argument("--coarse-stride", default=None,
                        help="fit_gplvm(coarse_stride=...) for the sparse fits: a stride, or "
                             "comma-separated levels, coarsest first (100,10)")
    parser.add_argument("--inverse-hessian", default="auto",
                        choices=("compact", "auto", "dense", "bfgs"),
                        help="CompactLBFGS(inverse_hessian=...) for the L-BFGS fits ('auto', "
                             "the default: dense on the levels small enough, lbfgs.DENSE_MAX_"
                             "PARAMETERS_PER_PAIR, as fit_gplvm's own coarse levels; every "
                             "full fit here has more parameters, so compact as the library's)")
    parser.add_argument("--coarse-min-rel-delta", type=float, default=None,
                        help="the coarse fit's plateau test (default: --min-rel-delta)")
    parser.add_argument("--batch-size", type=int, default=1000)
    parser.add_argument("--stochastic-steps", type=int, default=3000)
    parser.add_argument("--q-update-every", type=int, default=0,
                        help="StochasticSparseGPLVM's q_update_every (0: q(u) by Adam only)")
    parser.add_argument("--bvh", default=None, help="BVH capture for the skeleton data set")
    parser.add_argument("--datasets", default="puma,skeleton")
    parser.add_argument("--peers", default=None, help="python of a venv with GPy and gpytorch")
    parser.add_argument("--peer-sizes", default="1000,10000")
    parser.add_argument("--peer-budget", type=float, default=300.0)
    parser.add_argument("--gpytorch-steps", type=int, default=3000)
    parser.add_argument("--gpytorch-batch", type=int, default=100)
    parser.add_argument("--gpytorch-latent", choices=("variational", "point"),
                        default="variational",
                        help="q(X) of the tutorial's Bayesian GPLVM, or point latents")
    parser.add_argument("--gpytorch-checkpoints", default="",
                        help="wall times (s) of intermediate GPyTorch nMSEs, comma-separated")
    parser.add_argument("--peer-only", default="gpy,gpytorch",
                        help="which peers to run (comma-separated: gpy, gpy_bayesian, "
                             "gpytorch)")
    parser.add_argument("--cache", default=None,
                        help="folder to keep the generated data (and the peers' problem) in")
    parser.add_argument("--exact-max", type=int, default=2000,
                        help="largest N for the exact model's figures")
    parser.add_argument("--evaluation-only", action="store_true",
                        help="only the evaluation timings and their slopes (no fits)")
    parser.add_argument("--quick", action="store_true", help="N = 1000, 2000 only, short fits")
    parser.add_argument("--output", default=None, help="also write the JSON to this file")
    args = parser.parse_args()
    set_num_threads(1)
    torch.optim.LBFGS([torch.zeros(1, requires_grad=True)])  # torch._dynamo import, once
    sizes = [1000, 2000] if args.quick else [int(n) for n in args.sizes.split(",")]
    eval_inducing = [int(m) for m in args.eval_inducing.split(",")]
    coarse_stride = (None if args.coarse_stride is None
                     else [int(k) for k in args.coarse_stride.split(",")])
    if coarse_stride is not None and len(coarse_stride) == 1:
        coarse_stride = coarse_stride[0]
    peer_sizes = {int(n) for n in args.peer_sizes.split(",")}
    bvh = Path(args.bvh) if args.bvh else mocap_file("cmu_14_03_excerpt.bvh")
    result: dict = {
        "benchmark": "bench_sparse",
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "machine": platform.processor() or platform.machine(),
        "load_average_start": os.getloadavg(),
        "num_inducing": args.num_inducing,
        "datasets": {},
    }
    for name in args.datasets.split(","):
        if name == "skeleton" and not bvh.is_file():
            result["datasets"][name] = {"skipped": f"no BVH capture at {bvh} (--bvh)"}
            continue
        cache = Path(args.cache) / f"{name}_{max(sizes)}.pt" if args.cache else None
        if cache is not None and cache.is_file():
            data = torch.load(cache)
        else:
            data = (puma_movements(max(sizes)) if name == "puma"
                    else skeleton_movements(bvh, max(sizes)))
            if cache is not None:
                save_torch(data, cache)
        scale_data = name == "skeleton"
        entry: dict = {"data_dim": data.shape[1], "sizes": {}}
        for N in sizes:
            Y = data[:N]
            figures: dict = {"evaluation_s": {}}
            for M in eval_inducing:
                model = SparseGPLVM(Y, 2, num_inducing=M, scale_data=scale_data)
                figures["evaluation_s"][str(M)] = evaluation_seconds(model, args.repeats)
            progress(data=name, N=N, evaluation_s=figures["evaluation_s"])
            if args.evaluation_only:
                entry["sizes"][str(N)] = figures
                continue
            if N <= args.exact_max:
                exact = GPLVM(Y, 2, scale_data=scale_data)
                figures["exact"] = {"evaluation_s": evaluation_seconds(exact, args.repeats)}
                figures["exact"]["fit"] = traced_fit(exact, args.fit_budget, args.min_rel_delta,
                                                  args.history)
                progress(data=name, N=N, exact={k: v for k, v in figures["exact"]["fit"].items()
                                                if k not in ("trace", "cpu_trace")})
            if N <= 10_000 or args.quick:
                model = SparseGPLVM(Y, 2, num_inducing=args.num_inducing, scale_data=scale_data)
                start_model = SparseGPLVM(Y, 2, num_inducing=args.num_inducing,
                                          scale_data=scale_data)
                figures["fit"] = traced_fit(model, args.fit_budget, args.min_rel_delta,
                                            args.history, coarse_stride,
                                            args.coarse_min_rel_delta, args.cpu_budget,
                                            args.inverse_hessian)
                progress(data=name, N=N, fit={k: v for k, v in figures["fit"].items()
                                              if k not in ("trace", "cpu_trace")})
                if args.peers and N in peer_sizes:
                    peer_args = ["--gpytorch-steps", str(args.gpytorch_steps),
                                 "--gpytorch-batch", str(args.gpytorch_batch),
                                 "--gpytorch-latent", args.gpytorch_latent,
                                 "--checkpoints", args.gpytorch_checkpoints,
                                 "--only", args.peer_only,
                                 *(["--cpu-budget"] if args.cpu_budget else [])]
                    keep = (Path(args.cache) / f"{name}_{N}_problem.pt" if args.cache
                            else None)
                    peers = run_peers(args.peers, Y, start_model, args.peer_budget, peer_args,
                                      keep)
                    gpy = peers.get("gpy_sparse_gplvm", {})
                    if "trace" in gpy:
                        target = max(figures["fit"]["final_nll"], gpy["final_nll"])
                        ours = time_to_reach(figures["fit"]["trace"], target)
                        theirs = time_to_reach(gpy["trace"], target)
                        ours_cpu = time_to_reach(figures["fit"]["trace"], target,
                                                 figures["fit"]["cpu_trace"])
                        theirs_cpu = time_to_reach(gpy["trace"], target, gpy["cpu_trace"])
                        peers["same_bound"] = {
                            "target_nll": target, "ours_s": ours, "gpy_s": theirs,
                            "speedup": None if not (ours and theirs) else theirs / ours,
                            "ours_cpu_s": ours_cpu, "gpy_cpu_s": theirs_cpu,
                            "cpu_speedup": (None if not (ours_cpu and theirs_cpu)
                                            else theirs_cpu / ours_cpu),
                        }
                    figures["peers"] = peers
                    progress(data=name, N=N, peers={k: {kk: vv for kk, vv in v.items()
                                                        if kk not in ("trace", "cpu_trace")}
                                                    if isinstance(v, dict) else v
                                                    for k, v in peers.items()})
            if N >= 100_000 and not args.quick:
                figures["stochastic"] = stochastic_fit(Y, scale_data, args.num_inducing,
                                                       args.batch_size, args.stochastic_steps,
                                                       args.q_update_every)
                progress(data=name, N=N, stochastic=figures["stochastic"])
            entry["sizes"][str(N)] = figures
        entry["evaluation_slope"] = {
            str(M): log_log_slope(sizes, [entry["sizes"][str(N)]["evaluation_s"][str(M)]
                                          for N in sizes])
            for M in eval_inducing
        }
        result["datasets"][name] = entry
    result["load_average_end"] = os.getloadavg()
    print(json.dumps(result, indent=1))
    if args.output:
        write_json(args.output, result, indent=1)


if __name__ == "__main__":
    main()
