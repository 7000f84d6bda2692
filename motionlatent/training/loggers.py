"""Loss-curve loggers: CSV and JSON files, written atomically.

Rows are buffered in memory and the whole file is rewritten on ``save()`` (the trainer
calls it every ``flush_every_n_steps`` steps and at the end), so the file on disk is always
complete and readable, even if a run is killed; the set of columns may grow between steps.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from motionlatent._io import write_text

__all__ = ["CSVLogger", "JSONLogger", "Logger"]


class Logger:
    """Base logger: collects ``{"step": .., metric: value}`` rows and hyperparameters.

    Args:
        save_dir: directory of the output file (created on first save).
        filename: name of the output file.
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "metrics") -> None:
        self.save_dir = Path(save_dir)
        self.filename = filename
        self.rows: list[dict[str, float | int]] = []
        self.hyperparameters: dict[str, Any] = {}
        self.status: str | None = None

    @property
    def log_dir(self) -> Path:
        """Directory the logger writes into."""
        return self.save_dir

    @property
    def path(self) -> Path:
        """The output file."""
        return self.save_dir / self.filename

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        """Add one row of scalar metrics at ``step``."""
        self.rows.append({"step": int(step), **{k: float(v) for k, v in metrics.items()}})

    def log_hyperparams(self, params: dict[str, Any]) -> None:
        """Record plain hyperparameters (written with the metrics)."""
        self.hyperparameters.update(params)

    def save(self) -> None:
        """Write the file."""
        raise NotImplementedError

    def finalize(self, status: str) -> None:
        """Record the run's final status (``"success"`` / ``"failed"``) and save."""
        self.status = status
        self.save()


class CSVLogger(Logger):
    """One row per logged step in ``<save_dir>/<filename>`` (default ``metrics.csv``).

    Columns: ``step`` then every metric name in order of first appearance; missing values
    are empty. Hyperparameters go to ``hparams.json`` beside it.
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "metrics.csv") -> None:
        super().__init__(save_dir, filename)

    def save(self) -> None:
        """Rewrite the CSV (and ``hparams.json`` if there are hyperparameters)."""
        columns: dict[str, None] = {"step": None}
        for row in self.rows:
            columns.update(dict.fromkeys(row))
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(columns), restval="")
        writer.writeheader()
        writer.writerows(self.rows)
        write_text(self.path, buffer.getvalue())
        if self.hyperparameters or self.status is not None:
            meta = {"hyperparameters": self.hyperparameters, "status": self.status}
            write_text(self.save_dir / "hparams.json", json.dumps(meta, indent=2))


class JSONLogger(Logger):
    """``{"hyperparameters": .., "status": .., "metrics": [rows]}`` in ``<save_dir>/<filename>``.

    Non-finite values are written as ``null`` (JSON has no NaN).
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "metrics.json") -> None:
        super().__init__(save_dir, filename)

    def save(self) -> None:
        """Rewrite the JSON file."""
        rows = [
            {k: (v if isinstance(v, int) or math.isfinite(v) else None) for k, v in row.items()}
            for row in self.rows
        ]
        payload = {"hyperparameters": self.hyperparameters, "status": self.status, "metrics": rows}
        write_text(self.path, json.dumps(payload, indent=1))
