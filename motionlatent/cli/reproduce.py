"""Reproduce the paper's simulated experiments (Fig. 2, Table 2, the star) in one report.

Usage: ``motionlatent-reproduce-paper [--out DIR] [--seeds 0 1 2]`` (or
``motionlatent reproduce-paper ...``, ``python scripts/reproduce_paper.py ...``)

Runs every simulated preset for each seed through the same code as the CLI
(``motionlatent.cli.run``), writes ``DIR/report.md`` (each number beside the paper's, misses
marked), ``DIR/fig2_latent_grids.png``, one trajectory plot per experiment and each run's own
outputs under ``DIR/<experiment>/seed_<s>/``, and prints ``{experiment: metrics}`` as JSON.
Cells are pooled over seeds: mean +- std over all evaluated movements of all seeds.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from hydra import compose, initialize_config_dir

from motionlatent._paths import conf_dir
from motionlatent._io import write_json, write_text
from motionlatent.cli.app import run
from motionlatent.evaluation import TABLES, comparison_table, misses, pool_seeds

__all__ = ["EXPERIMENTS", "main"]

# Report key -> experiment preset.
EXPERIMENTS = {
    "grid_planar": "grid_planar",
    "grid_planar_weighted": "grid_planar_weighted",
    "grid_puma": "grid_puma",
    "parallel": "puma_parallel",
    "star": "puma_star",
    "figure8": "puma_figure8",
}

log = logging.getLogger("reproduce_paper")


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit code."""
    from motionlatent.plotting import plot_grids, plot_trajectories

    parser = argparse.ArgumentParser(prog="motionlatent-reproduce-paper",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/reproduce_paper"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS),
                        choices=list(EXPERIMENTS))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)

    report = ["# motionlatent: reproduction of Bitzer et al. (SAB 2008), simulated experiments",
              "", f"Seeds: {args.seeds}. Cells: nMSE in units of 1e-3, mean +- std over the "
              "evaluated movements of all seeds; `(paper m +- s)` beside each; cells above the "
              "paper's mean (compared at the paper's printed precision) are marked "
              "**above paper**.",
              ""]
    everything: dict[str, dict] = {}
    grid_results, grid_titles = [], []
    start = time.perf_counter()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for key in args.experiments:
            preset = EXPERIMENTS[key]
            per_seed = []
            for seed in args.seeds:
                cfg = compose("config", overrides=[f"experiment={preset}", f"seed={seed}"])
                log.info("%s, seed %d", preset, seed)
                metrics, result = run(cfg, args.out / key / f"seed_{seed}", preset)
                per_seed.append(metrics)
                if seed == args.seeds[0]:
                    if key.startswith("grid"):
                        grid_results.append(result)
                        grid_titles.append(key)
                    else:
                        plot_trajectories(result, args.out / f"{key}_trajectories.png")
            pooled = pool_seeds(per_seed)
            everything[key] = pooled
            report += [f"## {key} (`experiment={preset}`)", "",
                       comparison_table(pooled, key), ""]
            if "topology" in pooled:
                report.append("Latent grid topology (mean over seeds): " + ", ".join(
                    f"{k} = {v:.3f}" for k, v in pooled["topology"].items()) + "\n")
            if "policy" in pooled:
                report.append(f"Policy: {pooled['policy']}.\n")
            missed = misses(pooled, key)
            if missed:
                report.append("Misses (above the paper's mean): " + "; ".join(missed) + "\n")
            elif key in TABLES:
                report.append("Every cell is at or below the paper's mean.\n")
            if "modulated" in pooled:
                report.append("Per seed (modulated task mean): " + ", ".join(
                    f"seed {s}: {m['modulated']['task']['mean']:.4g}"
                    for s, m in zip(args.seeds, per_seed)) + "\n")
    if grid_results:
        plot_grids(grid_results, grid_titles, args.out / "fig2_latent_grids.png")
        report.append("![Fig. 2](fig2_latent_grids.png)\n")
    for key in everything:
        if not key.startswith("grid"):
            report.append(f"![{key}]({key}_trajectories.png)\n")
    elapsed = time.perf_counter() - start
    report.append(f"Total time: {elapsed:.0f} s.")
    write_text(args.out / "report.md", "\n".join(report) + "\n")
    write_json(args.out / "results.json", everything)
    sys.stdout.write(json.dumps(everything, indent=2) + "\n")
    return 0
