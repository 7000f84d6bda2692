"""Benchmark the punch experiment on the CMU excerpt: one GPLVM fit per variant, and the whole
``run_punch`` (every variant, the pipeline runs and the held-out check).

Runs on the shipped excerpt (or its copy in ``$MOTIONLATENT_MOCAP_DIR``) and prints one JSON
object with median wall times over ``--runs`` runs, at ``--threads`` torch threads (1 by
default, as in the app: see ``motionlatent.threads``).

    python scripts/benchmarks/bench_punch.py --runs 3
"""

from __future__ import annotations

import argparse
import json
import logging
import warnings

import torch

from _timing import median_seconds

from motionlatent.data import load_punches
from motionlatent.experiments import VARIANTS, mocap_file, run_punch
from motionlatent.threads import set_num_threads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    logging.disable(logging.INFO)
    warnings.filterwarnings("ignore", category=UserWarning)
    set_num_threads(args.threads)
    punches = load_punches(mocap_file("cmu_14_03_excerpt.bvh"))
    result: dict[str, object] = {
        "runs": args.runs, "threads": torch.get_num_threads(),
        "frames": sum(len(Y) for Y in punches.Y_list), "dim": punches.dim,
    }
    for variant in VARIANTS:  # "aligned" includes its staged fit
        result[f"{variant}_s"] = median_seconds(
            lambda v=variant: run_punch(punches, variants=(v,), main=v, held_out_check=False),
            args.runs)[0]
    result["run_punch_s"] = median_seconds(lambda: run_punch(punches), args.runs)[0]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
