r"""Batched inverse kinematics: damped least squares with exact redundancy resolution.

For each target x (a position, optionally with an end-effector rotation R) the solver
returns the constrained minimiser of the paper's redundancy criterion

    minimise   f(q) = 1/2 (q - q*)^T W (q - q*)
    subject to k(q) = x   (and R(q) = R when the orientation is constrained),
               lower <= q <= upper,

with q* the default pose and W a positive diagonal weight. Where the task fixes every joint
(a 6-DOF pose for a 6R arm) f only breaks the 2*pi ties.

Algorithm (all targets at once, float64). In scaled joints u = W^{1/2} q the criterion is
1/2 ||u - u*||^2 and the task Jacobian is A = J W^{-1/2}. Each iteration takes

- a Levenberg-Marquardt (damped least-squares) task step
  du_t = A^T (A A^T + mu I)^+ e  on the task error e = [x - p(q); log(R R(q)^T)];
- where the task leaves joints free (rank A < dof), a Newton step on the self-motion
  manifold: with the projector P = I - A^T (A A^T)^+ A onto the null space of A, the
  least-squares multipliers nu = -(A A^T)^+ A g of the gradient g = u - u* and the
  Lagrangian Hessian B = I + sum_k nu_k d^2 p_k / du^2 (exact position second derivatives
  from the Jacobian's columns, :func:`position_hessian`), solve
  (P B P + I - P) z = -P (g + B du_t) and step du_n = P z (falling back to the gradient
  step -P g where P B P is not positive definite on the null space). The curvature of
  orientation rows is left out of B, so a redundant arm with an orientation task converges
  linearly rather than quadratically in the null space.

Step acceptance (per target): without redundancy the step q + W^{-1/2} (du_t + du_n) is
accepted when ||e||^2 does not grow. With redundancy it is accepted when it lowers the
exact-penalty merit f + rho ||e|| (rho twice the norm of the step's QP multipliers, never
decreasing) or cuts the KKT residual ||e||^2 + ||P g||^2 by 1 % (near the solution the
Newton step raises ||e|| at second order, which the penalty merit alone would reject: the
Maratos effect). A rejected step is retried with 4x damping and a 4x smaller null-space trust
radius; after an accepted one the damping shrinks 3x (it starts at the task error, at most
1e-3, relative to trace(A A^T) / m). An attempt ends when it converges or after 10
iterations without 1 % progress. At a fixed point e = 0 and P g = 0, i.e. W (q - q*) lies in
the row space of J: the KKT conditions of the problem above. A solution counts as converged
when the position error, the orientation error and ||P g|| are below ``tol``, the reduced
Hessian is positive definite (a minimum, not a maximum, along the self-motion manifold), q
lies within the joint limits and, for arms with an
:class:`~motionlatent.kinematics.branch.ArmBranch`, on the requested branch.

Joint limits: the iterations ignore them, because revolute joints are periodic and a task
that fixes every joint has one solution per branch up to 2*pi shifts, which a clipped path
could not reach around a limit. Each solution is shifted by multiples of 2*pi towards q*
(trajectory mode: towards the previous point) into the limits and rejected if it cannot be.
The optimality test is the equality-constrained one, so a target whose minimiser would put a
joint beyond its limit is reported as not converged. Configurations returned for failed
targets are clipped to the limits, with the residuals they actually have.

Branches (PUMA-type arms): steps that would leave the requested shoulder/elbow branch are
rejected (they would cross a singularity); an iterate that crosses the wrist singularity is
replaced by its wrist flip (q4 + pi, -q5, q6 + pi), which reaches the same pose on the
requested wrist branch.

Seeding: from ``q0`` (default: the default pose q*). For a branch-constrained arm the first
seed comes from tables of on-branch configurations (joints 1-3 nearest in wrist-centre
position, joints 4-6 nearest in relative rotation, see ``_seeds``; drawn once per solver
family, branch and device), and targets that fail are
retried from the next-nearest entries and finally from q* (``num_seeds`` attempts in all). In
trajectory mode point t starts from the extrapolation 2 q(t-1) - q(t-2) of the previous
solutions and is not reseeded, so the joint path stays on one branch and never jumps by 2*pi.
Redundant solves of long chains run in blocks of targets to bound the memory of the
(B, 3, n, n) Hessians.

References:
    C. W. Wampler, "Manipulator inverse kinematic solutions based on vector formulations and
    damped least-squares methods", IEEE Trans. SMC 16(1), 1986.
    https://doi.org/10.1109/TSMC.1986.4308946
    Y. Nakamura, H. Hanafusa, "Inverse kinematic solutions with singularity robustness for
    robot manipulator control", J. Dyn. Sys., Meas., Control 108(3), 1986.
    https://doi.org/10.1115/1.3143764
    J. Nocedal, S. J. Wright, "Numerical Optimization", 2nd ed., Springer 2006, ch. 18
    (sequential quadratic programming). https://doi.org/10.1007/978-0-387-40065-5
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pytorch_kinematics as pk
import torch

from motionlatent._checks import as_float_tensor
from motionlatent.kinematics.branch import ArmBranch
from motionlatent.kinematics.ik._seeds import SeedTables, nearest_seeds, seed_tables, spin_wrist

if TYPE_CHECKING:
    from motionlatent.kinematics.robot import Robot

__all__ = ["IKResult", "InverseKinematics", "position_hessian", "solve_ik"]

logger = logging.getLogger(__name__)

_DTYPE = torch.float64
_MU_INIT, _MU_MIN, _MU_MAX = 1e-3, 1e-12, 1e8  # damping, relative to trace(A A^T) / m
# (initial damping: the task error in m/rad, clipped to [_MU_MIN, _MU_INIT])
_TRUST_INIT, _TRUST_MIN = 0.5, 1e-9  # null-space step radius in scaled joints (rad)
_PROGRESS, _STALL = 1e-2, 10  # give up after 10 iterations without 1 % progress
_RANK_RTOL = 1e-10  # eigenvalues of A A^T below this fraction of the largest count as zero
_BLOCK_ELEMENTS = 1 << 23  # redundant solves: targets per block * 3 * dof^2 at most


@dataclass
class IKResult:
    """Result of :meth:`InverseKinematics.solve` (and so of ``Robot.ik`` and ``solve_ik``).

    Attributes:
        q: (..., dof) joint solutions in the targets' dtype and device (for targets that did
            not converge: the best attempt).
        converged: (...,) True where the target was reached to tolerance within the joint
            limits, the solution is a (KKT) minimiser of the redundancy criterion and lies on
            the requested branch.
        residual: (...,) position error ||x - k(q)|| in metres (position only, also when the
            orientation is constrained; see ``orientation_residual``).
        orientation_residual: (...,) rotation angle in radians between the target and the
            reached rotation, or None when the orientation was not constrained.
        on_branch: (...,) bool, whether q lies on the requested arm branch, or None when no
            branch was requested.
    """

    q: torch.Tensor
    converged: torch.Tensor
    residual: torch.Tensor
    orientation_residual: torch.Tensor | None
    on_branch: torch.Tensor | None


def position_hessian(jacobian: torch.Tensor, revolute: torch.Tensor) -> torch.Tensor:
    """Second derivatives of the end-effector position of a serial chain.

    For joints a <= b (chain order) the column of joint b, ``v_b``, moves with joint a:
    d v_b / d q_a = z_a x v_b for a revolute joint a (axis z_a), 0 for a prismatic one, and
    d^2 p / (d q_a d q_b) is symmetric in a and b.

    Args:
        jacobian: (..., 6, n) geometric Jacobians (linear rows first).
        revolute: (n,) bool, True for revolute joints.

    Returns:
        (..., 3, n, n) with [..., k, a, b] = d^2 p_k / (d q_a d q_b).
    """
    v, z = jacobian[..., :3, :].transpose(-1, -2), jacobian[..., 3:, :].transpose(-1, -2)
    n = v.shape[-2]
    # cross[..., a, b, :] = z_a x v_b
    cross = torch.linalg.cross(z.unsqueeze(-2).expand(*z.shape[:-1], n, 3),
                               v.unsqueeze(-3).expand(*v.shape[:-2], n, n, 3))
    upper = torch.ones(n, n, dtype=torch.bool, device=v.device).triu()
    upper &= revolute.to(v.device).unsqueeze(-1)
    cross = cross * upper.unsqueeze(-1)
    hess = cross + cross.transpose(-2, -3) * (~torch.eye(n, dtype=torch.bool,
                                                         device=v.device)).unsqueeze(-1)
    return hess.movedim(-1, -3)


@dataclass
class _Problem:
    """Flat float64 tensors of one batched solve (B targets)."""

    robot: Robot
    x: torch.Tensor  # (B, 3)
    rotation: torch.Tensor | None  # (B, 3, 3)
    q_star: torch.Tensor  # (B, n)
    scale: torch.Tensor  # (n,) sqrt of the weights
    lower: torch.Tensor  # (n,)
    upper: torch.Tensor  # (n,)
    redundant: bool
    branch: ArmBranch | None
    tol: float
    max_iters: int
    tables: Callable[[], SeedTables]  # the solver's cached on-branch seed tables

    def subset(self, index: torch.Tensor) -> _Problem:
        return _Problem(self.robot, self.x[index],
                        None if self.rotation is None else self.rotation[index],
                        self.q_star[index], self.scale, self.lower, self.upper, self.redundant,
                        self.branch, self.tol, self.max_iters, self.tables)


def _evaluate(problem: _Problem, q: torch.Tensor) -> dict[str, torch.Tensor]:
    """Task error, scaled Jacobian, null-space quantities and merits at q (B, n)."""
    jac, pose = problem.robot.jacobian_and_pose(q)
    pos_err = problem.x - pose[:, :3, 3]
    if problem.rotation is None:
        err, task_jac = pos_err, jac[:, :3]
        rot_err = torch.zeros_like(pos_err[:, 0])
    else:
        omega = pk.matrix_to_axis_angle(problem.rotation @ pose[:, :3, :3].transpose(-1, -2))
        err, task_jac = torch.cat([pos_err, omega], dim=-1), jac
        rot_err = omega.norm(dim=-1)
    a = task_jac / problem.scale
    out = {"q": q, "jac": jac, "err": err, "a": a, "pos_err": pos_err.norm(dim=-1),
           "rot_err": rot_err}
    kkt = err.square().sum(-1)
    if problem.redundant:
        gram = a @ a.transpose(-1, -2)
        evals, evecs = torch.linalg.eigh(gram)
        keep = evals > _RANK_RTOL * evals[:, -1:].clamp_min(1e-300)
        inv = torch.where(keep, 1.0 / torch.where(keep, evals, 1.0), 0.0)
        pinv = (evecs * inv.unsqueeze(-2)) @ evecs.transpose(-1, -2)
        eye = torch.eye(q.shape[-1], dtype=q.dtype, device=q.device)
        proj = eye - a.transpose(-1, -2) @ pinv @ a
        grad = problem.scale * (q - problem.q_star)
        proj_grad = (proj @ grad.unsqueeze(-1)).squeeze(-1)
        nu = -(pinv @ (a @ grad.unsqueeze(-1))).squeeze(-1)
        hess = position_hessian(jac, problem.robot.joint_is_revolute)
        hess = hess / (problem.scale.unsqueeze(-1) * problem.scale)
        lagr_hess = eye + torch.einsum("bk,bkij->bij", nu[:, :3], hess)
        reduced = proj @ lagr_hess @ proj + eye - proj
        chol, info = torch.linalg.cholesky_ex(reduced)
        out.update(evals=evals, evecs=evecs, keep=keep, proj=proj, grad=grad,
                   proj_grad=proj_grad, lagr_hess=lagr_hess, chol=chol, pd=info == 0,
                   opt=proj_grad.norm(dim=-1))
        kkt = kkt + proj_grad.square().sum(-1)
        out.update(objective=0.5 * grad.square().sum(-1), infeasibility=err.norm(dim=-1))
    out["kkt"] = kkt
    if problem.branch is not None:
        out["on_branch"] = problem.branch.contains(jac)
    return out


def _step(problem: _Problem, ev: dict[str, torch.Tensor], mu: torch.Tensor,
          trust: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Joint step (B, n) from an evaluation, damping mu (B,) and trust radius (B,).

    Also returns, for redundant tasks, the norm (B,) of the step's QP multipliers
    nu = -(A A^T)^+ A (g + B du), which sets the penalty of the merit function.
    """
    a, err = ev["a"], ev["err"]
    damping = mu * a.square().sum((-1, -2)) / a.shape[-2]
    if not problem.redundant:
        normal = a.transpose(-1, -2) @ a
        normal = normal + damping[:, None, None] * torch.eye(a.shape[-1], dtype=a.dtype,
                                                             device=a.device)
        du = torch.linalg.solve(normal, (a.transpose(-1, -2) @ err.unsqueeze(-1))).squeeze(-1)
        return du / problem.scale, None
    evals, evecs = ev["evals"], ev["evecs"]
    coeff = torch.where(ev["keep"], 1.0 / (evals + damping.unsqueeze(-1)), 0.0)
    rhs = (evecs.transpose(-1, -2) @ err.unsqueeze(-1)).squeeze(-1) * coeff
    du = (a.transpose(-1, -2) @ (evecs @ rhs.unsqueeze(-1))).squeeze(-1)
    proj, pd = ev["proj"], ev["pd"].unsqueeze(-1)
    rhs_null = (proj @ (ev["grad"].unsqueeze(-1)
                        + ev["lagr_hess"] @ du.unsqueeze(-1))).squeeze(-1)
    newton = -torch.cholesky_solve(rhs_null.unsqueeze(-1), ev["chol"]).squeeze(-1)
    du_null = (proj @ torch.where(pd, newton, -ev["proj_grad"]).unsqueeze(-1)).squeeze(-1)
    norm = du_null.norm(dim=-1, keepdim=True)
    du = du + du_null * torch.clamp(trust.unsqueeze(-1) / norm.clamp_min(1e-300), max=1.0)
    curvature = torch.where(pd, (ev["lagr_hess"] @ du.unsqueeze(-1)).squeeze(-1), du)
    inv = torch.where(ev["keep"], 1.0 / torch.where(ev["keep"], evals, 1.0), 0.0)
    moved = (evecs.transpose(-1, -2) @ (a @ (ev["grad"] + curvature).unsqueeze(-1))).squeeze(-1)
    return du / problem.scale, (moved * inv).norm(dim=-1)


