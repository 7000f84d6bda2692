"""Wall time of the README's Python API snippet with the library's thread choice and with a
forced thread count, and of ``motionlatent --help``; prints one JSON object.

Usage: ``python scripts/benchmarks/bench_api.py [--repeats 2] [--threads 2]``
or ``python scripts/benchmarks/bench_api.py --thread-scan 512,1024,2048,4096 [--repeats 3]``

Each variant runs in a fresh interpreter (so thread pools and imports start cold, as for a
user), alternating variants across repeats so that machine load drifts affect both alike;
medians are reported. ``auto`` is the default (``num_threads="auto"``); ``forced`` sets
``num_threads=<--threads>`` on ``run_pipeline`` (and so on the fits inside it).

``--thread-scan``: the measurement behind ``motionlatent.threads.SERIAL_BELOW``: the time of
one GPLVM evaluation (``nll_and_gradient``: the Cholesky, the solves and the closed-form
gradient, the unit a fit repeats ~20 times per L-BFGS step) at each ``N`` (``D = 6``, a
PUMA's joints) with 1 and with ``--threads`` threads, in one process, the thread counts
alternating in every repeat; medians, and ``speedup`` = time at 1 thread / time at
``--threads``. The machine's load average is recorded with it: the threshold is about
shared machines as much as about idle ones.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

SNIPPET = """
from functools import partial
import motionlatent as ml
robot = ml.Robot.load("puma560")
reaches = ml.parallel_reaches(centre=(0.62, 0.0, -0.05), plane_axes=((0, 1, 0), (0, 0, 1)))
result = ml.run_pipeline(robot, reaches, fit_model=partial(ml.fit_latent_space, latent_dim=2,
                                                           num_threads=THREADS),
                         representative=0, held_out=2,
                         ik_options={"orientation": robot.default_rotation},
                         num_threads=THREADS)
print(result.metrics()["modulated"]["task"]["mean"])
"""


def _time(args: list[str], env: dict[str, str]) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, proc.stdout.strip().splitlines()[-1] if proc.stdout else ""


def thread_scan(sizes: list[int], threads: int, repeats: int) -> dict[str, object]:
    """Median seconds per GPLVM evaluation at each size with 1 and ``threads`` threads."""
    import torch

    from motionlatent import threads as thread_control
    from motionlatent.gplvm import GPLVM

    scan: dict[str, object] = {}
    for size in sizes:
        generator = torch.Generator().manual_seed(size)
        t = torch.linspace(0, 6, size, dtype=torch.float64)[:, None]
        Y = torch.cat([torch.sin(t * k) for k in range(1, 7)], 1)
        Y = Y + 0.05 * torch.randn(size, 6, generator=generator, dtype=torch.float64)
        model = GPLVM(Y, 2)
        times: dict[int, list[float]] = {1: [], threads: []}
        for _ in range(repeats):
            for count in times:
                with thread_control.num_threads(count):
                    model.nll_and_gradient()  # warm the pools at this count
                    start = time.perf_counter()
                    model.nll_and_gradient()
                    times[count].append(time.perf_counter() - start)
        one, many = statistics.median(times[1]), statistics.median(times[threads])
        scan[str(size)] = {"1": one, str(threads): many, "speedup": one / many}
        print(f"N = {size}: {one * 1e3:.1f} ms at 1 thread, {many * 1e3:.1f} ms at {threads} "
              f"(speedup {one / many:.2f})", file=sys.stderr)
    return scan


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--thread-scan", type=str, default=None,
                        help="comma-separated sizes N: time one GPLVM evaluation per N at 1 "
                             "and --threads threads instead of the API snippet")
    args = parser.parse_args()
    if args.thread_scan:
        sizes = [int(size) for size in args.thread_scan.split(",")]
        load_before = os.getloadavg()
        scan = thread_scan(sizes, args.threads, args.repeats)
        sys.stdout.write(json.dumps({
            "seconds_per_evaluation": scan, "threads": args.threads,
            "repeats": args.repeats, "cpus": os.cpu_count(),
            "load_average_before_after": [load_before, os.getloadavg()],
        }, indent=2) + "\n")
        return 0
    env = {**os.environ, "MPLBACKEND": "Agg"}
    variants = {"auto": '"auto"', "forced": str(args.threads)}
    times: dict[str, list[float]] = {name: [] for name in variants}
    results: dict[str, str] = {}
    help_times = []
    for _ in range(args.repeats):
        for name, threads in variants.items():
            seconds, out = _time([sys.executable, "-c", SNIPPET.replace("THREADS", threads)],
                                 env)
            times[name].append(seconds)
            results[name] = out
        help_times.append(_time([sys.executable, "-m", "motionlatent", "--help"], env)[0])
    sys.stdout.write(json.dumps({
        "api_snippet_s": {name: statistics.median(t) for name, t in times.items()},
        "forced_threads": args.threads,
        "modulated_task_1e-3": results,
        "help_s": statistics.median(help_times),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
    }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
