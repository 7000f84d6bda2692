"""The Hydra app: ``motionlatent [experiment=NAME] [group=option ...] [key=value ...]``.

Builds robot, data set, latent-space model and policy from ``conf/`` (every choice is a
``_target_``), hands them to the preset's runner (``conf/runner/``,
``motionlatent.experiments.runners``: it writes the plots) and writes into the run
directory: ``metrics.json``, ``table.md`` (side by side with the paper), the exported latent
space ``latent_space.pt`` and the resolved ``config.yaml``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from motionlatent._io import write_json, write_text
from motionlatent._paths import conf_dir
from motionlatent.cli import schema as _schema  # noqa: F401  (registers app_schema)
from motionlatent.evaluation import comparison_table
from motionlatent.experiments.punch import PunchResult
from motionlatent.experiments.runners import ExperimentSetup
from motionlatent.export import export_latent_space
from motionlatent.pipeline import GridResult, PipelineResult
from motionlatent.threads import set_num_threads
from motionlatent.training.fit import LatentSpaceFitter

__all__ = ["main", "run"]

log = logging.getLogger(__name__)


def run(
    cfg: DictConfig, output_dir: str | Path, experiment: str | None = None
) -> tuple[dict[str, Any], PipelineResult | GridResult | PunchResult]:
    """Run the experiment described by ``cfg`` and write its outputs into ``output_dir``.

    Args:
        cfg: a composed ``config.yaml`` (see ``conf/``).
        output_dir: run directory; created if missing.
        experiment: the preset's name, used to pick the paper's table for ``table.md``.

    Returns:
        The metrics (also written to ``metrics.json``) and the full result object.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    set_num_threads(cfg.threads)
    robot = instantiate(cfg.robot)
    dataset = instantiate(cfg.dataset)
    fitter = LatentSpaceFitter(
        model=instantiate(cfg.model), init=instantiate(cfg.init),
        trainer=instantiate(cfg.trainer, _convert_="all"), seed=cfg.seed,
    )
    ik_options = OmegaConf.to_container(cfg.ik, resolve=True)
    if cfg.fixed_orientation:
        ik_options["orientation"] = robot.default_rotation
    setup = ExperimentSetup(robot=robot, dataset=dataset, fitter=fitter,
                            policy=instantiate(cfg.policy), ik_options=ik_options, seed=cfg.seed)
    runner = instantiate(cfg.runner)
    result, robot = runner(setup, out, plots=cfg.plots, title=experiment)
    metrics = result.metrics()
    resolved = OmegaConf.to_container(cfg, resolve=True)
    write_json(out / "metrics.json", metrics)
    write_text(out / "table.md", comparison_table(metrics, _paper_key(experiment)) + "\n")
    write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    export_latent_space(
        result.model, out / "latent_space.pt",
        metadata={"robot": robot.name, "config": resolved,
                  # A PunchSet has no name (yet): fall back to its type.
                  "dataset": getattr(dataset, "name", type(dataset).__name__)},
    )
    log.info("results in %s\n%s", out, comparison_table(metrics, _paper_key(experiment)))
    return metrics, result


def _paper_key(experiment: str | None) -> str | None:
    """Name of the paper's table for an experiment preset (``puma_parallel`` -> ``parallel``)."""
    if experiment is None:
        return None
    return experiment.removeprefix("puma_")


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> float:
    runtime = HydraConfig.get().runtime
    metrics, _ = run(cfg, runtime.output_dir, runtime.choices.get("experiment"))
    modulated = metrics.get("modulated", {}).get("task", {}).get("mean")
    return float("nan") if modulated is None else modulated


def main() -> None:
    """Console-script entry point (``motionlatent ...``)."""
    _hydra_main()
