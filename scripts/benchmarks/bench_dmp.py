"""Benchmark: batched DMP fit and rollout (issue 4). Prints one JSON object.

Per form (``discrete``, ``periodic``): fit ``--batch`` two-dimensional demonstrations of
``--demo-steps`` samples in one call, roll out ``--batch`` policies for ``--steps`` samples,
median seconds of ``--repeats`` runs each, trajectory-steps per second of the rollout and
the reproduction nMSE of the fitted rollouts against their demonstrations (METHOD.md's
normaliser: per-dimension variance of the whole data set, averaged over dims; plus the
worst single trajectory under its own variance).

Demonstrations: discrete = minimum-jerk reaches between random starts and goals with a
random via-point bump per trajectory and dim (so every policy has its own shape);
periodic = the paper's figure-8 (period 2) with random amplitudes, baselines, phases and
a random third harmonic, one frequency for the batch. The periodic fit estimates the
frequency (``fit_s``); ``fit_given_period_s`` passes it instead.

Usage: ``python scripts/benchmarks/bench_dmp.py [--batch 10000] [--device cuda]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform

import torch

from _timing import median_seconds

from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.threads import set_num_threads


def _nmse(prediction: torch.Tensor, data: torch.Tensor) -> tuple[float, float]:
    prediction, data = prediction.double(), data.double()
    error = (prediction - data).square()
    dataset = (error.mean(dim=(0, 1)) / data.var(dim=(0, 1), unbiased=False)).mean().item()
    per_trajectory = (error.mean(dim=1) / data.var(dim=1, unbiased=False)).mean(dim=-1)
    return dataset, per_trajectory.max().item()


def discrete_demos(batch: int, num_samples: int, generator: torch.Generator) -> torch.Tensor:
    """``(batch, num_samples, 2)`` min-jerk reaches with a random via-point bump."""
    s = torch.linspace(0.0, 1.0, num_samples, dtype=torch.float64)[None, :, None]
    z0 = torch.randn(batch, 1, 2, generator=generator, dtype=torch.float64)
    g = z0 + torch.randn(batch, 1, 2, generator=generator, dtype=torch.float64)
    bump = 0.5 * torch.randn(batch, 1, 2, generator=generator, dtype=torch.float64)
    return z0 + (g - z0) * (10 * s**3 - 15 * s**4 + 6 * s**5) + bump * (s * (1 - s)) ** 2 * 16


def periodic_demos(batch: int, num_samples: int, dt: float, generator: torch.Generator):
    """``(batch, num_samples, 2)`` figure-8s, period 2, random amplitude/baseline/phase."""
    t = torch.arange(num_samples, dtype=torch.float64)[None, :] * dt
    amplitude = 0.1 + torch.rand(batch, 1, generator=generator, dtype=torch.float64)
    phase = 2 * math.pi * torch.rand(batch, 1, generator=generator, dtype=torch.float64)
    third = 0.2 * torch.randn(batch, 1, generator=generator, dtype=torch.float64)
    x = amplitude * (torch.sin(math.pi * t + phase) + third * torch.sin(3 * math.pi * t))
    y = amplitude * torch.sin(2 * (math.pi * t + phase))
    baseline = torch.randn(batch, 1, 2, generator=generator, dtype=torch.float64)
    return baseline + torch.stack((x, y), dim=-1)


def bench_form(make_policy, Y, dt, steps, repeats, fit_kwargs, extra_fit=None):
    fit_s, policy = median_seconds(lambda: make_policy().fit(Y, dt=dt, **fit_kwargs), repeats)
    with torch.no_grad():
        rollout_s, _ = median_seconds(lambda: policy.rollout(num_steps=steps), repeats)
        z, _ = policy.rollout()
    dataset, worst = _nmse(z, Y)
    entry = {
        "fit_s": fit_s,
        "rollout_s": rollout_s,
        "traj_steps_per_s": Y.shape[0] * steps / rollout_s,
        "reproduction_nmse": dataset,
        "reproduction_nmse_worst_trajectory": worst,
    }
    if extra_fit is not None:
        entry[extra_fit[0]], _ = median_seconds(
            lambda: make_policy().fit(Y, dt=dt, **extra_fit[1]), repeats
        )
    return entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--demo-steps", type=int, default=200)
    parser.add_argument("--steps", type=int, default=1_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--dtypes", default="float64,float32")
    args = parser.parse_args()
    set_num_threads(args.threads)
    device = torch.device(args.device)
    generator = torch.Generator().manual_seed(0)
    demos = {
        "discrete": (
            discrete_demos(args.batch, args.demo_steps, generator),
            2.0 / (args.demo_steps - 1),
        ),
        "periodic": (periodic_demos(args.batch, args.demo_steps, 0.02, generator), 0.02),
    }
    report = {
        "benchmark": "bench_dmp",
        "batch": args.batch,
        "dims": 2,
        "demo_steps": args.demo_steps,
        "rollout_steps": args.steps,
        "repeats": args.repeats,
        "statistic": "median",
        "integrator": "central",
        "device": str(device)
        + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else ""),
        "threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "load_average_1min_at_start": os.getloadavg()[0],
        "torch": torch.__version__,
    }
    for name, (Y, dt) in demos.items():
        entries = {}
        for dtype_name in args.dtypes.split(","):
            Yd = Y.to(device=device, dtype=getattr(torch, dtype_name))
            if name == "discrete":
                entries[dtype_name] = bench_form(DiscreteDMP, Yd, dt, args.steps, args.repeats, {})
            else:
                entries[dtype_name] = bench_form(
                    PeriodicDMP,
                    Yd,
                    dt,
                    args.steps,
                    args.repeats,
                    {},
                    extra_fit=("fit_given_period_s", {"period": 2.0}),
                )
        first, *others = args.dtypes.split(",")
        report[name] = {"dtype": first, **entries[first], **{k: entries[k] for k in others}}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
