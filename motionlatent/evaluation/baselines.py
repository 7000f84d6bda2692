"""Model-free baselines of the generalisation benchmark: what a new movement costs without a
latent space.

Every function works on movements sampled at a common spacing ``dt`` and returns a new
movement with ``num_steps`` samples, in the space its inputs live in (joint or task):

- :func:`resample`: a movement at another sample count, linear in normalised time (the
  first and last samples are kept exactly).
- :func:`blend`: the time-normalised weighted average of demonstrations (each resampled to
  ``num_steps``, then ``sum_k w_k Y_k``).
- :func:`nearest`: the demonstration with the largest weight, resampled.
- :func:`dmp_transfer`: a discrete DMP fitted to one demonstration and modulated to a new
  start, goal and duration (the DMP-in-task-space and DMP-in-joint-space baselines; the
  scaled forcing wherever it is defined).
- :func:`similarity_transfer`: as :func:`dmp_transfer`, but the demonstration's rollout
  carried to the new start and goal by a similarity (rotation and uniform scale,
  :func:`similarity_map`; the latent methods' transfer).
- :func:`periodic_transfer`: a periodic DMP fitted to one oscillation, modulated to a new
  amplitude and baseline.

Weights, starts and goals come from the task parameters of the movement asked for (see
``motionlatent.evaluation.generalisation``), never from its ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from motionlatent.dmp import DiscreteDMP, PeriodicDMP, similarity_maps
from motionlatent.dmp.discrete import SIMILARITY
from motionlatent.gplvm.shape_alignment import resample_sequence

__all__ = ["blend", "dmp_transfer", "nearest", "periodic_transfer", "resample",
           "similarity_map", "similarity_transfer"]


def resample(Y: torch.Tensor, num_steps: int) -> torch.Tensor:
    """``Y (T, D)`` at ``num_steps`` samples equally spaced in normalised time [0, 1].

    Linear interpolation (:func:`~motionlatent.gplvm.shape_alignment.resample_sequence`):
    the first and last samples are kept exactly, and ``num_steps == T`` returns ``Y``'s
    values, so a blend of equally long movements involves no interpolation.
    """
    if Y.ndim != 2:
        raise ValueError(f"Y must have shape (T, D), got {tuple(Y.shape)}")
    return resample_sequence(Y, int(num_steps))


def _check_weights(movements: Sequence[torch.Tensor], weights: Sequence[float]) -> list[float]:
    """The weights as Python floats (no tensor: the pipeline blends on any device)."""
    w = [float(v) for v in weights]
    if len(movements) == 0 or len(w) != len(movements):
        raise ValueError(f"need one weight per movement, got {len(movements)} movements and "
                         f"weights {list(weights)}")
    if not all(math.isfinite(v) for v in w) or abs(math.fsum(w) - 1.0) > 1e-9:
        raise ValueError(f"weights must be finite and sum to 1, got {w}")
    return w


def blend(movements: Sequence[torch.Tensor], weights: Sequence[float], num_steps: int
          ) -> torch.Tensor:
    """Time-normalised blend ``sum_k w_k resample(Y_k, num_steps)``, ``(num_steps, D)``.

    Raises:
        ValueError: if the weights do not match the movements or do not sum to 1.
    """
    w = _check_weights(movements, weights)
    return sum(wk * resample(Y, num_steps) for wk, Y in zip(w, movements))


def nearest(movements: Sequence[torch.Tensor], weights: Sequence[float], num_steps: int
            ) -> torch.Tensor:
    """The movement with the largest weight (the first on ties), resampled to ``num_steps``."""
    w = _check_weights(movements, weights)
    return resample(movements[w.index(max(w))], num_steps)


def dmp_transfer(demo: torch.Tensor, dt: float, start: torch.Tensor, goal: torch.Tensor,
                 num_steps: int, degenerate: float = 1e-3) -> torch.Tensor:
    """A discrete DMP fitted to ``demo (T, D)`` and rolled out from ``start`` to ``goal``.

    Each dimension uses the scaled forcing ``s = g - z0`` (METHOD.md's default) unless the
    demonstration barely moves in it (net displacement below ``degenerate`` of the largest
    one, e.g. the normal of a planar task), where the scaled form is undefined and ``s = 1``
    keeps the shape's absolute size. The duration scales with ``num_steps``
    (``tau = (num_steps - 1) / (T - 1)``).

    Args:
        demo: the demonstration, sampled every ``dt``.
        dt: sample spacing (s).
        start, goal: ``(D,)`` the new movement's start and goal.
        num_steps: samples of the new movement.
        degenerate: relative displacement below which a dimension is unscaled.
    """
    displacement = (demo[-1] - demo[0]).abs()
    scaled = displacement > degenerate * float(displacement.max())
    tau = (num_steps - 1) / (demo.shape[0] - 1)
    out = torch.empty(num_steps, demo.shape[1], dtype=demo.dtype)
    for flag in (True, False):
        dims = torch.nonzero(scaled == flag).reshape(-1)
        if len(dims) == 0:
            continue
        fitted = DiscreteDMP(scale_forcing=flag).fit(demo[None][..., dims], dt=dt)
        z, _ = fitted.modulate(z0=start[dims][None], g=goal[dims][None], tau=tau).rollout(
            num_steps=num_steps)
        out[:, dims] = z[0].detach().to(out.dtype)
    return out


def similarity_map(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """The ``(D, D)`` similarity ``A`` with ``A u = v`` (rotation in the plane of ``u`` and
    ``v``, uniform scale ``|v| / |u|``): :func:`motionlatent.dmp.functional.similarity_maps`
    of one pair."""
    return similarity_maps(u, v)


def similarity_transfer(demo: torch.Tensor, dt: float, start: torch.Tensor, goal: torch.Tensor,
                        num_steps: int) -> torch.Tensor:
    """``(num_steps, D)``: a ``DiscreteDMP(scale_forcing="similarity")`` fitted to ``demo
    (T, D)`` and modulated to ``start``/``goal``: the demonstration's rollout mapped by the
    similarity (rotation and uniform scale) that takes its start -> goal displacement to
    ``goal - start``, placed at ``start``; the duration scales with ``num_steps``.

    The benchmark's latent policies use it instead of the scaled forcing (``s = g - z0``
    per dimension), whose per-axis ratio multiplies an excursion many times over (and can
    flip it) where the demonstration barely moves along one latent axis; a GPLVM's axes are
    arbitrary (see :class:`~motionlatent.dmp.DiscreteDMP`).
    """
    policy = DiscreteDMP(scale_forcing=SIMILARITY).fit(demo[None], dt=dt)
    tau = (num_steps - 1) / (len(demo) - 1)
    Z, _ = policy.modulate(z0=start[None], g=goal[None], tau=tau).rollout(num_steps=num_steps)
    return Z[0].detach()


def periodic_transfer(demo: torch.Tensor, dt: float, amplitude: float | torch.Tensor,
                      baseline: torch.Tensor, num_steps: int, period: float | None = None,
                      policy: PeriodicDMP | None = None) -> torch.Tensor:
    """A periodic DMP fitted to ``demo (T, D)``, rolled out at ``amplitude`` (relative to
    the demonstration's, scalar or ``(D,)``) about ``baseline (D,)`` for ``num_steps``;
    ``period`` (s) when known, else estimated from the data."""
    policy = PeriodicDMP() if policy is None else policy
    fitted = policy.fit(demo[None], dt=dt, period=period)
    A = torch.as_tensor(amplitude, dtype=torch.float64).reshape(1, -1)
    z, _ = fitted.modulate(A=A, z_m=baseline[None]).rollout(num_steps=num_steps)
    return z[0].detach()
