"""The seven steps of the method (METHOD.md, Fig. 1) as stage functions and one runner.

1. ``solve_ik``: task-space demonstrations ``x (M, T, 3)`` -> joint trajectories ``q (M, T, J)``.
2. ``fit_latent_space``: a GPLVM on the joint data of the training movements -> latents.
3. ``fit_policy``: one DMP per latent dimension fitted to a representative latent trajectory.
4. ``modulation_targets`` / ``interpolation_target``: CP parameters for the other movements
   (start/goal for discrete CPs, amplitude/baseline for periodic ones) and for a new movement
   between two neighbours.
5. ``rollout`` of the modulated policies -> new latent trajectories.
6. ``decode``: GPLVM posterior mean, latent -> joint space.
7. ``Robot.fk``: joint -> task space.

``run_pipeline`` chains them, evaluates nMSE (``motionlatent.evaluation``) in latent, joint
and task space and returns a ``PipelineResult`` holding every intermediate tensor.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch

from motionlatent.data.synthetic import GridDataset, TrajectoryDataset
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.evaluation import NMSE_NORMALISER, NMSE_UNITS, nmse, nmse_normaliser, summarise
from motionlatent.gplvm import GPLVM
from motionlatent.kinematics import Robot

__all__ = [
    "GridResult",
    "PipelineResult",
    "decode",
    "grid_topology",
    "run_grid",
    "run_pipeline",
    "solve_ik",
]

log = logging.getLogger(__name__)

COLUMNS = ("reconstruction", "fitted", "modulated", "interpolated")
SPACES = ("latent", "joint", "task")


def solve_ik(
    robot: Robot, x: torch.Tensor, *, trajectory: bool, **ik_options: Any
) -> torch.Tensor:
    """Joint positions for task-space positions ``x (..., 3)`` (trajectories ``(M, T, 3)``).

    Raises:
        RuntimeError: if any target is not reached (with the count and the worst residual):
            an experiment on partly unreachable data would report meaningless errors.
    """
    result = robot.ik(x, trajectory=trajectory, **ik_options)
    if not bool(result.converged.all()):
        failed = int((~result.converged).sum())
        raise RuntimeError(
            f"IK failed for {failed} of {result.converged.numel()} targets of {robot.name} "
            f"(worst residual {float(result.residual.max()):.3g} m): move the data set into the "
            "reachable workspace (dataset.centre / dataset.scale)"
        )
    log.info("IK: %d targets, max residual %.2e m", result.converged.numel(),
             float(result.residual.max()))
    return result.q


def decode(model: GPLVM, Z: torch.Tensor) -> torch.Tensor:
    """GPLVM posterior mean in data units for latents ``Z (..., T, q)`` -> ``(..., T, D)``."""
    flat = Z.reshape(-1, Z.shape[-1])
    mean, _ = model.predict(flat)
    return mean.reshape(*Z.shape[:-1], mean.shape[-1])


@dataclass
class PipelineResult:
    """Every intermediate of one run of the seven steps.

    Movement indices refer to the data set's movements ``0..M-1``. Latent trajectories are
    ``(T, q)``; stacked ones ``(K, T, q)`` follow the order of ``modulated``.
    """

    dataset: TrajectoryDataset
    q: torch.Tensor  # (M, T, J) IK of the demonstrations
    train: list[int]
    representative: int
    held_out: int
    neighbours: tuple[int, int]
    modulated: list[int]
    model: GPLVM
    Z: torch.Tensor  # (M, T, q) training latents; the held-out movement's are projected
    policy: DiscreteDMP | PeriodicDMP  # fitted to Z[representative]
    Z_fitted: torch.Tensor  # (T, q)
    Z_modulated: torch.Tensor  # (K, T, q)
    Z_interpolated: torch.Tensor  # (T, q)
    q_reconstructed: torch.Tensor  # (M_train, T, J) GPLVM mean at the training latents
    q_fitted: torch.Tensor
    q_modulated: torch.Tensor
    q_interpolated: torch.Tensor
    x_reconstructed: torch.Tensor
    x_fitted: torch.Tensor
    x_modulated: torch.Tensor
    x_interpolated: torch.Tensor
    errors: dict[str, dict[str, torch.Tensor | None]] = field(default_factory=dict)

    def metrics(self) -> dict[str, Any]:
        """``{column: {space: {"mean", "std"}}}`` in units of 1e-3, plus units and normaliser."""
        out: dict[str, Any] = {
            column: {space: summarise(self.errors[column][space]) for space in SPACES}
            for column in COLUMNS
        }
        out["units"] = "1e-3 (nMSE)"
        out["nmse_normaliser"] = NMSE_NORMALISER
        out["per_movement"] = {
            column: {space: None if e is None else (e / NMSE_UNITS).tolist()
                     for space, e in spaces.items()}
            for column, spaces in self.errors.items()
        }
        out["movements"] = {"representative": self.representative, "held_out": self.held_out,
                            "neighbours": list(self.neighbours), "modulated": self.modulated}
        out["policy"] = type(self.policy).__name__ + (
            f"(scale_forcing={self.policy.scale_forcing})"
            if isinstance(self.policy, DiscreteDMP)
            else ""
        )
        out["noise_variance"] = float(self.model.noise_variance)
        return out


def _neighbours(held_out: int, num_movements: int) -> tuple[int, int]:
    if not 0 < held_out < num_movements - 1:
        raise ValueError(
            f"held_out must be an interior movement (it is interpolated between its two "
            f"neighbours): need 0 < held_out < {num_movements - 1}, got {held_out}"
        )
    return held_out - 1, held_out + 1


def run_pipeline(
    robot: Robot,
    dataset: TrajectoryDataset,
    *,
    fit_model: Callable[..., GPLVM],
    policy: DiscreteDMP | PeriodicDMP,
    representative: int,
    held_out: int,
    interpolate_in_task_space: bool = True,
    ik_options: dict[str, Any] | None = None,
) -> PipelineResult:
    """Run the seven steps on ``dataset`` and evaluate them.

    Args:
        robot: the robot whose IK/FK connect task and joint space.
        dataset: ``M`` movements ``(M, T, 3)``; discrete reaches or periodic figure-8s.
        fit_model: ``fit_model(Y, sequence_lengths=[...]) -> GPLVM`` (e.g. a partial of
            ``motionlatent.fit_latent_space``); called on the training movements' joint data.
        policy: an unfitted DMP whose form matches ``dataset.periodic``.
        representative: index of the movement the CP is fitted to.
        held_out: index of the movement left out of GPLVM training and compared with the
            movement interpolated between its neighbours ``held_out - 1`` and ``held_out + 1``.
        interpolate_in_task_space: discrete CPs only. True: the new movement's start and goal
            are the neighbours' task-space starts and goals averaged, mapped to latent space by
            IK and ``GPLVM.project`` (a user asks for a reach between two task points). False:
            the neighbours' latent starts and goals are averaged (the paper's reading).
        ik_options: keyword arguments for ``Robot.ik`` (orientation, weights, ...).
    """
    periodic = isinstance(policy, PeriodicDMP)
    if periodic != dataset.periodic:
        raise ValueError(
            f"policy {type(policy).__name__} does not match the data set {dataset.name!r} "
            f"({'periodic' if dataset.periodic else 'discrete'} movements)"
        )
    num_movements = dataset.x.shape[0]
    for name, index in (("representative", representative), ("held_out", held_out)):
        if not 0 <= index < num_movements:
            raise ValueError(f"{name} must be in [0, {num_movements}), got {index}")
    if representative == held_out:
        raise ValueError("representative and held_out must be different movements")
    neighbours = _neighbours(held_out, num_movements)
    ik_options = dict(ik_options or {})

    # 1. IK of every demonstration, warm-started along each trajectory.
    q = solve_ik(robot, dataset.x, trajectory=True, **ik_options)
    num_steps = q.shape[1]

    # 2. GPLVM on the training movements (the held-out one is never seen).
    train = [m for m in range(num_movements) if m != held_out]
    Y = q[train].reshape(-1, q.shape[-1])
    model = fit_model(Y, sequence_lengths=[num_steps] * len(train))
    with torch.no_grad():
        Z_train = model.Z.detach().reshape(len(train), num_steps, -1)
    Z = torch.empty(num_movements, num_steps, Z_train.shape[-1], dtype=Z_train.dtype)
    Z[train] = Z_train
    Z[held_out] = model.project(q[held_out]).detach()

    # 3. CP fitted to the representative latent trajectory.
    policy = policy.fit(Z[representative][None], dt=dataset.dt)
    Z_fitted = policy.rollout()[0][0].detach()

    # 4.-5. Modulate to every other training movement, and interpolate the held-out one.
    modulated = [m for m in train if m != representative]
    targets = Z[modulated]
    if periodic:
        amplitude, baseline = policy.estimate_modulation(targets)
        Z_modulated = policy.modulate(A=amplitude, z_m=baseline).rollout()[0].detach()
        nb_A, nb_zm = policy.estimate_modulation(Z[list(neighbours)])
        Z_interpolated = (
            policy.modulate(A=nb_A.mean(0, keepdim=True), z_m=nb_zm.mean(0, keepdim=True))
            .rollout()[0][0]
            .detach()
        )
    else:
        Z_modulated = policy.modulate(z0=targets[:, 0], g=targets[:, -1]).rollout()[0].detach()
        if interpolate_in_task_space:
            ends = dataset.x[list(neighbours)][:, [0, -1]].mean(dim=0)  # (2, 3) start, goal
            q_ends = solve_ik(robot, ends, trajectory=False, q0=q[list(neighbours)][:, [0, -1]]
                              .mean(dim=0), **ik_options)
            z_ends = model.project(q_ends).detach()
        else:
            z_ends = Z[list(neighbours)][:, [0, -1]].mean(dim=0)
        Z_interpolated = (
            policy.modulate(z0=z_ends[:1], g=z_ends[1:]).rollout()[0][0].detach()
        )

    # 6.-7. Back to joint space (GPLVM mean) and task space (FK).
    with torch.no_grad():
        q_reconstructed = decode(model, Z_train)
        q_fitted, q_modulated, q_interpolated = (
            decode(model, Z_fitted), decode(model, Z_modulated), decode(model, Z_interpolated)
        )
        x_all = [robot.fk(v) for v in (q_reconstructed, q_fitted, q_modulated, q_interpolated)]

    result = PipelineResult(
        dataset=dataset, q=q, train=train, representative=representative, held_out=held_out,
        neighbours=neighbours, modulated=modulated, model=model, Z=Z, policy=policy,
        Z_fitted=Z_fitted, Z_modulated=Z_modulated, Z_interpolated=Z_interpolated,
        q_reconstructed=q_reconstructed, q_fitted=q_fitted, q_modulated=q_modulated,
        q_interpolated=q_interpolated, x_reconstructed=x_all[0], x_fitted=x_all[1],
        x_modulated=x_all[2], x_interpolated=x_all[3],
    )
    result.errors = _evaluate(result)
    return result


def _evaluate(r: PipelineResult) -> dict[str, dict[str, torch.Tensor | None]]:
    """Per-movement nMSEs ``{column: {space: (K,) or None}}``."""
    norm = {
        "latent": nmse_normaliser(r.Z[r.train]),
        "joint": nmse_normaliser(r.q),
        "task": nmse_normaliser(r.dataset.x),
    }
    data = {"latent": r.Z, "joint": r.q, "task": r.dataset.x}
    generated = {
        "reconstruction": (r.train, {"latent": None, "joint": r.q_reconstructed,
                                     "task": r.x_reconstructed}),
        "fitted": ([r.representative], {"latent": r.Z_fitted[None], "joint": r.q_fitted[None],
                                        "task": r.x_fitted[None]}),
        "modulated": (r.modulated, {"latent": r.Z_modulated, "joint": r.q_modulated,
                                    "task": r.x_modulated}),
        # The held-out movement's latents are only a projection, not data: no latent error
        # for the interpolated column (as in the paper's Table 2).
        "interpolated": ([r.held_out], {"latent": None, "joint": r.q_interpolated[None],
                                        "task": r.x_interpolated[None]}),
    }
    errors: dict[str, dict[str, torch.Tensor | None]] = {}
    for column, (index, preds) in generated.items():
        errors[column] = {
            space: None if pred is None else nmse(pred, data[space][index], norm[space])
            for space, pred in preds.items()
        }
    return errors


@dataclass
class GridResult:
    """A latent space learnt from the IK of a task-space grid (the paper's Fig. 2)."""

    dataset: GridDataset
    q: torch.Tensor  # (N, J)
    model: GPLVM
    Z: torch.Tensor  # (N, q)
    q_reconstructed: torch.Tensor
    x_reconstructed: torch.Tensor
    topology: dict[str, float]

    def metrics(self) -> dict[str, Any]:
        """Reconstruction nMSE (1e-3) in joint and task space and the grid topology figures."""
        norm_q, norm_x = nmse_normaliser(self.q), nmse_normaliser(self.dataset.x)
        recon = {
            "latent": summarise(None),
            "joint": summarise(nmse(self.q_reconstructed[:, None], self.q[:, None], norm_q)),
            "task": summarise(
                nmse(self.x_reconstructed[:, None], self.dataset.x[:, None], norm_x)
            ),
        }
        return {
            "reconstruction": recon,
            "topology": self.topology,
            "units": "1e-3 (nMSE)",
            "nmse_normaliser": NMSE_NORMALISER,
            "noise_variance": float(self.model.noise_variance),
        }


def grid_topology(Z: torch.Tensor, shape: tuple[int, int]) -> dict[str, float]:
    """How well latents ``Z (rows * cols, 2)`` keep a grid's topology.

    Returns:
        ``neighbour_preservation``: fraction of grid neighbours (4-neighbourhood) that are
        among each point's ``k`` nearest latent points (k = its number of grid neighbours);
        ``fold_free``: fraction of grid cells whose latent quadrilateral has the orientation
        of the majority (1.0 means no folds).
    """
    rows, cols = shape
    if Z.shape != (rows * cols, 2):
        raise ValueError(f"Z must have shape ({rows * cols}, 2), got {tuple(Z.shape)}")
    index = torch.arange(rows * cols).reshape(rows, cols)
    pairs = torch.cat([
        torch.stack([index[:, :-1].reshape(-1), index[:, 1:].reshape(-1)], dim=-1),
        torch.stack([index[:-1].reshape(-1), index[1:].reshape(-1)], dim=-1),
    ])
    pairs = torch.cat([pairs, pairs.flip(-1)])
    dist = torch.cdist(Z, Z)
    dist.fill_diagonal_(float("inf"))
    degree = torch.bincount(pairs[:, 0], minlength=rows * cols)
    rank = dist.argsort(dim=1).argsort(dim=1)  # rank[i, j]: position of j among i's neighbours
    kept = rank[pairs[:, 0], pairs[:, 1]] < degree[pairs[:, 0]]
    a, b = Z[index[:-1, :-1]], Z[index[:-1, 1:]]
    c, d = Z[index[1:, 1:]], Z[index[1:, :-1]]
    # Signed area of each cell's quadrilateral (shoelace formula).
    quad = torch.stack([a, b, c, d], dim=0)
    nxt = quad.roll(-1, dims=0)
    area = 0.5 * (quad[..., 0] * nxt[..., 1] - nxt[..., 0] * quad[..., 1]).sum(dim=0)
    majority = torch.sign(area.sum())
    return {
        "neighbour_preservation": float(kept.double().mean()),
        "fold_free": float((torch.sign(area) == majority).double().mean()),
    }


def run_grid(
    robot: Robot,
    dataset: GridDataset,
    *,
    fit_model: Callable[..., GPLVM],
    ik_options: dict[str, Any] | None = None,
) -> GridResult:
    """IK of a task-space grid, a GPLVM on the joint data, and its reconstruction/topology."""
    q = solve_ik(robot, dataset.x, trajectory=False, **dict(ik_options or {}))
    model = fit_model(q)
    Z = model.Z.detach()
    with torch.no_grad():
        q_rec = model.reconstruct()
        x_rec = robot.fk(q_rec)
    return GridResult(
        dataset=dataset, q=q, model=model, Z=Z, q_reconstructed=q_rec, x_reconstructed=x_rec,
        topology=grid_topology(Z, dataset.shape),
    )
