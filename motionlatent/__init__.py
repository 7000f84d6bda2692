"""motionlatent: latent spaces of movement classes and modulated control policies.

Bitzer, Havoutis & Vijayakumar (SAB 2008), reproduced and extended: inverse kinematics of
task-space demonstrations, a GPLVM latent space, DMPs in that space, modulation, and the
map back to joint and task space.

Subpackages by role: ``kinematics`` (robots from URDF, FK, IK), ``gplvm`` (latent-space
models), ``training`` (Lightning-style trainer), ``dmp`` (control policies), ``data``
(task-space generators, BVH motion capture, punches); ``pipeline`` chains the seven steps,
``cli`` is the Hydra app.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from motionlatent._version import __version__

# Public name -> the module that defines it. Imported on first use (PEP 562), so that
# ``import motionlatent`` (and ``motionlatent --help``) does not pay for torch, SciPy and
# Matplotlib before anything needs them.
_EXPORTS = {
    "motionlatent.data": ["BVH", "PunchSet", "Skeleton", "load_punches", "read_bvh",
                          "write_bvh"],
    "motionlatent.data.synthetic": ["GridDataset", "TrajectoryDataset", "figure8", "grid",
                                    "parallel_reaches", "star"],
    "motionlatent.dmp": ["DiscreteDMP", "PeriodicDMP"],
    "motionlatent.experiments": ["PunchResult", "run_generalisation", "run_punch",
                                 "run_punch_loo"],
    "motionlatent.export": ["TaskSpace", "export_latent_space", "load_latent_space",
                            "load_robot", "robot_metadata"],
    "motionlatent.generation": ["GeneratedMovement", "generate", "movement_latents"],
    "motionlatent.gplvm": ["GPLVM", "PCA"],
    "motionlatent.kinematics": ["ArmBranch", "IKResult", "Robot"],
    "motionlatent.pipeline": ["PipelineResult", "decode", "run_grid", "run_latent_pipeline",
                              "run_pipeline"],
    "motionlatent.training": ["GPLVMLitModule", "Trainer", "fit_latent_space"],
}
_HOME = {name: module for module, names in _EXPORTS.items() for name in names}

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from motionlatent.data import BVH, PunchSet, Skeleton, load_punches, read_bvh, write_bvh
    from motionlatent.data.synthetic import (
        GridDataset,
        TrajectoryDataset,
        figure8,
        grid,
        parallel_reaches,
        star,
    )
    from motionlatent.dmp import DiscreteDMP, PeriodicDMP
    from motionlatent.experiments import (
        PunchResult,
        run_generalisation,
        run_punch,
        run_punch_loo,
    )
    from motionlatent.export import (
        TaskSpace,
        export_latent_space,
        load_latent_space,
        load_robot,
        robot_metadata,
    )
    from motionlatent.generation import GeneratedMovement, generate, movement_latents
    from motionlatent.gplvm import GPLVM, PCA
    from motionlatent.kinematics import ArmBranch, IKResult, Robot
    from motionlatent.pipeline import (
        PipelineResult,
        decode,
        run_grid,
        run_latent_pipeline,
        run_pipeline,
    )
    from motionlatent.training import GPLVMLitModule, Trainer, fit_latent_space


def __getattr__(name: str) -> Any:
    """Import a public name's module on first access and cache the name here."""
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'motionlatent' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))


__all__ = [
    "ArmBranch",
    "BVH",
    "GPLVM",
    "PCA",
    "DiscreteDMP",
    "GPLVMLitModule",
    "GeneratedMovement",
    "GridDataset",
    "IKResult",
    "PeriodicDMP",
    "PipelineResult",
    "PunchResult",
    "PunchSet",
    "Robot",
    "Skeleton",
    "TaskSpace",
    "Trainer",
    "TrajectoryDataset",
    "__version__",
    "decode",
    "export_latent_space",
    "figure8",
    "fit_latent_space",
    "generate",
    "grid",
    "load_latent_space",
    "load_punches",
    "load_robot",
    "movement_latents",
    "parallel_reaches",
    "read_bvh",
    "robot_metadata",
    "run_generalisation",
    "run_grid",
    "run_latent_pipeline",
    "run_pipeline",
    "run_punch",
    "run_punch_loo",
    "star",
    "write_bvh",
]
