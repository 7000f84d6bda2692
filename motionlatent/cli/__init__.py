"""Command-line entry points (Hydra). The only place that imports Hydra and OmegaConf."""

from motionlatent.cli.app import main, run

__all__ = ["main", "run"]
