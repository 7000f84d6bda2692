"""Benchmark the motion-capture path: BVH parsing, skeleton FK of a whole take, punch loading.

Runs on the shipped CMU excerpt and, when ``$MOTIONLATENT_MOCAP_DIR`` holds it, the Bandai
take, and prints one JSON object with the median wall time of ``--runs`` runs per step.

    python scripts/benchmarks/bench_mocap.py --runs 5
"""

from __future__ import annotations

import argparse
import json
import logging

import torch

from _timing import median_seconds

from motionlatent.data import Skeleton, load_punches, mocap_file, read_bvh
from motionlatent.threads import set_num_threads

CAPTURES = {"cmu": "cmu_14_03_excerpt.bvh", "bandai": "dataset-1_punch_normal_002.bvh"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    logging.disable(logging.INFO)
    set_num_threads(2)
    result: dict[str, object] = {"runs": args.runs, "threads": torch.get_num_threads()}
    for key, name in CAPTURES.items():
        try:
            path = mocap_file(name)
        except FileNotFoundError as err:
            result[key] = f"skipped: {err}"
            continue
        bvh = read_bvh(path)
        skeleton = Skeleton(bvh)
        q = skeleton.bvh_to_q(bvh)
        skeleton.joint_positions(q[:1])  # builds the float64 chain once
        result[key] = {
            "frames": bvh.num_frames,
            "channels": bvh.num_channels,
            "dof": skeleton.dof,
            "parse_s": median_seconds(lambda: read_bvh(path), args.runs)[0],
            "fk_all_frames_s": median_seconds(lambda: skeleton.joint_positions(q), args.runs)[0],
            "load_punches_s": median_seconds(lambda: load_punches(bvh), args.runs)[0],
        }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