def _onto_wrist_branch(problem: _Problem, ev: dict[str, torch.Tensor]
                       ) -> dict[str, torch.Tensor]:
    """Replace configurations on the unwanted wrist branch by their wrist flip.

    The flip (q4 + pi, -q5, q6 + pi) reaches the same pose, so an iterate that crosses the
    wrist singularity continues on the requested branch instead of stalling at q5 = 0.
    """
    branch = problem.branch
    if branch is None or branch.wrist_flip is None:
        return ev
    wrist = ArmBranch.indicators(ev["jac"])[:, 2]
    wrong = (wrist > 0) if not branch.wrist_flip else (wrist < 0)
    if not wrong.any():
        return ev
    rows = wrong.nonzero().squeeze(-1)
    flipped = _evaluate(problem.subset(rows), ArmBranch.flip_wrist(ev["q"][rows]))
    _merge(ev, flipped, rows, torch.ones_like(rows, dtype=torch.bool))
    return ev


def _success(problem: _Problem, ev: dict[str, torch.Tensor]) -> torch.Tensor:
    ok = (ev["pos_err"] <= problem.tol) & (ev["rot_err"] <= problem.tol)
    if problem.redundant:
        ok &= (ev["opt"] <= problem.tol) & ev["pd"]
    return ok


def _merge(old: dict[str, torch.Tensor], new: dict[str, torch.Tensor], index: torch.Tensor,
           take: torch.Tensor) -> None:
    """old[key][index[take]] = new[key][take] for every key (in place)."""
    rows = index[take]
    for key, value in new.items():
        old[key][rows] = value[take]


