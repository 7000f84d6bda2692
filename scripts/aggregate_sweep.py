"""Aggregate the ``metrics.json`` files of a Hydra sweep into one table.

Usage: ``python scripts/aggregate_sweep.py multirun/2026-12-13_10-00-00 [--out table.md]``

Each run is identified by its overrides (``.hydra/overrides.yaml``). Runs that differ only in
``seed`` are grouped: the table gives, per group, the mean +- std over seeds of each cell's
mean (nMSE, 1e-3). Prints the groups as JSON.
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


def load_runs(sweep_dir: Path) -> list[tuple[list[str], dict]]:
    """``(overrides, metrics)`` of every run below ``sweep_dir``."""
    runs = []
    for metrics_path in sorted(sweep_dir.rglob("metrics.json")):
        overrides_path = metrics_path.parent / ".hydra" / "overrides.yaml"
        overrides = yaml.safe_load(overrides_path.read_text()) if overrides_path.exists() else []
        runs.append((overrides or [], json.loads(metrics_path.read_text())))
    return runs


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


def to_markdown(table: dict[str, dict]) -> str:
    """One row per group, one column per (column, space) cell present anywhere."""
    return sweep_table(table)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"sweep directory {args.sweep_dir} does not exist")
    runs = load_runs(args.sweep_dir)
    if not runs:
        parser.error(f"no metrics.json below {args.sweep_dir}")
    table = aggregate(runs)
    markdown = to_markdown(table)
    if args.out:
        write_text(args.out, markdown + "\n")
    print(json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
