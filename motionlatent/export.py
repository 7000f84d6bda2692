"""Latent-space files: a fitted GPLVM as a safe, versioned inference artefact.

``export_latent_space(model, path)`` writes a plain dict with ``torch.save``:

- ``format`` / ``format_version``: ``"motionlatent.latent_space"``, version 1;
- ``motionlatent_version``: the library that wrote it;
- ``model``: what rebuilds the GPLVM (``GPLVM.config``): its class (``_target_``: ``GPLVM``
  or a subclass such as ``SparseGPLVM``), ``latent_dim``, sizes, ``scale_data``, dtype,
  ``sequence_lengths``, the priors / back-constraint as ``{"_target_": ..., args}`` and, for
  sparse models, ``options`` (``num_inducing``, ``approximation``, ...);
- ``state_dict``: latents (or back-constraint weights), ``raw_*`` hyperparameters, the
  normalised training data ``Y`` and the normalisation ``data_mean`` / ``data_scale``
  (sparse models: also the inducing inputs and, stochastic, ``q(u)``);
- ``checksum``: SHA-256 of the settings and state tensors, so silent corruption is caught;
- ``metadata``: plain data from the caller (robot name, dataset, resolved config). The app
  (and :func:`robot_metadata`) adds what decoding to task space needs without the training
  setup: ``"robot"`` (name), ``"urdf"`` (the robot's URDF text), ``"end_effector"``, for
  motion capture ``"skeleton"`` (:meth:`Skeleton.to_dict` plus the joint map ``q_index`` /
  ``q_template`` from the data's columns to the skeleton's ``q``), ``"dt"`` (sample spacing
  of the movements, s) and ``"movement_lengths"`` (samples per training movement; a grid's
  rows). :class:`TaskSpace` / :func:`load_robot` rebuild the robot from them.

``load_latent_space(path)`` reads it with ``torch.load(weights_only=True)`` (no pickled code
runs; ``_target_`` names are looked up among motionlatent's priors and back-constraints
only) and returns a ``GPLVM`` whose predictions are bit-identical to the exported model's.
Writes are atomic (temporary file in the same directory, then ``os.replace``), so an
interrupted export never destroys an existing file.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch

from motionlatent import gplvm
from motionlatent._io import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    LATENT_SPACE_FORMAT,
    LATENT_SPACE_VERSION,
    load_versioned,
)
from motionlatent._io import save_torch as save_atomic
from motionlatent.gplvm.back_constraints import BackConstraint
from motionlatent.gplvm.model import GPLVM
from motionlatent.gplvm.priors import LatentPrior
from motionlatent.gplvm.serialization import (
    MAX_METADATA_DEPTH,
    checksum,
    latent_space_payload,
)
from motionlatent.gplvm.sparse import SparseGPLVM
from motionlatent.kinematics import Robot

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_METADATA_DEPTH",
    "TaskSpace",
    "load_robot",
    "robot_metadata",
    "export_latent_space",
    "latent_space_payload",
    "load_latent_space",
    "load_versioned",
    "save_atomic",
]

log = logging.getLogger(__name__)

#: Aliases of ``motionlatent._io.LATENT_SPACE_FORMAT`` / ``LATENT_SPACE_VERSION``.
FORMAT, FORMAT_VERSION = LATENT_SPACE_FORMAT, LATENT_SPACE_VERSION
_DTYPES = {
    "float16": torch.float16,
    "bfloat16": torch.bfloat16,
    "float32": torch.float32,
    "float64": torch.float64,
}


def export_latent_space(
    model: GPLVM, path: str | Path, metadata: dict[str, Any] | None = None
) -> Path:
    """Write ``model`` to ``path`` (atomically) as a latent-space file; returns the path.

    Args:
        model: a fitted GPLVM.
        path: target file (``.pt`` by convention); parent directories are created.
        metadata: plain data to store with it: robot name, dataset, resolved config, ...;
            ``None`` stores ``model.metadata`` (what a loaded model came with).

    Raises:
        TypeError: if ``model`` is not a GPLVM or ``metadata`` is not plain data.
    """
    path = Path(path)
    save_atomic(latent_space_payload(model, metadata), path)
    log.info(
        "exported latent space (N=%d, D=%d, q=%d) to %s",
        model.num_data,
        model.data_dim,
        model.latent_dim,
        path,
    )
    return path


def _component(config: Any, base: type, where: str) -> Any:
    """Rebuild a prior / back-constraint from ``{"_target_": ..., args}`` (whitelisted)."""
    if not isinstance(config, dict) or not isinstance(config.get("_target_"), str):
        raise ValueError(f"{where} must be a dict with a '_target_', got {config!r}")
    module, _, name = config["_target_"].rpartition(".")
    cls = getattr(gplvm, name, None) if module == "motionlatent.gplvm" else None
    if not (name in gplvm.__all__ and isinstance(cls, type) and issubclass(cls, base)):
        raise ValueError(f"{where} names an unknown {base.__name__}: {config['_target_']!r}")
    arguments = {k: v for k, v in config.items() if k != "_target_"}
    return cls(**arguments)


def _model_class(target: Any) -> type[GPLVM]:
    """The GPLVM class a file names (``motionlatent.gplvm.GPLVM`` or a subclass only)."""
    module, _, name = str(target).rpartition(".")
    cls = getattr(gplvm, name, None) if module == "motionlatent.gplvm" else None
    if not (name in gplvm.__all__ and isinstance(cls, type) and issubclass(cls, GPLVM)):
        raise ValueError(f"model._target_ names an unknown GPLVM class: {target!r}")
    return cls


def load_latent_space(path: str | Path, map_location: Any = None) -> GPLVM:
    """Load a latent-space file (or a training checkpoint) as a ``GPLVM``.

    The model is rebuilt from the stored settings and its state restored exactly, so
    ``predict``, ``confidence``, ``project`` and ``reconstruct`` give bit-identical results
    to the exported model's. Its metadata are available as ``model.metadata``.

    Args:
        path: a file from ``export_latent_space``, or a ``ModelCheckpoint`` / ``Trainer``
            checkpoint of a ``GPLVMLitModule`` (its ``latent_space`` entry).
        map_location: passed to ``torch.load`` (e.g. ``"cpu"``).

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: if the file is truncated or corrupt, of another format version, fails
            its checksum, or its state does not match its settings.
    """
    path = Path(path)
    try:
        data = load_versioned(path, LATENT_SPACE_FORMAT, LATENT_SPACE_VERSION, "latent space",
                              map_location)
    except ValueError as err:
        data = None
        try:
            checkpoint = load_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION,
                                        "checkpoint", map_location)
        except ValueError:
            raise err from None
        data = checkpoint.get("latent_space")
        if data is None:
            raise ValueError(
                f"checkpoint {path} holds no latent space (not a GPLVM fit)"
            ) from None
    for key in ("model", "state_dict", "checksum", "metadata"):
        if key not in data:
            raise ValueError(f"latent space file {path} lacks its {key!r} entry")
    settings, state_dict = data["model"], data["state_dict"]
    try:
        intact = checksum(settings, state_dict) == data["checksum"]
    except (TypeError, ValueError, AttributeError, RecursionError) as err:
        # Settings that are not JSON (or nested beyond any config) or state entries that
        # are not tensors: not a file this library wrote.
        raise ValueError(f"latent space file {path} is corrupt: its settings and state do "
                         f"not checksum ({type(err).__name__})") from None
    if not intact:
        raise ValueError(f"latent space file {path} is corrupt: its checksum does not match")
    try:
        dtype = _DTYPES[settings["dtype"]]
        Y = state_dict["Y"] * state_dict["data_scale"] + state_dict["data_mean"]
        latent_dim = int(settings["latent_dim"])
        back_constraint = settings["back_constraint"]
        cls = _model_class(settings["_target_"])
        options = dict(settings.get("options", {}))  # sparse models: M, approximation, ...
        if issubclass(cls, SparseGPLVM):
            # Distinct placeholder inducing inputs: K_uu stays well conditioned until the
            # state is loaded.
            options["inducing_init"] = torch.arange(
                options["num_inducing"], dtype=dtype, device=Y.device
            )[:, None].expand(-1, latent_dim)
        model = cls(
            Y,
            latent_dim,
            # Placeholders: every value below is overwritten by load_state_dict.
            Z_init=torch.zeros(Y.shape[0], latent_dim, dtype=dtype, device=Y.device),
            signal_variance=1.0,
            lengthscale=1.0,
            noise_variance=1.0,
            min_noise_variance=0.0,
            prior=[_component(c, LatentPrior, "model.prior") for c in settings["prior"]],
            back_constraint=None
            if back_constraint is None
            else _component(back_constraint, BackConstraint, "model.back_constraint"),
            sequence_lengths=settings["sequence_lengths"],
            scale_data=settings["scale_data"],
            dtype=dtype,
            **options,
        )
        model.load_state_dict(state_dict, strict=True)
    except (KeyError, TypeError, RuntimeError) as err:
        raise ValueError(
            f"latent space file {path} is inconsistent (settings vs. state): "
            f"{type(err).__name__}: {err}"
        ) from err
    model.metadata = data["metadata"]
    return model


def robot_metadata(robot: Robot, punches: Any = None) -> dict[str, Any]:
    """The export metadata that rebuild ``robot`` (and, for motion capture, the skeleton and
    the map from the data's columns to it): ``robot``, ``urdf``, ``end_effector`` and, given
    a :class:`~motionlatent.data.PunchSet`, ``skeleton``."""
    out: dict[str, Any] = {"robot": robot.name, "urdf": robot.urdf_text,
                           "end_effector": robot.end_effector}
    if punches is not None:
        out["skeleton"] = {**punches.skeleton.to_dict(), **punches.joint_map()}
    return out


class TaskSpace:
    """Joint data of an exported latent space -> the robot's joints -> task space.

    Built from an export's metadata (:meth:`from_latent_space`), so a generated movement
    reaches task space (and, for motion capture, a BVH file) without the training setup.
    For robots the latent space's data *are* the joint angles; for a skeleton they are the
    kept BVH channels, scattered into the skeleton's ``q`` and cut to the chain from the root
    to the hand.

    Attributes:
        robot: the :class:`Robot` (from the stored URDF text, else by name).
        skeleton: the :class:`~motionlatent.data.Skeleton`, or ``None`` for robots.
    """

    def __init__(self, robot: Robot, skeleton: Any = None,
                 joint_map: dict[str, Any] | None = None) -> None:
        self.robot = robot
        self.skeleton = skeleton
        self._index = self._template = None
        if skeleton is not None:
            if joint_map is None:
                raise ValueError("a skeleton's TaskSpace needs its joint_map (q_index, "
                                 "q_template)")
            self._index = torch.as_tensor(joint_map["q_index"], dtype=torch.long)
            self._template = torch.as_tensor(joint_map["q_template"], dtype=torch.float64)

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any]) -> TaskSpace:
        """Rebuild from export metadata (see the module docstring).

        Raises:
            ValueError: if the metadata name no robot (neither ``urdf`` nor ``robot``).
        """
        skeleton = None
        if metadata.get("skeleton") is not None:
            from motionlatent.data.skeleton import Skeleton

            skeleton = Skeleton.from_dict(metadata["skeleton"])
        if metadata.get("urdf"):
            robot = Robot.from_urdf_string(metadata["urdf"],
                                           end_effector=metadata.get("end_effector"),
                                           name=metadata.get("robot"))
        elif skeleton is not None:
            robot = skeleton.robot
        elif metadata.get("robot"):
            robot = Robot.load(metadata["robot"])
        else:
            raise ValueError("the latent space's metadata name no robot: export it with "
                             "metadata=robot_metadata(robot) (or at least {'robot': name})")
        return cls(robot, skeleton, metadata.get("skeleton"))

    @classmethod
    def from_latent_space(cls, space: GPLVM) -> TaskSpace:
        """Rebuild from a loaded latent space's ``metadata``."""
        return cls.from_metadata(getattr(space, "metadata", None) or {})

    def to_q(self, Y: torch.Tensor) -> torch.Tensor:
        """The robot's joint vector ``(..., robot.dof)`` of data ``Y (..., D)``."""
        if self.skeleton is None:
            return Y
        if Y.shape[-1] != len(self._index):
            raise ValueError(f"Y must have {len(self._index)} columns (the kept channels), "
                             f"got shape {tuple(Y.shape)}")
        template = self._template.to(dtype=Y.dtype, device=Y.device).expand(*Y.shape[:-1], -1)
        q = template.scatter(-1, self._index.to(Y.device).expand(*Y.shape[:-1], -1), Y)
        return self.skeleton.robot_q(q)

    def fk(self, Y: torch.Tensor) -> torch.Tensor:
        """End-effector positions ``(..., 3)`` in metres of data ``Y (..., D)``."""
        return self.robot.fk(self.to_q(Y))

    def write_bvh(self, Y: torch.Tensor, path: str | Path) -> Path:
        """Write a movement ``Y (T, D)`` of a skeleton's latent space as a BVH file.

        Raises:
            ValueError: for a robot's latent space (no skeleton to animate).
        """
        if self.skeleton is None:
            raise ValueError(f"{self.robot.name} is a robot, not a skeleton: no BVH to write")
        from motionlatent.data.bvh import write_bvh

        template = self._template.to(Y.dtype).expand(*Y.shape[:-1], -1)
        q = template.scatter(-1, self._index.expand(*Y.shape[:-1], -1), Y.detach().cpu())
        motion = self.skeleton.q_to_bvh_motion(q)
        return write_bvh(self.skeleton.bvh.with_motion(motion), path)


def load_robot(space: GPLVM) -> Robot:
    """The robot a latent space was learnt for, rebuilt from its export metadata (the stored
    URDF text; exports without it: ``Robot.load(metadata["robot"])``)."""
    return TaskSpace.from_latent_space(space).robot
