"""01 · Robots, forward kinematics and the paper's inverse kinematics
===================================================================

Step 1 of the method turns task-space demonstrations into joint space; step 7 maps joint
trajectories back. This example loads the two shipped robots and runs both directions:

1. the planar 3-link arm on the paper's 16 x 16 task grid (0.1 m apart), with redundancy
   resolved towards the default pose q* with W = I and with the weighted W = diag(4, 1, 1);
2. the PUMA 560 on its 16 x 16 grid (0.027 m apart, plane z = 0) with the end-effector
   rotation fixed to the default one, on the right-handed, elbow-up, non-flipped branch;
3. a PUMA figure-8 (x = A sin(pi t), y = A sin(2 pi t), A = 0.3 m) in the vertical plane
   x = 0.62 m, solved in trajectory mode (each point warm-started from the previous one).

It prints the residuals and, with ``--out FILE.png``, draws the planar arm's IK solutions and
the PUMA's joint trajectories. Runs in a few seconds on a CPU.
"""

from __future__ import annotations

import argparse
import math

import torch

from motionlatent.kinematics import Robot


def task_grid(robot: Robot) -> torch.Tensor:
    """(nx * ny, 3) grid points from the robot's ``task_grid`` metadata (plane xy)."""
    meta = robot.metadata["task_grid"]
    nx, ny = meta["shape"]
    ax = (torch.arange(nx, dtype=torch.float64) - (nx - 1) / 2) * meta["spacing"]
    ay = (torch.arange(ny, dtype=torch.float64) - (ny - 1) / 2) * meta["spacing"]
    gx, gy = torch.meshgrid(ax, ay, indexing="ij")
    offsets = torch.stack([gx, gy, torch.zeros_like(gx)], dim=-1).reshape(-1, 3)
    return torch.tensor(meta["centre"], dtype=torch.float64) + offsets


def main() -> None:
    parser = argparse.ArgumentParser(description="FK/IK of the shipped robots")
    parser.add_argument("--out", help="save a figure to this PNG file")
    args = parser.parse_args()

    planar = Robot.load("planar3")
    grid = task_grid(planar)
    standard = planar.ik(grid)
    weighted = planar.ik(grid, weights=torch.tensor([4.0, 1.0, 1.0], dtype=torch.float64))
    for label, result in (("W = I", standard), ("W = diag(4,1,1)", weighted)):
        print(f"planar3 {label}: {int(result.converged.sum())}/{len(grid)} converged, "
              f"max residual {result.residual.max():.2e} m, "
              f"FK check {(planar.fk(result.q) - grid).norm(dim=-1).max():.2e} m")

    puma = Robot.load("puma560")
    grid_puma = task_grid(puma)
    result = puma.ik(grid_puma, orientation=puma.default_rotation)
    print(f"puma560 grid: {int(result.converged.sum())}/{len(grid_puma)} converged, "
          f"{int(result.on_branch.sum())} on branch, max residual "
          f"{result.residual.max():.2e} m / {result.orientation_residual.max():.2e} rad")

    t = torch.linspace(0.0, 2.0, 201, dtype=torch.float64)
    amplitude = 0.3
    centre = torch.tensor([0.62, 0.0, -0.05], dtype=torch.float64)
    figure8 = centre + torch.stack([torch.zeros_like(t), amplitude * torch.sin(math.pi * t),
                                    amplitude * torch.sin(2 * math.pi * t)], dim=-1)
    path = puma.ik(figure8, orientation=puma.default_rotation, trajectory=True)
    print(f"puma560 figure-8: {int(path.converged.sum())}/{len(t)} converged, largest joint "
          f"step {path.q.diff(dim=0).abs().max():.3f} rad")

    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from motionlatent._io import save_figure

        fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
        for q in standard.q[::9]:
            angles = torch.cumsum(q, 0)
            lengths = torch.tensor([1.2, 1.0, 0.8], dtype=torch.float64)
            xs = torch.cat([torch.zeros(1, dtype=torch.float64),
                            torch.cumsum(lengths * angles.cos(), 0)])
            ys = torch.cat([torch.zeros(1, dtype=torch.float64),
                            torch.cumsum(lengths * angles.sin(), 0)])
            left.plot(xs, ys, color="0.6", lw=0.8)
        left.plot([], [], color="0.6", lw=0.8, label="arm at every 9th IK solution")
        left.plot(grid[:, 0], grid[:, 1], ".", ms=3, color="#d95f02", label="task grid")
        left.set(aspect="equal", title="planar3: IK of the task grid (W = I)", xlabel="x (m)",
                 ylabel="y (m)")
        left.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        styles = ("-", "--", "-.", ":", "-", "--")
        for j, name in enumerate(puma.joint_names):
            right.plot(t, path.q[:, j], styles[j], lw=1.4 if j < 4 else 2.4, label=name)
        right.set(title="puma560: figure-8 joint trajectories", xlabel="time t (s)",
                  ylabel="joint angle (rad)")
        right.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        save_figure(fig, args.out, dpi=120)
        print(f"saved {args.out}")


if __name__ == "__main__":
    main()
