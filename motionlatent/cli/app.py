"""The Hydra app: ``motionlatent [experiment=NAME] [group=option ...] [key=value ...]``.

Builds robot, data set, latent-space model and policy from ``conf/`` (every choice is a
``_target_``), hands them to the preset's runner (``conf/runner/``,
``motionlatent.experiments.runners``: it writes the plots) and writes into the run
directory: ``metrics.json``, ``table.md`` (side by side with the paper), the loss curve of
every fit (``loss.csv``, ``loss.png``), the exported latent space ``latent_space.pt`` and
the resolved ``config.yaml``; a run that fails writes ``error.json`` instead of the metrics
(``aggregate-sweep`` lists it).

``motionlatent <subcommand> ...`` runs a subcommand instead (:data:`SUBCOMMANDS`, e.g.
``motionlatent generate latent_space.pt``). Heavy modules (torch, the pipeline, Matplotlib)
are imported only when a run starts, so ``motionlatent --help`` answers at once.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from omegaconf import DictConfig

from motionlatent._io import write_json
from motionlatent._paths import conf_dir
from motionlatent.cli import schema as _schema  # noqa: F401  (registers app_schema)

if TYPE_CHECKING:
    from motionlatent.experiments.generalisation import GeneralisationReport
    from motionlatent.experiments.punch import PunchResult
    from motionlatent.pipeline import GridResult, PipelineResult

__all__ = ["SUBCOMMANDS", "config_path", "main", "run"]

log = logging.getLogger(__name__)

#: ``motionlatent <word> ...``: the first command-line word -> ``"module:function"``; the
#: function takes the remaining arguments and returns an exit code. Anything else is a
#: Hydra run (``motionlatent key=value ...``).
SUBCOMMANDS = {
    "generate": "motionlatent.cli.generate:main",
    "reproduce-paper": "motionlatent.cli.reproduce:main",
    "aggregate-sweep": "motionlatent.cli.aggregate:main",
    "explore": "motionlatent.cli.explore:main",
}


def config_path() -> str:
    """Hydra's search path for the shipped ``conf/``: ``pkg://motionlatent.conf`` wherever
    that package is this ``conf/`` (a wheel or an editable install), else the folder itself
    (a bare checkout on ``PYTHONPATH``, where no installer mapped ``conf/`` into the
    package)."""
    folder = conf_dir().resolve()
    try:
        spec = importlib.util.find_spec("motionlatent.conf")
    except ImportError:
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if any(Path(location).resolve() == folder for location in locations):
        return "pkg://motionlatent.conf"
    return str(folder)


def run(
    cfg: DictConfig, output_dir: str | Path, experiment: str | None = None
) -> tuple[dict[str, Any],
           PipelineResult | GridResult | PunchResult | GeneralisationReport]:
    """Run the experiment described by ``cfg`` and write its outputs into ``output_dir``.

    Args:
        cfg: a composed ``config.yaml`` (see ``conf/``).
        output_dir: run directory; created if missing.
        experiment: the preset's name, used to pick the paper's table for ``table.md``.

    Returns:
        The metrics (also written to ``metrics.json``) and the full result object (a
        benchmark's, ``experiment=generalisation``, is its report: no latent space is
        exported, its runner wrote ``generalisation.json``/``.md`` and its figures).
    """
    from motionlatent.cli._run import run as _run

    return _run(cfg, output_dir, experiment)


@hydra.main(config_path=config_path(), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> float:
    from hydra.core.hydra_config import HydraConfig

    runtime = HydraConfig.get().runtime
    try:
        metrics, _ = run(cfg, runtime.output_dir, runtime.choices.get("experiment"))
    except Exception as error:
        write_json(Path(runtime.output_dir) / "error.json", {
            "type": type(error).__name__, "message": str(error),
            "traceback": traceback.format_exc(),
        })
        raise
    modulated = metrics.get("modulated", {}).get("task", {}).get("mean")
    return float("nan") if modulated is None else modulated


def main(argv: Sequence[str] | None = None) -> int | None:
    """Console-script entry point: ``motionlatent [subcommand] ...``.

    A first word in :data:`SUBCOMMANDS` runs that subcommand with the remaining words;
    anything else goes to the Hydra app (``sys.argv`` as Hydra reads it).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in SUBCOMMANDS:
        module, _, function = SUBCOMMANDS[args[0]].partition(":")
        status = getattr(importlib.import_module(module), function)(args[1:])
        if argv is None:
            sys.exit(status)
        return status
    if argv is not None:
        sys.argv = [sys.argv[0], *args]
    _hydra_main()
    return None

