"""Regenerate the README's figures (``docs/figures/``): the paper's Figs. 2-5, a loss curve
and two run animations.

    python scripts/make_figures.py --out docs/figures [--format png|pdf|svg] [--skip-punch]

Runs the presets once (seed 0) through the app's ``run`` into a temporary folder, then
writes: ``fig2_latent_grids`` (planar, weighted planar and PUMA grids, each above its
latent grid), ``fig3_parallel``, ``fig4_star``, ``fig4_figure8``, ``fig5_punch`` (with
``fig5_hand_paths`` and ``fig5_latent_topology``), ``loss_curve`` (the parallel reaches'
GPLVM fit), and ``parallel.gif`` / ``punch.gif``. The punch needs the captures
(``$MOTIONLATENT_MOCAP_DIR``); ``--skip-punch`` leaves it out.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

import motionlatent.cli  # noqa: F401  (registers the app schema)
from motionlatent._io import write_bytes
from motionlatent._paths import conf_dir
from motionlatent.animation import animate_run
from motionlatent.cli.app import run
from motionlatent.experiments import plot_punches
from motionlatent.kinematics import Robot
from motionlatent.plotting import plot_grids, plot_loss_curve, plot_trajectories
from motionlatent.training import fit_latent_space
from motionlatent.training.loggers import Logger
from motionlatent.viewer.bodies import RobotBody, SkeletonBody

log = logging.getLogger("make_figures")


class _Losses(Logger):
    """Keeps the logged rows in memory (nothing to save)."""

    def save(self) -> None:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--format", default="png", help="png, pdf or svg")
    parser.add_argument("--skip-punch", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out, ext = args.out, args.format
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    presets = ["grid_planar", "grid_planar_weighted", "grid_puma", "puma_parallel",
               "puma_star", "puma_figure8"] + ([] if args.skip_punch else ["punch"])
    with tempfile.TemporaryDirectory() as tmp, \
            initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for preset in presets:
            log.info("running %s", preset)
            cfg = compose("config", overrides=[f"experiment={preset}", "plots=false"])
            _, results[preset] = run(cfg, Path(tmp) / preset, preset)
            if preset == "puma_parallel":
                robot = Robot.load("puma560")
                animate_run(RobotBody(robot), results[preset], Path(tmp) / "parallel.gif",
                            mp4=False)
                write_bytes(out / "parallel.gif", (Path(tmp) / "parallel.gif").read_bytes())
    grids = ["grid_planar", "grid_planar_weighted", "grid_puma"]
    plot_grids([results[k] for k in grids],
               ["planar arm", "planar arm, weighted IK", "PUMA 560"],
               out / f"fig2_latent_grids.{ext}")
    for key, name in (("puma_parallel", "fig3_parallel"), ("puma_star", "fig4_star"),
                      ("puma_figure8", "fig4_figure8")):
        plot_trajectories(results[key], out / f"{name}.{ext}",
                          title=f"{key.removeprefix('puma_')}: PUMA 560")
    parallel = results["puma_parallel"]
    losses = _Losses()
    fit_latent_space(torch.cat([parallel.q[m] for m in parallel.train]), latent_dim=2,
                     sequence_lengths=[len(parallel.q[m]) for m in parallel.train],
                     logger=losses)
    curve = [row["train/nll"] for row in losses.rows if "train/nll" in row]
    plot_loss_curve({"parallel reaches, PCA init": curve}, out / f"loss_curve.{ext}",
                    xlabel="logged step (L-BFGS)", title="GPLVM training loss")
    if "punch" in results:
        punch = results["punch"]
        with tempfile.TemporaryDirectory() as folder:
            for path in plot_punches(punch, Path(folder)):
                name = f"fig5_{path.stem.replace('trajectories', 'punch')}{path.suffix}"
                write_bytes(out / name, path.read_bytes())
        animate_run(SkeletonBody.from_punches(punch.punches), punch.pipeline,
                    out / "punch.gif", labels=punch.labels, mp4=False)
    log.info("figures in %s", out)


if __name__ == "__main__":
    main()