def _iterate(problem: _Problem, q0: torch.Tensor) -> dict[str, torch.Tensor]:
    """Run the damped Newton iterations from q0 (B, n); return the final evaluation."""
    batch = q0.shape[0]
    ev = _onto_wrist_branch(problem, _evaluate(problem, q0))
    # Damp less when the start is already close (warm starts converge in one or two steps).
    mu = ev["err"].norm(dim=-1).clamp(_MU_MIN, _MU_INIT)
    trust = torch.full((batch,), _TRUST_INIT, dtype=_DTYPE, device=q0.device)
    stall = torch.zeros(batch, dtype=torch.long, device=q0.device)
    penalty = torch.zeros(batch, dtype=_DTYPE, device=q0.device)
    active = ~_success(problem, ev)
    for _ in range(problem.max_iters):
        index = active.nonzero().squeeze(-1)
        if index.numel() == 0:
            break
        sub = problem.subset(index)
        cur = {key: value[index] for key, value in ev.items()}
        step, multiplier = _step(sub, cur, mu[index], trust[index])
        trial = _onto_wrist_branch(sub, _evaluate(sub, cur["q"] + step))
        if problem.redundant:
            # Exact-penalty merit f + rho ||e|| with rho above the multipliers' norm: the
            # combined step is a descent direction for it (Nocedal & Wright, sec. 18.3).
            penalty[index] = torch.maximum(penalty[index], 2 * multiplier + 1e-3)
            rho = penalty[index]
            # Near the solution the Newton step raises ||e|| at second order and this merit
            # would reject it (the Maratos effect), so a step that shrinks the KKT residual
            # ||e||^2 + ||P g||^2 by 1 % is accepted too.
            kkt_progress = trial["kkt"] < (1 - _PROGRESS) * cur["kkt"]
            accept = kkt_progress | (trial["objective"] + rho * trial["infeasibility"]
                                     <= cur["objective"] + rho * cur["infeasibility"])
            progress = kkt_progress | (
                trial["objective"] < (1 - _PROGRESS ** 2) * cur["objective"])
        else:
            accept = trial["kkt"] <= cur["kkt"]
            progress = trial["kkt"] < (1 - _PROGRESS) * cur["kkt"]
        if problem.branch is not None:
            # Never leave the requested shoulder/elbow branch: the step would cross a
            # singularity; retry it shorter and more damped instead.
            accept &= trial["on_branch"] | ~cur["on_branch"]
        _merge(ev, trial, index, accept)
        mu[index] = torch.where(accept, mu[index] / 3, mu[index] * 4).clamp(_MU_MIN)
        trust[index] = torch.where(accept, (trust[index] * 2).clamp(max=1.0), trust[index] / 4)
        stall[index] = torch.where(accept & progress, 0, stall[index] + 1)
        done = torch.where(accept, _success(sub, trial), _success(sub, cur))
        stuck = (mu[index] > _MU_MAX) | (trust[index] < _TRUST_MIN) | (stall[index] >= _STALL)
        active[index] = ~(done | stuck)
    return ev


