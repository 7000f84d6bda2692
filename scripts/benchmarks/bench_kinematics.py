"""Benchmark: batched FK and IK of the shipped robots; prints one JSON object.

Cases (targets drawn from a fixed seed, all float64, CPU unless --device says otherwise):

- ``fk_puma``: FK of 100,000 PUMA configurations uniform within the joint limits.
- ``ik_puma_pose``: IK of 10,000 PUMA poses, FK of random configurations within the limits on
  the default branch (right-handed, elbow up, wrist not flipped) at least 0.02 (sin of about
  1 deg) from its singularities; default branch enforced.
- ``ik_puma_position_default_rotation``: 10,000 positions uniform in the robot's
  ``workspace_box`` with the default end-effector rotation (the paper's PUMA task).
- ``ik_planar_W=I`` / ``ik_planar_W=4,1,1``: 10,000 planar-arm targets uniform in the 1.5 m x
  1.5 m task-grid square, redundancy resolved towards q* with W = I or diag(4, 1, 1).

Each case reports the median wall time of ``--runs`` timed runs after one untimed warm-up
(which also builds the PUMA seed tables; its time is reported as ``first_call_s``), the
converged fraction, the fraction on the requested branch and the largest residuals.

OpenMP threads that busy-wait collapse when the cores are shared (on a loaded 2-core machine
FK took 3.6 s with 2 spinning threads, 0.7 s with passive ones), so the script sets
``OMP_WAIT_POLICY=PASSIVE`` unless the environment already chooses a policy.

Usage: python scripts/benchmarks/bench_kinematics.py [--runs 5] [--threads 2] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch starts its thread pool

import torch  # noqa: E402

from motionlatent.kinematics import Robot  # noqa: E402
from motionlatent.threads import set_num_threads  # noqa: E402

F64 = torch.float64


def _timed(fn, runs: int) -> tuple[object, float, list[float]]:
    start = time.perf_counter()
    out = fn()
    first = time.perf_counter() - start
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return out, first, times


def _uniform(robot: Robot, num: int, generator: torch.Generator, device: str) -> torch.Tensor:
    lower, upper = robot.joint_limits.unbind(-1)
    return (lower + torch.rand(num, robot.dof, generator=generator, dtype=F64)
            * (upper - lower)).to(device)


def _ik_case(robot: Robot, targets: torch.Tensor, runs: int, **kwargs) -> dict:
    result, first, times = _timed(lambda: robot.ik(targets, **kwargs), runs)
    out = {"num_targets": len(targets), "median_s": statistics.median(times),
           "runs_s": times, "first_call_s": first,
           "converged_fraction": result.converged.double().mean().item(),
           "on_branch_fraction": None if result.on_branch is None
           else result.on_branch.double().mean().item(),
           "max_residual_m": result.residual.max().item()}
    if result.orientation_residual is not None:
        out["max_orientation_residual_rad"] = result.orientation_residual.max().item()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--num-fk", type=int, default=100_000)
    parser.add_argument("--num-ik", type=int, default=10_000)
    args = parser.parse_args()
    set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    puma, planar = Robot.load("puma560"), Robot.load("planar3")

    report = {"benchmark": "kinematics", "torch": torch.__version__, "device": args.device,
              "threads": args.threads, "omp_wait_policy": os.environ["OMP_WAIT_POLICY"],
              "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
              "load_average_before": os.getloadavg(), "runs": args.runs, "cases": {}}
    cases = report["cases"]

    q = _uniform(puma, args.num_fk, generator, args.device)
    _, first, times = _timed(lambda: puma.fk(q), args.runs)
    cases["fk_puma"] = {"num_configurations": args.num_fk, "median_s": statistics.median(times),
                        "runs_s": times, "first_call_s": first}

    q = _uniform(puma, 40 * args.num_ik, generator, args.device)
    q = q[puma.branch.contains(puma.jacobian(q), margin=0.02)][:args.num_ik]
    cases["ik_puma_pose"] = _ik_case(puma, puma.fk_pose(q), args.runs)

    box = puma.metadata["workspace_box"]
    low, high = (torch.tensor(box[key], dtype=F64) for key in ("min", "max"))
    x = (low + torch.rand(args.num_ik, 3, generator=generator, dtype=F64) * (high - low))
    cases["ik_puma_position_default_rotation"] = _ik_case(
        puma, x.to(args.device), args.runs, orientation=puma.default_rotation.to(args.device))

    grid = planar.metadata["task_grid"]
    centre = torch.tensor(grid["centre"], dtype=F64)
    half = (torch.tensor(grid["shape"], dtype=F64) - 1) / 2 * grid["spacing"]
    xy = centre[:2] + (2 * torch.rand(args.num_ik, 2, generator=generator, dtype=F64) - 1) * half
    x = torch.cat([xy, torch.zeros(args.num_ik, 1, dtype=F64)], -1).to(args.device)
    cases["ik_planar_W=I"] = _ik_case(planar, x, args.runs)
    cases["ik_planar_W=4,1,1"] = _ik_case(
        planar, x, args.runs, weights=torch.tensor([4.0, 1.0, 1.0], dtype=F64))
    report["load_average_after"] = os.getloadavg()
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
