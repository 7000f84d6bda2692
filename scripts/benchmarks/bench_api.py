"""Wall time of the README's Python API snippet with the library's thread choice and with a
forced thread count, and of ``motionlatent --help``; prints one JSON object.

Usage: ``python scripts/benchmarks/bench_api.py [--repeats 2] [--threads 2]``

Each variant runs in a fresh interpreter (so thread pools and imports start cold, as for a
user), alternating variants across repeats so that machine load drifts affect both alike;
medians are reported. ``auto`` is the default (``num_threads="auto"``); ``forced`` sets
``num_threads=<--threads>`` on ``run_pipeline`` (and so on the fits inside it).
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
                         policy=ml.DiscreteDMP(), representative=0, held_out=2,
                         ik_options={"orientation": robot.default_rotation},
                         num_threads=THREADS)
print(result.metrics()["modulated"]["task"]["mean"])
"""


def _time(args: list[str], env: dict[str, str]) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, proc.stdout.strip().splitlines()[-1] if proc.stdout else ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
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