def _attempt(problem: _Problem, q0: torch.Tensor, reference: torch.Tensor
             ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Solve from q0 (B, n); return the final evaluation and the success mask.

    The iterations ignore the joint limits: revolute joints are periodic, and a task that
    fixes every joint has one solution per branch up to 2*pi shifts, which the limits must
    not cut off on the way. The solution is then shifted by multiples of 2*pi towards
    ``reference`` (B, n) and succeeds only if it lies within the limits (and on the branch).
    """
    ev = _iterate(problem, q0)
    ev["q"] = _wrap_towards(ev["q"], reference, problem.lower, problem.upper,
                            problem.robot.joint_is_revolute)
    ok = _success(problem, ev) & ((ev["q"] >= problem.lower) & (ev["q"] <= problem.upper)).all(-1)
    if problem.branch is not None:
        ok &= ev["on_branch"]
    return ev, ok


def _wrap_towards(q: torch.Tensor, reference: torch.Tensor, lower: torch.Tensor,
                  upper: torch.Tensor, revolute: torch.Tensor) -> torch.Tensor:
    """Shift revolute joints by multiples of 2*pi towards ``reference`` within the limits.

    Joints with no representative inside their limits are left as they are.
    """
    two_pi = 2 * math.pi
    turns = torch.round((reference - q) / two_pi)
    best = q
    best_dist = torch.full_like(q, math.inf)
    for shift in (-1.0, 0.0, 1.0):
        cand = q + (turns + shift) * two_pi
        dist = torch.where((cand >= lower) & (cand <= upper), (cand - reference).abs(), math.inf)
        better = dist < best_dist
        best, best_dist = torch.where(better, cand, best), torch.where(better, dist, best_dist)
    return torch.where(revolute.to(q.device), best, q)


def _candidate_seeds(problem: _Problem, q0: torch.Tensor | None, ok: torch.Tensor,
                     best: dict[str, torch.Tensor], num_table: int):
    """Yield (B, n) seeds: q0, then (branch only) table seeds, then q*.

    Table seeds are looked up lazily for the targets still unsolved (``ok`` False): the
    nearest entry first, then (orientation tasks) the best attempt so far with its wrist split
    re-chosen by :func:`spin_wrist`, then the next-nearest entries.
    """
    if q0 is not None:
        yield q0
    if problem.branch is not None and num_table > 0:
        used = 0
        while used < num_table:
            index = (~ok).nonzero().squeeze(-1)
            if used == 1 and problem.rotation is not None:
                full = problem.q_star.clone()
                full[index] = spin_wrist(problem.robot, best["q"][index], problem.x[index],
                                         problem.rotation[index])
                yield full
            count = 1 if used == 0 else num_table
            near = nearest_seeds(problem.robot, problem.tables(), problem.x[index],
                                 None if problem.rotation is None else problem.rotation[index],
                                 problem.q_star[index], count)
            for seed in near[used:]:
                full = problem.q_star.clone()
                full[index] = seed
                yield full
            used = count
    if q0 is None or problem.branch is not None:
        yield problem.q_star


def _solve_points(problem: _Problem, q0: torch.Tensor | None, num_seeds: int
                  ) -> dict[str, torch.Tensor]:
    """Point IK with restarts; returns the best evaluation per target plus ``ok``."""
    batch = problem.x.shape[0]
    ok = torch.zeros(batch, dtype=torch.bool, device=problem.x.device)
    best: dict[str, torch.Tensor] = {}
    num_table = num_seeds - 1 - (q0 is not None)
    seeds = _candidate_seeds(problem, q0, ok, best, num_table)
    for _, seed in zip(range(num_seeds), seeds):
        index = (~ok).nonzero().squeeze(-1)
        if index.numel() == 0:
            break
        ev, success = _attempt(problem.subset(index), seed[index], problem.q_star[index])
        ev["ok"] = success
        if not best:
            best.update({key: torch.empty((batch, *v.shape[1:]), dtype=v.dtype, device=v.device)
                         for key, v in ev.items()})
            _merge(best, ev, index, torch.ones_like(success))
        else:
            error = ev["pos_err"] + ev["rot_err"]
            _merge(best, ev, index, success | (error < best["pos_err"][index]
                                               + best["rot_err"][index]))
        ok[index] = success
    return best


def _check_rotation(rotation: torch.Tensor, name: str) -> None:
    eye = torch.eye(3, dtype=rotation.dtype, device=rotation.device)
    orthogonal = (rotation.transpose(-1, -2) @ rotation - eye).abs().amax((-1, -2)) <= 1e-6
    if not (orthogonal & (torch.linalg.det(rotation) > 0)).all():
        raise ValueError(f"{name} must hold rotation matrices (orthonormal, det +1)")


def _broadcast_q(robot: Robot, value: object, name: str, shape: tuple[int, ...],
                 device: torch.device) -> torch.Tensor:
    q = robot.check_q(value, name).to(_DTYPE).to(device)
    try:
        return torch.broadcast_to(q, (*shape, robot.dof))
    except RuntimeError as err:
        raise ValueError(f"{name} of shape {tuple(q.shape)} does not broadcast to the targets' "
                         f"batch shape {(*shape, robot.dof)}") from err


class InverseKinematics:
    """Batched IK of one robot with the paper's redundancy resolution (module docstring).

    Among the joint configurations that reach each target (within the joint limits) a solve
    returns the minimiser of (q - q*)^T W (q - q*), on the requested arm branch, computed in
    float64. It is the local constrained minimiser reached from the seed (q* by default);
    on the shipped task grids it is the global one (checked by brute force in the tests).

    The solver holds the chain (``robot``), its options and what it derives from the chain
    once (the generic rank of the task Jacobian, the tables of on-branch seeds);
    :meth:`with_options` makes a solver with other options that shares those caches.
    ``Robot.ik(targets, **kwargs)`` and ``solve_ik(robot, targets, **kwargs)`` are this
    solver's :meth:`solve` with the robot's shared caches (``Robot.ik_solver``); they take
    the keyword arguments of the constructor and of :meth:`solve`.

    Args:
        robot: the :class:`~motionlatent.kinematics.robot.Robot`.
        default_q: the default pose q*, broadcastable to (..., dof) over the targets' batch
            (trajectory mode: (..., T, dof)). Default ``robot.default_q``.
        weights: (dof,) positive diagonal of W. Default ``robot.ik_weights``.
        branch: :class:`ArmBranch` to enforce (6R arms). Default ``robot.branch``;
            ``ArmBranch()`` accepts every branch.
        tol: convergence tolerance on the position error (m), the rotation error (rad) and
            the projected gradient of the criterion (rad).
        max_iters: iterations per attempt.
        num_seeds: attempts per target (trajectory mode: for the first point).

    Raises:
        TypeError: non-floating ``weights`` / ``default_q``, or ``branch`` not an ArmBranch.
        ValueError: wrong shapes, NaN/inf, non-positive weights or tolerances, or a branch
            for a robot that is not a 6R arm.

    Example:
        >>> from motionlatent import Robot
        >>> planar = Robot.load("planar3")
        >>> solver = InverseKinematics(planar, weights=torch.tensor([4.0, 1.0, 1.0]))
        >>> bool(solver.solve(torch.tensor([1.5, 1.0, 0.0])).converged)
        True
    """

    def __init__(self, robot: Robot, *, default_q: torch.Tensor | None = None,
                 weights: torch.Tensor | None = None, branch: ArmBranch | None = None,
                 tol: float = 1e-9, max_iters: int = 100, num_seeds: int = 8) -> None:
        if not (isinstance(tol, (int, float)) and tol > 0 and math.isfinite(tol)):
            raise ValueError(f"tol must be a positive finite number, got {tol!r}")
        if not (isinstance(max_iters, int) and max_iters >= 1):
            raise ValueError(f"max_iters must be a positive int, got {max_iters!r}")
        if not (isinstance(num_seeds, int) and num_seeds >= 1):
            raise ValueError(f"num_seeds must be a positive int, got {num_seeds!r}")
        if branch is None:
            branch = robot.branch
        elif not isinstance(branch, ArmBranch):
            raise TypeError(f"branch must be an ArmBranch, got {type(branch).__name__}")
        if branch is not None and not branch.is_constrained:
            branch = None
        if branch is not None:
            branch.check_robot(robot)
        weights = robot.ik_weights if weights is None else as_float_tensor(weights, "weights")
        if weights.shape != (robot.dof,) or not (weights > 0).all():
            raise ValueError(f"weights must be {robot.dof} positive numbers (the diagonal of "
                             f"W), got {weights.tolist()}")
        self.robot = robot
        self.default_q = robot.check_q(robot.default_q if default_q is None else default_q,
                                       "default_q")
        self.weights = weights
        self.branch = branch
        self.tol = float(tol)
        self.max_iters = max_iters
        self.num_seeds = num_seeds
        self._options = {"default_q": default_q, "weights": weights, "branch": branch,
                         "tol": tol, "max_iters": max_iters, "num_seeds": num_seeds}
        # Derived from the chain alone (deterministic), shared with with_options' solvers.
        self._cache: dict[object, Any] = {}

    def with_options(self, **options: Any) -> InverseKinematics:
        """A solver over the same robot with ``options`` changed, sharing this one's caches.

        An explicit ``branch=None`` means the robot's default branch, as in the constructor.
        """
        solver = InverseKinematics(self.robot, **{**self._options, **options})
        solver._cache = self._cache
        return solver

    def __repr__(self) -> str:
        return (f"InverseKinematics({self.robot.name!r}, weights={self.weights.tolist()}, "
                f"branch={self.branch}, tol={self.tol:g}, max_iters={self.max_iters}, "
                f"num_seeds={self.num_seeds})")

    def solve(self, targets: torch.Tensor, *, q0: torch.Tensor | None = None,
              orientation: torch.Tensor | None = None, trajectory: bool = False) -> IKResult:
        """Joint configurations reaching ``targets``.

        Args:
            targets: (..., 3) end-effector positions or (..., 4, 4) poses in the root frame;
                with ``trajectory=True`` (..., T, 3) or (..., T, 4, 4).
            q0: (..., dof) initial guesses (trajectory mode: for the first point). Default:
                the default pose, and for branch-constrained arms a table of on-branch seeds.
            orientation: (3, 3) end-effector rotation imposed on every position target (or
                broadcastable (..., 3, 3)), e.g. ``robot.default_rotation``; not with poses.
            trajectory: solve point t from the solution of point t - 1 (no reseeding), so
                the joint path is continuous: no branch jumps, no 2*pi wraps.

        Returns:
            :class:`IKResult` (``q``, ``converged``, ``residual`` in metres = position error,
            ``orientation_residual`` in rad, ``on_branch``) in the targets' dtype/device.
            Unreachable or off-branch targets come back with ``converged=False``. An empty
            batch (``(0, 3)``, or trajectories of ``T = 0`` points) gives empty results.

        Raises:
            TypeError: non-floating inputs.
            ValueError: wrong shapes, NaN/inf, invalid rotations, or a ``q0`` / ``default_q``
                that does not broadcast over the targets.
        """
        robot = self.robot
        targets = as_float_tensor(targets, "targets")
        device = targets.device
        if targets.ndim >= 2 and targets.shape[-2:] == (4, 4):
            if orientation is not None:
                raise ValueError("orientation= applies to position targets (..., 3); the "
                                 "targets are poses (..., 4, 4) that already fix the rotation")
            bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=targets.dtype, device=device)
            if not ((targets[..., 3, :] - bottom).abs() <= 1e-9).all():
                raise ValueError("pose targets must have the bottom row [0, 0, 0, 1]")
            _check_rotation(targets[..., :3, :3], "targets[..., :3, :3]")
            batch_shape = targets.shape[:-2]
            x, rotation = targets[..., :3, 3], targets[..., :3, :3]
        elif targets.ndim >= 1 and targets.shape[-1] == 3:
            batch_shape = targets.shape[:-1]
            x, rotation = targets, None
            if orientation is not None:
                orientation = as_float_tensor(orientation, "orientation")
                if orientation.shape[-2:] != (3, 3):
                    raise ValueError(f"orientation must have shape (3, 3), got "
                                     f"{tuple(orientation.shape)}")
                _check_rotation(orientation, "orientation")
                try:
                    rotation = torch.broadcast_to(orientation.to(device), (*batch_shape, 3, 3))
                except RuntimeError as err:
                    raise ValueError(f"orientation of shape {tuple(orientation.shape)} does "
                                     f"not broadcast to {(*batch_shape, 3, 3)}") from err
        else:
            raise ValueError(f"targets must have shape (..., 3) (positions) or (..., 4, 4) "
                             f"(poses), got {tuple(targets.shape)}")
        if trajectory and len(batch_shape) == 0:
            raise ValueError("trajectory=True needs targets of shape (..., T, 3) or "
                             "(..., T, 4, 4)")
        branch = self.branch
        q_star = _broadcast_q(robot, self.default_q, "default_q", tuple(batch_shape), device)
        lead_shape = tuple(batch_shape[:-1]) if trajectory else tuple(batch_shape)
        if q0 is not None:
            q0 = _broadcast_q(robot, q0, "q0", lead_shape, device)
        if x.numel() == 0:  # an empty batch, or trajectories of no points: nothing to solve
            zeros = torch.zeros(batch_shape, dtype=targets.dtype, device=device)
            flags = torch.zeros(batch_shape, dtype=torch.bool, device=device)
            return IKResult(
                q=torch.zeros(*batch_shape, robot.dof, dtype=targets.dtype, device=device),
                converged=flags, residual=zeros,
                orientation_residual=None if rotation is None else zeros.clone(),
                on_branch=None if branch is None else flags.clone())

        task_rows = 3 if rotation is None else 6
        problem = _Problem(
            robot=robot,
            x=x.to(_DTYPE).reshape(-1, 3),
            rotation=None if rotation is None else rotation.to(_DTYPE).reshape(-1, 3, 3),
            q_star=q_star.reshape(-1, robot.dof),
            scale=self.weights.to(_DTYPE).to(device).sqrt(),
            lower=robot.joint_limits[:, 0].to(device), upper=robot.joint_limits[:, 1].to(device),
            redundant=self._task_rank(task_rows) < robot.dof, branch=branch, tol=self.tol,
            max_iters=self.max_iters,
            tables=lambda: self._seed_tables(branch, device))
        steps = batch_shape[-1] if trajectory else 1
        num_items = problem.x.shape[0] // steps  # points, or trajectories
        rows = torch.arange(problem.x.shape[0], device=device).reshape(num_items, steps)
        q0 = None if q0 is None else q0.reshape(num_items, robot.dof)
        # Redundant solves hold (B, n, n) matrices and (B, 3, n, n) Hessians: bound the memory
        # of long chains by solving blocks of targets (whole trajectories) one after the other.
        per_block = num_items
        if problem.redundant:
            per_block = max(1, _BLOCK_ELEMENTS // (3 * robot.dof ** 2 * steps))
        blocks = [_solve_block(problem.subset(rows[i:i + per_block].flatten()),
                               None if q0 is None else q0[i:i + per_block], steps,
                               self.num_seeds)
                  for i in range(0, num_items, per_block)]
        final = {key: torch.cat([b[key] for b in blocks]) for key in blocks[0]}
        # Targets that failed may have left the limits: return the clipped configuration and
        # the errors it actually has.
        outside = ((final["q"] < problem.lower) | (final["q"] > problem.upper)).any(-1)
        if outside.any():
            final["q"][outside] = torch.minimum(torch.maximum(final["q"][outside],
                                                              problem.lower), problem.upper)
            clipped = _evaluate(problem.subset(outside.nonzero().squeeze(-1)),
                                final["q"][outside])
            for key in ("pos_err", "rot_err", "jac"):
                final[key][outside] = clipped[key]
        dtype = targets.dtype
        on_branch = None if branch is None else branch.contains(final["jac"]).reshape(
            batch_shape)
        unsolved = int((~final["ok"]).sum())
        if unsolved:
            logger.info("IK: %d of %d targets did not converge", unsolved, final["ok"].numel())
        return IKResult(
            q=final["q"].to(dtype).reshape(*batch_shape, robot.dof),
            converged=final["ok"].reshape(batch_shape),
            residual=final["pos_err"].to(dtype).reshape(batch_shape),
            orientation_residual=None if rotation is None
            else final["rot_err"].to(dtype).reshape(batch_shape),
            on_branch=on_branch)

    def _task_rank(self, task_rows: int) -> int:
        """Generic rank of the task Jacobian (3 or 6 rows), from random configurations."""
        key = ("rank", task_rows)
        if key not in self._cache:
            robot = self.robot
            generator = torch.Generator().manual_seed(0)
            lower, upper = robot.joint_limits.clamp(-math.pi, math.pi).unbind(-1)
            q = lower + torch.rand(16, robot.dof, generator=generator, dtype=_DTYPE,
                                   device="cpu") * (upper - lower)
            sv = torch.linalg.svdvals(robot.jacobian(q)[:, :task_rows])
            self._cache[key] = int((sv > 1e-9 * sv[:, :1]).sum(-1).max())
        return self._cache[key]

    def _seed_tables(self, branch: ArmBranch, device: torch.device) -> SeedTables:
        """The on-branch seed tables of ``branch`` on ``device``, drawn once."""
        key = ("seed_tables", branch, device)
        if key not in self._cache:
            self._cache[key] = seed_tables(self.robot, branch, device)
        return self._cache[key]


def solve_ik(robot: Robot, targets: torch.Tensor, *, q0: torch.Tensor | None = None,
             orientation: torch.Tensor | None = None, trajectory: bool = False,
             **options: Any) -> IKResult:
    """``robot.ik_solver(**options).solve(targets, q0=q0, orientation=orientation,
    trajectory=trajectory)``: :class:`InverseKinematics` with the robot's shared caches.

    ``options`` are the :class:`InverseKinematics` arguments (``default_q``, ``weights``,
    ``branch``, ``tol``, ``max_iters``, ``num_seeds``); :meth:`InverseKinematics.solve`
    describes the others and the result. ``Robot.ik(targets, ...)`` is the same call.
    """
    return robot.ik_solver(**options).solve(targets, q0=q0, orientation=orientation,
                                            trajectory=trajectory)


def _solve_block(problem: _Problem, q0: torch.Tensor | None, steps: int, num_seeds: int
                 ) -> dict[str, torch.Tensor]:
    """Solve points (steps = 1) or trajectories of ``steps`` points (rows trajectory-major).

    Returns q, ok, pos_err, rot_err and jac for every row.
    """
    keys = ("q", "ok", "pos_err", "rot_err", "jac")
    if steps == 1:
        ev = _solve_points(problem, q0, num_seeds)
        return {key: ev[key] for key in keys}
    grid = torch.arange(problem.x.shape[0], device=problem.x.device).reshape(-1, steps)
    results = []
    previous = before = q0
    for t in range(steps):
        sub = problem.subset(grid[:, t])
        if t == 0:
            ev = _solve_points(sub, previous, num_seeds)
        else:
            # Start from the linear extrapolation of the last two solutions (second-order
            # close on smooth paths, so fewer iterations); 2*pi shifts refer to the last one.
            seed = previous if t == 1 else 2 * previous - before
            ev, ok = _attempt(sub, seed, previous)
            ev["ok"] = ok
        before, previous = previous, torch.minimum(torch.maximum(ev["q"], problem.lower),
                                                   problem.upper)
        results.append(ev)
    return {key: torch.stack([r[key] for r in results], dim=1).flatten(0, 1) for key in keys}
