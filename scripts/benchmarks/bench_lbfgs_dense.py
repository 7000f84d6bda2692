"""Benchmark: ``CompactLBFGS``'s direction forms (``inverse_hessian=``) on the N = 256 fit.

Two parts, one JSON object:

- ``direction``: CPU seconds of one direction (``H g`` after appending a pair) at ``n``
  parameters, the compact form with a full history of ``--history`` pairs against the
  dense forms (``"dense"``: two ``n x n`` matrices, ``"bfgs"``: one); medians of
  ``--direction-repeats`` calls, interleaved, from random pairs (the cost does not depend
  on their values);
- ``fit``: ``bench_gplvm.py``'s fit (``GPLVM(Y, 2)`` from PCA, the default optimizer but
  for ``inverse_hessian``, ``EarlyStopping(1e-9, patience=3)``, 100 trainer steps at most)
  on the 256 x 6 manifolds of the given seeds, every form on every seed, ``--repeats``
  rounds with the forms' order rotated per round: CPU and wall seconds, the CPU inside the
  direction, iterations, evaluations, final NLL and the load average of each run.

One thread. Run from the repository root:
``python scripts/benchmarks/bench_lbfgs_dense.py --output results/....json``.
Never collected by pytest.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import sys
import time

import torch

from bench_gplvm import manifold
from motionlatent._io import write_json
from motionlatent.gplvm import GPLVM
from motionlatent.training import CompactLBFGS, EarlyStopping, GPLVMLitModule, Trainer
from motionlatent.training.gplvm_module import default_optimizer
from motionlatent.threads import set_num_threads

FORMS = ("compact", "dense", "bfgs")


class _DirectionClock:
    """Adds up the CPU seconds spent in ``CompactLBFGS``'s two product methods."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._originals = {}

    def __enter__(self) -> _DirectionClock:
        for name in ("_inverse_hessian_times", "_dense_inverse_hessian_times"):
            original = getattr(CompactLBFGS, name)
            self._originals[name] = original

            def timed(*args, _original=original, **kwargs):
                start = time.process_time()
                try:
                    return _original(*args, **kwargs)
                finally:
                    self.seconds += time.process_time() - start

            setattr(CompactLBFGS, name, staticmethod(timed))
        return self

    def __exit__(self, *exc) -> None:
        for name, original in self._originals.items():
            setattr(CompactLBFGS, name, staticmethod(original))


def direction_seconds(n: int, history: int, repeats: int) -> dict:
    """Median CPU seconds per direction at ``n`` parameters, per form (full history)."""
    g = torch.Generator().manual_seed(0)
    states: dict = {form: {} for form in FORMS}

    def pair() -> tuple[torch.Tensor, torch.Tensor, float]:
        s = torch.randn(n, generator=g, dtype=torch.float64)
        y = s + 0.1 * torch.randn(n, generator=g, dtype=torch.float64)
        return s, y, float(s.dot(y))

    def one(form: str) -> None:
        s, y, sy = pair()
        grad = torch.randn(n, generator=g, dtype=torch.float64)
        if form == "compact":
            CompactLBFGS._inverse_hessian_times(states[form], grad, 0.9, history, (s, y))
        else:
            CompactLBFGS._dense_inverse_hessian_times(states[form], grad, 0.9, form,
                                                      (s, y, sy))

    for _ in range(history + 1):  # fill the compact history (and warm the dense forms)
        for form in FORMS:
            one(form)
    times: dict = {form: [] for form in FORMS}
    for _ in range(repeats):
        for form in FORMS:
            start = time.process_time()
            one(form)
            times[form].append(time.process_time() - start)
    return {f"{form}_s": statistics.median(v) for form, v in times.items()}


def fit_once(Y: torch.Tensor, form: str, max_steps: int) -> dict:
    """One ``bench_gplvm`` fit with the given direction form; its figures."""
    model = GPLVM(Y, 2)
    stopping = EarlyStopping(min_rel_delta=1e-9, patience=3)
    optimizer = functools.partial(default_optimizer, inverse_hessian=form)
    trainer = Trainer(max_steps=max_steps, callbacks=[stopping], enable_progress_bar=False)
    module = GPLVMLitModule(model, optimizer=optimizer)
    load = os.getloadavg()[0]
    with _DirectionClock() as clock:
        cpu, wall = time.process_time(), time.perf_counter()
        trainer.fit(module)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    optimizer = trainer.optimizers[0]
    state = optimizer.state[optimizer.param_groups[0]["params"][0]]
    with torch.no_grad():
        final_nll = float(model.nll())
    return {"form": state["inverse_hessian"], "cpu_s": cpu, "wall_s": wall,
            "direction_cpu_s": clock.seconds, "iterations": state["n_iter"],
            "evaluations": trainer.num_evaluations, "final_nll": final_nll,
            "converged": stopping.stopped_step is not None,
            "load_average": [load, os.getloadavg()[0]]}


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=3, help="rounds of seeds x forms")
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--history", type=int, default=600)
    parser.add_argument("--sizes", type=int, nargs="*", default=[300, 515, 600, 900, 1200],
                        help="parameter counts n of the direction timing")
    parser.add_argument("--direction-repeats", type=int, default=40)
    parser.add_argument("--no-fit", action="store_true", help="only the direction timing")
    parser.add_argument("--output", default=None, help="also write the JSON to this file")
    args = parser.parse_args()
    set_num_threads(1)
    torch.optim.LBFGS([torch.zeros(1, requires_grad=True)])  # torch._dynamo import, once
    result: dict = {"benchmark": "bench_lbfgs_dense", "torch": torch.__version__,
                    "threads": torch.get_num_threads(), "history": args.history,
                    "direction": {}, "fit": []}
    for n in args.sizes:
        result["direction"][str(n)] = {**direction_seconds(n, args.history,
                                                            args.direction_repeats),
                                       "load_average": os.getloadavg()[0]}
        print(json.dumps({"direction": {n: result["direction"][str(n)]}}), file=sys.stderr,
              flush=True)
    if not args.no_fit:
        data = {seed: manifold(256, 6, seed) for seed in args.seeds}
        for round_ in range(args.repeats):
            order = FORMS[round_ % 3:] + FORMS[:round_ % 3]
            for seed in args.seeds:
                for form in order:
                    run = {"seed": seed, "round": round_,
                           **fit_once(data[seed], form, args.max_steps)}
                    result["fit"].append(run)
                    print(json.dumps(run), file=sys.stderr, flush=True)
        summary: dict = {}
        for seed in args.seeds:
            for form in FORMS:
                runs = [r for r in result["fit"] if r["seed"] == seed and r["form"] == form]
                summary[f"{seed}/{form}"] = {
                    key: statistics.median(r[key] for r in runs)
                    for key in ("cpu_s", "wall_s", "direction_cpu_s", "iterations",
                                "evaluations", "final_nll")
                }
        for form in FORMS:
            runs = [r for r in result["fit"] if r["form"] == form]
            summary[form] = {"median_cpu_s": statistics.median(r["cpu_s"] for r in runs),
                             "median_wall_s": statistics.median(r["wall_s"] for r in runs)}
        result["summary"] = summary
    print(json.dumps(result, indent=1))
    if args.output:
        write_json(args.output, result, indent=1)


if __name__ == "__main__":
    main()
