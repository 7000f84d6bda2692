"""Reproduce the paper's simulated experiments (Fig. 2, Table 2, the star) in one report.

Usage: ``python scripts/reproduce_paper.py [--out DIR] [--seeds 0 1 2]``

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
import statistics
import sys
import time
from pathlib import Path

from hydra import compose, initialize_config_dir

from motionlatent._paths import conf_dir
from motionlatent.cli.app import run, write_json_atomic
from motionlatent.paper import TABLES, at_or_below_paper, comparison_table
from motionlatent.plotting import plot_grids, plot_trajectories

# Report key -> experiment preset.
EXPERIMENTS = {
    "grid_planar": "grid_planar",
    "grid_planar_weighted": "grid_planar_weighted",
    "grid_puma": "grid_puma",
    "parallel": "puma_parallel",
    "star": "puma_star",
    "figure8": "puma_figure8",
}
COLUMNS = ("reconstruction", "fitted", "modulated", "interpolated")
SPACES = ("latent", "joint", "task")

log = logging.getLogger("reproduce_paper")


def pool(per_seed: list[dict]) -> dict:
    """Pool several seeds' metrics into the metrics.json schema.

    Uses the per-movement errors where a run reports them, else the runs' own means.
    """
    pooled: dict = {}
    for column in (c for c in COLUMNS if c in per_seed[0]):
        pooled[column] = {}
        for space in SPACES:
            values = [v for m in per_seed
                      for v in (m.get("per_movement", {}).get(column, {}).get(space) or [])]
            if not values:
                values = [m[column][space]["mean"] for m in per_seed
                          if m[column][space]["mean"] is not None]
            pooled[column][space] = (
                {"mean": statistics.fmean(values), "std": statistics.pstdev(values)}
                if values else {"mean": None, "std": None}
            )
    for key in ("units", "nmse_normaliser", "policy"):
        if key in per_seed[0]:
            pooled[key] = per_seed[0][key]
    if "topology" in per_seed[0]:
        pooled["topology"] = {
            name: statistics.fmean(m["topology"][name] for m in per_seed)
            for name in per_seed[0]["topology"]
        }
    pooled["seeds"] = len(per_seed)
    return pooled


def misses(key: str, metrics: dict) -> list[str]:
    """Cells whose mean is above the paper's mean (at the paper's printed precision)."""
    out = []
    for column, spaces in TABLES.get(key, {}).items():
        for space, ref in spaces.items():
            ours = metrics.get(column, {}).get(space, {}).get("mean")
            if ref is not None and ours is not None and not at_or_below_paper(ours, ref[0], column):
                out.append(f"{column}/{space}: {ours:.4g} > paper {ref[0]:g}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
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
              "paper's mean (compared at the paper's printed precision) are marked **above paper**.",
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
            pooled = pool(per_seed)
            everything[key] = pooled
            report += [f"## {key} (`experiment={preset}`)", "",
                       comparison_table(pooled, key), ""]
            if "topology" in pooled:
                report.append("Latent grid topology (mean over seeds): " + ", ".join(
                    f"{k} = {v:.3f}" for k, v in pooled["topology"].items()) + "\n")
            if "policy" in pooled:
                report.append(f"Policy: {pooled['policy']}.\n")
            missed = misses(key, pooled)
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
    (args.out / "report.md").write_text("\n".join(report) + "\n")
    write_json_atomic(everything, args.out / "results.json")
    print(json.dumps(everything, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
