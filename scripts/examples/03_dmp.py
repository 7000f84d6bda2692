"""Discrete and periodic DMPs: fit, modulate, perturb.

Steps 3-5 of the method on toy 2-D trajectories (standing in for latent trajectories):

1. A discrete DMP is fitted to one minimum-jerk reach and modulated to new starts and
   goals; in the default scaled mode (``s = g - z0``) the modulated reach is the fitted
   one stretched onto the new start and goal. A push halfway through is absorbed by the
   attractor.
2. A periodic DMP is fitted to the paper's figure-8 at amplitude 0.3 (frequency estimated
   from the data) and modulated to amplitude 0.1 and a new baseline; the modulation
   parameters of a target oscillation come from ``estimate_modulation``.

Run: ``python scripts/examples/03_dmp.py [--out dmp.png]`` (a few seconds on a CPU).
"""

from __future__ import annotations

import argparse
import math

import torch

from motionlatent.dmp import DiscreteDMP, PeriodicDMP


def nmse(prediction: torch.Tensor, data: torch.Tensor) -> float:
    """Squared error over the per-dimension variance of the data, averaged over dims."""
    error = (prediction - data).square().mean(dim=(0, 1))
    return (error / data.var(dim=(0, 1), unbiased=False)).mean().item()


@torch.no_grad()  # inference only: no graphs for the learnt weights
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="save a figure to this path")
    args = parser.parse_args()

    # 1. Discrete: one reach from (0, 0) to (1, 2) in 2 s, 200 samples.
    s = torch.linspace(0.0, 1.0, 200, dtype=torch.float64)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    reach = torch.stack((shape, 2 * shape + 0.3 * torch.sin(math.pi * s) ** 2), dim=-1)[None]
    dt = 2.0 / 199
    dmp = DiscreteDMP().fit(reach, dt=dt)
    z_fit, _ = dmp.rollout()
    print(f"discrete: fitted nMSE {nmse(z_fit, reach):.2e}")

    starts = torch.tensor([[0.0, 0.0], [0.5, -0.5], [-0.5, 0.5]], dtype=torch.float64)
    goals = torch.tensor([[1.0, 2.0], [2.0, 1.0], [0.5, 2.5]], dtype=torch.float64)
    z_mod, _ = dmp.rollout(z0=starts, g=goals)  # one policy broadcast to three
    miss = (z_mod[:, -1] - goals).abs().max()
    print(f"discrete: modulated reaches end {miss:.1e} from their goals")
    z_push, _ = dmp.rollout(perturbation={100: ([0.3, -0.3], 0.0)})
    offset = (z_push - z_fit)[0, -1].abs().max()
    print(f"discrete: 0.3 push at t = 1 s, off by {offset:.1e} at the end")

    # 2. Periodic: the figure-8 x = A sin(pi t), y = A sin(2 pi t), 3 periods.
    t = torch.arange(300, dtype=torch.float64) * 0.02

    def figure8(A: float) -> torch.Tensor:
        return torch.stack((A * torch.sin(math.pi * t), A * torch.sin(2 * math.pi * t)), -1)[None]

    periodic = PeriodicDMP().fit(figure8(0.3), dt=0.02)
    print(f"periodic: estimated period {periodic.period:.6f} s")
    target = figure8(0.1) + torch.tensor([0.2, -0.1], dtype=torch.float64)
    modulation = periodic.estimate_modulation(target)
    z_small, _ = periodic.modulate(**modulation).rollout()
    print(
        f"periodic: A = {modulation['A'].squeeze().tolist()}, z_m = "
        f"{modulation['z_m'].squeeze().tolist()}, nMSE vs target {nmse(z_small, target):.2e}"
    )

    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from motionlatent._io import save_figure

        fig, (left, right) = plt.subplots(1, 2, figsize=(11, 5))
        left.plot(*reach[0].T, "k", lw=4, alpha=0.3, label="demonstration")
        for k, z in enumerate(z_mod):
            left.plot(*z.T, "-", lw=1.2, color="#1b9e77",
                      label="modulated (new goals)" if k == 0 else None)
            left.plot(*z[-1], "s", ms=4, color="#1b9e77")
        left.plot(*reach[0, 0], "o", ms=6, mfc="white", color="black", label="start")
        left.plot(*z_push[0].T, "--", lw=1.6, color="#d95f02", label="pushed at t = 1 s")
        left.set(title="discrete DMP: start/goal modulation", aspect="equal",
                 xlabel="$z_1$ (arbitrary units)", ylabel="$z_2$ (arbitrary units)")
        left.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2,
                    frameon=False)
        right.plot(*figure8(0.3)[0].T, "k", lw=4, alpha=0.3, label="A = 0.3 demonstration")
        right.plot(*target[0].T, "-", lw=3, alpha=0.35, color="#7570b3", label="A = 0.1 target")
        right.plot(*z_small[0].T, "--", lw=1.4, color="#7570b3", label="modulated policy")
        right.set(title="periodic DMP: amplitude/baseline modulation", aspect="equal",
                  xlabel="$z_1$ (arbitrary units)", ylabel="$z_2$ (arbitrary units)")
        right.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2,
                     frameon=False)
        fig.tight_layout()
        save_figure(fig, args.out, dpi=120)
        print(f"saved {args.out}")


if __name__ == "__main__":
    main()
