"""Structured schema of the app's run-level keys, registered in Hydra's ConfigStore.

``conf/config.yaml`` lists ``app_schema`` first in its defaults, so a wrong type
(``pipeline.held_out=abc``) or an unknown top-level key fails at composition, naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

__all__ = ["AppSchema", "PipelineSchema", "run_name"]


@dataclass
class PipelineSchema:
    """Which movements play which role (indices into the data set's movements) and how the
    new one is made (``run_pipeline``'s keywords; ``conf/pipeline/``)."""

    representative: int = 0
    held_out: int = 2
    interpolation: str = "conditioned"
    modulation: str = "representative"
    # True, False or "auto" (a union OmegaConf cannot type): run_pipeline checks it.
    register_time: Any = "auto"
    interpolate_in_task_space: bool = True
    # Periodic policies only; None estimates it (run_pipeline's ``period``).
    period: Optional[float] = None


@dataclass
class AppSchema:
    """Type-checked run-level keys; component groups are validated by their constructors."""

    seed: int = 0
    threads: int = 1
    device: str = "cpu"
    ik: dict[str, Any] = field(default_factory=dict)
    fixed_orientation: bool = False
    pipeline: PipelineSchema = field(default_factory=PipelineSchema)
    plots: bool = True
    plot_format: str = "png"
    animation: bool = False
    robot: Any = None
    dataset: Any = None
    init: Any = None
    model: Any = None
    policy: Any = None
    trainer: Any = None
    runner: Any = None
    logger: Any = None
    callbacks: Any = None


ConfigStore.instance().store(name="app_schema", node=AppSchema)


def run_name(experiment: str | None) -> str:
    """Folder name of a run under ``outputs/``: the preset's name, ``default`` without one."""
    return "default" if experiment in (None, "", "None", "null") else str(experiment)


OmegaConf.register_new_resolver("motionlatent.run_name", run_name, replace=True)
