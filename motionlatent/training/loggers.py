"""Loss-curve loggers: CSV and JSON files, written atomically, and TensorBoard.

Rows are buffered in memory and the whole file is rewritten on ``save()`` (the trainer
calls it every ``flush_every_n_steps`` steps and at the end), so the file on disk is always
complete and readable, even if a run is killed; the set of columns may grow between steps.
One logger may serve several fits (a pipeline run fits several models): the trainer calls
``begin_fit`` at the start of each, and every row carries its fit's number in ``fit``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from motionlatent._io import safe_filename, write_text

__all__ = ["CSVLogger", "JSONLogger", "Logger", "TensorBoardLogger"]


class Logger:
    """Base logger: collects ``{"step": .., metric: value}`` rows and hyperparameters.

    Args:
        save_dir: directory of the output file (created on first save).
        filename: name of the output file.
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "metrics") -> None:
        if not isinstance(filename, str) or safe_filename(filename, "logger filename") != filename:
            raise ValueError(f"logger filename must be a plain file name (letters, digits, "
                             f"'._+-'; the folder is save_dir), got {filename!r}")
        self.save_dir = Path(save_dir)
        self.filename = filename
        self.rows: list[dict[str, float | int]] = []
        self.hyperparameters: dict[str, Any] = {}
        self.status: str | None = None
        self.fit = 0  # number of the current fit (1, 2, ...; 0 before the first)

    @property
    def log_dir(self) -> Path:
        """Directory the logger writes into."""
        return self.save_dir

    @property
    def path(self) -> Path:
        """The output file."""
        return self.save_dir / self.filename

    def begin_fit(self) -> None:
        """Start a new fit: the following rows carry the next ``fit`` number."""
        self.fit += 1

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        """Add one row of scalar metrics at ``step`` (of the current fit)."""
        self.rows.append({"fit": max(self.fit, 1), "step": int(step),
                          **{k: float(v) for k, v in metrics.items()}})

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

    Columns: ``fit``, ``step``, then every metric name in order of first appearance;
    missing values are empty. Hyperparameters go to ``hparams.json`` beside it.
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "metrics.csv") -> None:
        super().__init__(save_dir, filename)

    def save(self) -> None:
        """Rewrite the CSV (and ``hparams.json`` if there are hyperparameters)."""
        columns: dict[str, None] = {"fit": None, "step": None}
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


class TensorBoardLogger(Logger):
    """Scalars for TensorBoard (``tensorboard --logdir <save_dir>``): ``fit<k>/<metric>``.

    Needs the ``tensorboard`` package (``pip install "motionlatent[tensorboard]"``).
    TensorBoard's writer appends its event file as it goes; that file is the one the library
    does not write atomically (a killed run leaves every event written so far).

    Args:
        save_dir: directory of the event files.
        filename: unused by TensorBoard (it names its own files); kept for the base class.

    Raises:
        ImportError: if ``tensorboard`` is not installed, saying how to install it.
    """

    def __init__(self, save_dir: str | Path = ".", filename: str = "tensorboard") -> None:
        super().__init__(save_dir, filename)
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as err:  # torch raises ImportError naming tensorboard
            raise ImportError(
                'TensorBoardLogger needs the tensorboard package: pip install '
                '"motionlatent[tensorboard]"'
            ) from err
        self._writer = SummaryWriter(log_dir=str(self.save_dir))

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        """Add the row and send each metric to TensorBoard under ``fit<k>/``."""
        super().log_metrics(metrics, step)
        for name, value in metrics.items():
            self._writer.add_scalar(f"fit{max(self.fit, 1)}/{name}", float(value), int(step))

    def log_hyperparams(self, params: dict[str, Any]) -> None:
        """Record the hyperparameters as text (TensorBoard's hparams need a metric)."""
        super().log_hyperparams(params)
        self._writer.add_text("hyperparameters", json.dumps(params, default=str), self.fit)

    def save(self) -> None:
        """Flush the event file."""
        self._writer.flush()
