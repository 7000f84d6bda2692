"""A new movement from an exported latent space, without the training setup.

``generate(space, ...)`` takes a loaded latent space (``load_latent_space``), fits a DMP to
one of its training movements' latent paths, modulates it (discrete: a new start and/or goal;
periodic: a new amplitude and/or baseline; either: a temporal scale), rolls it out, and maps
the result to joint space (GPLVM mean) and task space (the robot or skeleton stored in the
export, :class:`~motionlatent.export.TaskSpace`). ``GeneratedMovement.write`` saves it as
CSV files (and BVH for skeletons); ``motionlatent generate latent_space.pt ...`` is the
command line.

The policy is the one the export's run used (``metadata["config"]["policy"]``, a
``DiscreteDMP`` or ``PeriodicDMP``), else the library's default
(``pipeline.default_policy``: the similarity ``DiscreteDMP``, or with ``periodic=True`` the
smooth ``PeriodicDMP``); the sample spacing is
``metadata["dt"]`` (else 1), and the movements are ``metadata["movement_lengths"]`` (else
the GPLVM's ``sequence_lengths``).
"""

from __future__ import annotations

import io
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from motionlatent import devices
from motionlatent._io import write_text
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.export import TaskSpace
from motionlatent.gplvm import GPLVM
from motionlatent.pipeline import decode, default_policy

__all__ = ["GeneratedMovement", "generate", "movement_latents"]

log = logging.getLogger(__name__)

_POLICIES = {"motionlatent.dmp.DiscreteDMP": DiscreteDMP,
             "motionlatent.dmp.PeriodicDMP": PeriodicDMP}


@dataclass
class GeneratedMovement:
    """A generated movement in every space.

    Attributes:
        Z: ``(T, q)`` latent path.
        Y: ``(T, D)`` the GPLVM's mean in its data space (joint angles; for a skeleton the
            kept BVH channels).
        q: ``(T, dof)`` the robot's joints (radians, metres for prismatic joints).
        x: ``(T, 3)`` end-effector (hand) positions, metres.
        dt: sample spacing, s.
        task_space: the robot (and skeleton) it was decoded with.
    """

    Z: torch.Tensor
    Y: torch.Tensor
    q: torch.Tensor
    x: torch.Tensor
    dt: float
    task_space: TaskSpace

    def write(self, directory: str | Path, name: str = "generated") -> list[Path]:
        """Write ``<name>_latent.csv``, ``<name>_joint.csv`` (the robot's joints),
        ``<name>_task.csv`` (metres) and, for a skeleton, ``<name>.bvh``; returns the paths.
        Each CSV has a header and a time column ``t`` in seconds."""
        directory = Path(directory)
        t = torch.arange(len(self.Z), dtype=torch.float64, device="cpu") * self.dt
        robot = self.task_space.robot
        tables = {
            "latent": (self.Z, [f"z{k}" for k in range(self.Z.shape[1])]),
            "joint": (self.q, list(robot.joint_names)),
            "task": (self.x, ["x_m", "y_m", "z_m"]),
        }
        paths = [write_text(directory / f"{name}_{kind}.csv", _csv(t, values, columns))
                 for kind, (values, columns) in tables.items()]
        if self.task_space.skeleton is not None:
            paths.append(self.task_space.write_bvh(self.Y, directory / f"{name}.bvh"))
        return paths


def _csv(t: torch.Tensor, values: torch.Tensor, columns: Sequence[str]) -> str:
    buffer = io.StringIO()
    table = np.column_stack([t.numpy(), values.detach().cpu().double().numpy()])
    np.savetxt(buffer, table, delimiter=",", header=",".join(["t_s", *columns]), comments="",
               fmt="%.17g")
    return buffer.getvalue()


def movement_latents(space: GPLVM) -> list[torch.Tensor]:
    """The latent path of every training movement (``metadata["movement_lengths"]``, else
    ``sequence_lengths``).

    Raises:
        ValueError: if the latent space records no movements.
    """
    lengths = (getattr(space, "metadata", None) or {}).get("movement_lengths") or (
        space.sequence_lengths)
    if not lengths or sum(lengths) != space.num_data:
        raise ValueError(
            f"the latent space records no movements (movement_lengths {lengths!r} for "
            f"{space.num_data} points): export it with metadata['movement_lengths'] or fit "
            "it with sequence_lengths"
        )
    return list(space.Z.detach().split(list(lengths)))


def _policy(metadata: dict[str, Any], periodic: bool | None) -> DiscreteDMP | PeriodicDMP:
    """The export run's policy (whitelisted classes, plain arguments), else
    ``default_policy`` of the asked form."""
    config = ((metadata.get("config") or {}).get("policy")) or {}
    cls = _POLICIES.get(config.get("_target_", ""))
    if cls is not None and (periodic is None or periodic == (cls is PeriodicDMP)):
        return cls(**{k: v for k, v in config.items() if not k.startswith("_")})
    return default_policy(bool(periodic))


