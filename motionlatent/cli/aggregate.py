"""Aggregate the ``metrics.json`` files of a Hydra sweep into one table, failed runs listed.

Usage: ``motionlatent-aggregate-sweep multirun/2026-12-13_10-00-00 [--out table.md]`` (or
``motionlatent aggregate-sweep ...``, ``python scripts/aggregate_sweep.py ...``).

Each run is identified by its overrides (``.hydra/overrides.yaml``). Runs that differ only in
``seed`` are grouped: the table gives, per group, the mean +- std over seeds of each cell's
mean (nMSE, 1e-3). A job folder without ``metrics.json`` is a failed run: it is listed with
the error its ``error.json`` records (the app writes one when a run raises), or as
"no metrics.json" (killed, or still running). Prints ``{"groups", "failed"}`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import yaml

from motionlatent._io import write_text
from motionlatent.evaluation import CELLS, sweep_table

__all__ = ["aggregate", "failed_runs", "load_runs", "main", "to_markdown"]



def load_runs(sweep_dir: Path) -> list[tuple[list[str], dict]]:
    """``(overrides, metrics)`` of every run below ``sweep_dir``."""
    runs = []
    for metrics_path in sorted(sweep_dir.rglob("metrics.json")):
        overrides_path = metrics_path.parent / ".hydra" / "overrides.yaml"
        overrides = yaml.safe_load(overrides_path.read_text()) if overrides_path.exists() else []
        runs.append((overrides or [], json.loads(metrics_path.read_text())))
    return runs


def failed_runs(sweep_dir: Path) -> list[dict]:
    """``{"run", "overrides", "error"}`` of every job folder below ``sweep_dir`` (a folder with
    ``.hydra/``) that has no ``metrics.json``."""
    failed = []
    for hydra_dir in sorted(sweep_dir.rglob(".hydra")):
        run = hydra_dir.parent
        if (run / "metrics.json").exists() or run == sweep_dir:
            continue
        overrides_path = hydra_dir / "overrides.yaml"
        overrides = yaml.safe_load(overrides_path.read_text()) if overrides_path.exists() else []
        error_path = run / "error.json"
        if error_path.exists():
            error = json.loads(error_path.read_text())
            message = f"{error.get('type', 'Error')}: {error.get('message', '')}"
        else:
            message = "no metrics.json and no error.json (killed, or still running)"
        failed.append({"run": str(run.relative_to(sweep_dir)), "overrides": overrides or [],
                       "error": message})
    return failed


def aggregate(runs: list[tuple[list[str], dict]]) -> dict[str, dict]:
    """Group runs by their overrides without ``seed=`` and summarise each cell over seeds."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for overrides, metrics in runs:
        key = " ".join(o for o in overrides if not o.startswith("seed=")) or "(defaults)"
        groups[key].append(metrics)
    table = {}
    for key, members in groups.items():
        row = {"num_seeds": len(members)}
        for column, space in CELLS:
            values = [m[column][space]["mean"] for m in members
                      if column in m and m[column][space]["mean"] is not None]
            if values:
                row[f"{column}/{space}"] = {
                    "mean": statistics.fmean(values),
                    "std": statistics.pstdev(values) if len(values) > 1 else 0.0,
                }
        table[key] = row
    return table


def to_markdown(table: dict[str, dict], failed: list[dict] | None = None) -> str:
    """One row per group, one column per (column, space) cell present anywhere
    (``evaluation.sweep_table``); then the failed runs with their errors."""
    lines = [sweep_table(table)]
    if failed:
        lines += ["", f"**Failed runs ({len(failed)})**", "", "| run | overrides | error |",
                  "| --- | --- | --- |"]
        for run in failed:
            error = run["error"].replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {run['run']} | {' '.join(run['overrides'])} | {error} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit code (1 if any run failed)."""
    parser = argparse.ArgumentParser(prog="motionlatent-aggregate-sweep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"sweep directory {args.sweep_dir} does not exist")
    runs = load_runs(args.sweep_dir)
    failed = failed_runs(args.sweep_dir)
    if not runs and not failed:
        parser.error(f"no runs (metrics.json or .hydra/) below {args.sweep_dir}")
    table = aggregate(runs)
    if args.out:
        write_text(args.out, to_markdown(table, failed) + "\n")
    sys.stdout.write(json.dumps({"groups": table, "failed": failed}, indent=2) + "\n")
    for run in failed:
        sys.stderr.write(f"failed run {run['run']} ({' '.join(run['overrides'])}): "
                         f"{run['error']}\n")
    return 1 if failed else 0
