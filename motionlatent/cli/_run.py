"""One run of the Hydra app (``motionlatent.cli.app.run``): build, check, run, write.

Kept apart from ``app.py`` so that the entry point imports only Hydra: this module pulls in
torch, the pipeline and Matplotlib, and is imported when a run starts.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from motionlatent import devices
from motionlatent._io import write_json, write_text
from motionlatent.data.punches import PunchSet
from motionlatent.data.synthetic import GridDataset, TrajectoryDataset
from motionlatent.evaluation import comparison_table
from motionlatent.experiments.generalisation import GeneralisationReport
from motionlatent.experiments.punch import PunchResult
from motionlatent.experiments.runners import ExperimentSetup
from motionlatent.export import export_latent_space, robot_metadata
from motionlatent.pipeline import GridResult, PipelineResult
from motionlatent.plotting import plot_loss_curves
from motionlatent.threads import set_num_threads
from motionlatent.training import Logger
from motionlatent.training.fit import LatentSpaceFitter, check_fitter, fit_options

log = logging.getLogger("motionlatent.cli.app")

#: Figure formats a run can write (`plot_format`): raster PNG, or vector PDF and SVG.
PLOT_FORMATS = ("png", "pdf", "svg")


def _loggers(cfg: DictConfig, out: Path) -> list[Logger]:
    """The ``logger`` group's loggers (partials completed with the run directory)."""
    made = instantiate(cfg.logger) if cfg.get("logger") else {}
    loggers = []
    for name, factory in dict(made).items():
        logger = factory(save_dir=out) if isinstance(factory, functools.partial) else factory
        if not isinstance(logger, Logger):
            raise TypeError(f"logger.{name} builds a {type(logger).__name__}, not a Logger")
        loggers.append(logger)
    return loggers


def _callbacks(cfg: DictConfig) -> list[Any]:
    """The ``callbacks`` group's callbacks, in the order of their keys."""
    made = instantiate(cfg.callbacks) if cfg.get("callbacks") else {}
    return list(dict(made).values())


def _num_training_points(dataset: Any, held_out: int) -> int | None:
    """Rows of the GPLVM's data, known before IK runs (``None`` for motion capture)."""
    if isinstance(dataset, GridDataset):
        return int(dataset.x.reshape(-1, 3).shape[0])
    if isinstance(dataset, TrajectoryDataset):
        num_movements, length = dataset.x.shape[:2]
        return int((num_movements - (1 if 0 <= held_out < num_movements else 0)) * length)
    return None


def run(
    cfg: DictConfig, output_dir: str | Path, experiment: str | None = None
) -> tuple[dict[str, Any],
           PipelineResult | GridResult | PunchResult | GeneralisationReport]:
    """See ``motionlatent.cli.app.run``."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    set_num_threads(cfg.threads)
    device = devices.resolve(cfg.device)  # a bad device fails here, before any work
    if cfg.plot_format not in PLOT_FORMATS:
        raise ValueError(f"plot_format={cfg.plot_format!r}: pick one of {', '.join(PLOT_FORMATS)}")
    robot = instantiate(cfg.robot)
    dataset = instantiate(cfg.dataset)
    loggers = _loggers(cfg, out)
    trainer = fit_options(instantiate(cfg.trainer, _convert_="all"))
    # The run-level `threads` key governs: the fits do not choose their own thread count.
    trainer.update(num_threads=None, default_root_dir=out, logger=loggers,
                   callbacks=[*trainer.get("callbacks", []), *_callbacks(cfg)])
    fitter = LatentSpaceFitter(model=instantiate(cfg.model), init=instantiate(cfg.init),
                               trainer=trainer, seed=cfg.seed)
    num_points = _num_training_points(dataset, cfg.pipeline.held_out)
    if num_points is not None:  # a config that cannot work fails here, before IK
        check_fitter(fitter, num_points, robot.dof)
    ik_options = OmegaConf.to_container(cfg.ik, resolve=True)
    if cfg.fixed_orientation:
        ik_options["orientation"] = robot.default_rotation
    setup = ExperimentSetup(robot=robot, dataset=dataset, fitter=fitter,
                            policy=instantiate(cfg.policy), ik_options=ik_options, seed=cfg.seed)
    runner = instantiate(cfg.runner)
    # `device`: IK, the fits, the DMPs and decoding run there (motionlatent.devices); the
    # result comes back to the CPU before the runner plots it and this function writes it.
    with devices.using(device):
        result, robot = runner(setup, out, plots=cfg.plots, title=experiment,
                               plot_format=cfg.plot_format)
    metrics = result.metrics()
    write_json(out / "metrics.json", metrics)
    if getattr(result, "model", None) is None:
        # A benchmark (one latent space per case, none to export or animate): its runner
        # wrote its own report.
        write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
        log.info("results in %s", out)
        return metrics, result
    if cfg.animation:
        _animate(result, robot, out)
    if loggers and cfg.plots:
        plot_loss_curves(loggers[0].rows, out / f"loss.{cfg.plot_format}")
    resolved = OmegaConf.to_container(cfg, resolve=True)
    write_text(out / "table.md", comparison_table(metrics, _paper_key(experiment)) + "\n")
    write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    export_latent_space(
        result.model, out / "latent_space.pt",
        metadata={**_export_metadata(robot, dataset, result), "config": resolved,
                  # A PunchSet has no name (yet): fall back to its type.
                  "dataset": getattr(dataset, "name", type(dataset).__name__)},
    )
    log.info("results in %s\n%s", out, comparison_table(metrics, _paper_key(experiment)))
    return metrics, result


def _export_metadata(robot: Any, dataset: Any, result: Any) -> dict[str, Any]:
    """What an export needs to decode to task space and to generate without this run's
    setup: the robot (URDF text; the skeleton for motion capture), the sample spacing and
    the length of each training movement (a grid's rows)."""
    if isinstance(dataset, PunchSet):
        metadata = robot_metadata(robot, dataset)
        metadata["dt"] = dataset.frame_time
    else:
        metadata = robot_metadata(robot)
        metadata["dt"] = float(getattr(dataset, "dt", 1.0))
    if isinstance(dataset, GridDataset):
        rows, cols = dataset.shape
        metadata["movement_lengths"] = [cols] * rows
    else:
        metadata["movement_lengths"] = list(result.model.sequence_lengths or [])
        # The training movements' names, for motionlatent explore.
        labels = getattr(result, "labels", None)
        train = (result.pipeline if labels is not None else result).train
        metadata["demonstration_names"] = [
            labels[m] if labels is not None else f"movement {m}" for m in train]
    return metadata


def _animate(result: Any, robot: Any, out: Path) -> None:
    """``movements.gif`` (+ ``.mp4`` with ffmpeg) of a run's movements (``animation=true``);
    a grid has none."""
    from motionlatent.animation import animate_run
    from motionlatent.viewer.bodies import RobotBody, SkeletonBody

    if isinstance(result, PunchResult):
        animate_run(SkeletonBody.from_punches(result.punches), result.pipeline,
                    out / "movements.gif", labels=result.labels)
    elif isinstance(result, PipelineResult):
        animate_run(RobotBody(robot), result, out / "movements.gif")
    else:
        log.info("animation=true: a %s has no movements to animate", type(result).__name__)


def _paper_key(experiment: str | None) -> str | None:
    """Name of the paper's table for an experiment preset (``puma_parallel`` -> ``parallel``)."""
    if experiment is None:
        return None
    return experiment.removeprefix("puma_")