def _latent_point(value: Any, like: torch.Tensor, name: str) -> torch.Tensor:
    point = torch.as_tensor(value, dtype=like.dtype, device=like.device).reshape(-1)
    if point.shape != like.shape:
        raise ValueError(f"{name} must have {like.numel()} latent coordinates, got "
                         f"{point.numel()}: {value!r}")
    return point


def generate(
    space: GPLVM,
    *,
    movement: int = 0,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
    goal_offset: Sequence[float] | None = None,
    amplitude: float | None = None,
    baseline: Sequence[float] | None = None,
    tau: float = 1.0,
    num_steps: int | None = None,
    periodic: bool | None = None,
    device: torch.device | str | None = None,
) -> GeneratedMovement:
    """A new movement of the latent space's class (see the module docstring).

    Args:
        space: a loaded latent space (``load_latent_space``) with its export metadata.
        movement: index of the training movement whose latent path the DMP is fitted to.
        start: discrete: new latent start ``(q,)`` (default: the movement's).
        goal: discrete: new latent goal ``(q,)``.
        goal_offset: discrete: added to the movement's latent goal (instead of ``goal``).
        amplitude: periodic: amplitude relative to the demonstration's.
        baseline: periodic: new latent centre ``(q,)``.
        tau: temporal scale (2: half speed, twice the samples by default).
        num_steps: samples to roll out (default: the movement's, times ``tau``).
        periodic: force the policy's form (default: the export run's policy).
        device: fit and roll out the DMP, decode and run FK there (``space`` is moved there
            for the call and back); the movement comes back on the CPU. ``None``: the
            ``devices.using`` block's, else where ``space`` is.

    Raises:
        ValueError: on a bad movement index, options of the other policy form, or latent
            points of the wrong size.
    """
    target = devices.requested(device)
    if target is None:
        return _generate(space, movement, start, goal, goal_offset, amplitude, baseline, tau,
                         num_steps, periodic)
    home = space.Y.device
    space.to(target)
    try:
        made = _generate(space, movement, start, goal, goal_offset, amplitude, baseline, tau,
                         num_steps, periodic)
    finally:
        space.to(home)
    return GeneratedMovement(Z=made.Z.cpu(), Y=made.Y.cpu(), q=made.q.cpu(), x=made.x.cpu(),
                             dt=made.dt, task_space=made.task_space)


def _generate(space: GPLVM, movement: int, start: Sequence[float] | None,
              goal: Sequence[float] | None, goal_offset: Sequence[float] | None,
              amplitude: float | None, baseline: Sequence[float] | None, tau: float,
              num_steps: int | None, periodic: bool | None) -> GeneratedMovement:
    metadata = getattr(space, "metadata", None) or {}
    paths = movement_latents(space)
    if not 0 <= movement < len(paths):
        raise ValueError(f"movement must be in [0, {len(paths)}), got {movement}")
    demo = paths[movement]
    dt = float(metadata.get("dt", 1.0))
    policy = _policy(metadata, periodic)
    policy.fit(demo[None], dt=dt)
    if isinstance(policy, PeriodicDMP):
        if start is not None or goal is not None or goal_offset is not None:
            raise ValueError("a periodic policy takes amplitude / baseline, not start / goal")
        options: dict[str, Any] = {"tau": tau}
        if amplitude is not None:
            options["A"] = float(amplitude)
        if baseline is not None:
            options["z_m"] = _latent_point(baseline, demo[0], "baseline")[None]
    else:
        if amplitude is not None or baseline is not None:
            raise ValueError("a discrete policy takes start / goal, not amplitude / baseline")
        if goal is not None and goal_offset is not None:
            raise ValueError("give goal or goal_offset, not both")
        options = {"tau": tau}
        if start is not None:
            options["z0"] = _latent_point(start, demo[0], "start")[None]
        if goal is not None:
            options["g"] = _latent_point(goal, demo[-1], "goal")[None]
        elif goal_offset is not None:
            options["g"] = (demo[-1] + _latent_point(goal_offset, demo[-1], "goal_offset"))[None]
    steps = num_steps if num_steps is not None else round(len(demo) * tau)
    with torch.no_grad():
        Z = policy.modulate(**options).rollout(num_steps=steps)[0][0].detach()
        Y = decode(space, Z)
        task_space = TaskSpace.from_latent_space(space)
        q = task_space.to_q(Y)
        x = task_space.robot.fk(q)
    log.info("generated %d samples from movement %d of %s (%s, %s)", len(Z), movement,
             metadata.get("robot", "?"), type(policy).__name__, options)
    return GeneratedMovement(Z=Z, Y=Y, q=q, x=x, dt=dt, task_space=task_space)
