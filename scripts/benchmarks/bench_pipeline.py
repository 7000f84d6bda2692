"""End-to-end time of the paper's simulated experiments through the app (IK -> GPLVM ->
DMP -> modulate -> decode -> FK -> metrics), plots off.

Usage: ``python scripts/benchmarks/bench_pipeline.py [--repeats 3]``. Prints one JSON object:
per experiment the median wall time (s) over ``--repeats`` runs and its modulated task nMSE
(1e-3). For scale: GPy + movement_primitives + pydmps + roboticstoolbox glued together took
96 s for the parallel-reach experiment on these machines.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import torch
from hydra import compose, initialize_config_dir

import motionlatent.cli  # noqa: F401  (registers the app schema)
from motionlatent._paths import conf_dir
from motionlatent.cli.app import run

EXPERIMENTS = ("puma_parallel", "puma_star", "puma_figure8", "grid_puma")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS))
    args = parser.parse_args()
    report = {"threads": 1, "device": "cpu"}
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for experiment in args.experiments:
            cfg = compose("config", overrides=[f"experiment={experiment}", "plots=false"])
            times, metrics = [], {}
            for _ in range(args.repeats):
                with tempfile.TemporaryDirectory() as out:
                    start = time.perf_counter()
                    metrics, _ = run(cfg, out, experiment)
                    times.append(time.perf_counter() - start)
            report[experiment] = {
                "median_s": statistics.median(times),
                "runs_s": times,
                "modulated_task_nmse_1e-3": metrics.get("modulated", {}).get("task", {})
                .get("mean"),
            }
    report["torch_threads"] = torch.get_num_threads()
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
