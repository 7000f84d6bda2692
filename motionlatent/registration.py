"""Time registration of reaches: every demonstration replayed along one common phase.

Demonstrations of one class of reaches rarely share their timing (each its own velocity
profile). A latent space fitted to them then has to explain timing differences as well as
path differences, and a control policy fitted to one of them (or to a blend of two) carries
its own timing into every new movement. Registering them first removes that:

- :func:`task_progress`: how far along its chord a reach is at each sample, ``s(t)`` in
  [0, 1] (for a straight reach ``start + s(t) (goal - start)`` it is ``s`` exactly);
- :func:`common_phase`: the mean of the demonstrations' progress profiles in normalised
  time, the timing a new movement gets when its own is unknown;
- :func:`retime`: a movement (in any space: joint, latent, task) replayed along another
  progress profile;
- :func:`register_time`: all three for a set of reaches, as a :class:`TimeRegistration`
  that registers each movement and takes a registered one back to its own timing.

``motionlatent.pipeline.run_pipeline(register_time=...)`` fits the latent space and the
policies to the registered joint paths (the generalisation benchmark's ``registered``
method, issue 12); the new movement comes out along the common phase.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from motionlatent.gplvm.shape_alignment import resample_sequence

__all__ = ["TimeRegistration", "common_phase", "register_time", "retime", "task_progress"]


def task_progress(x: torch.Tensor) -> torch.Tensor:
    """Progress ``(T,)`` of a reach ``x (T, 3)`` (any ``(T, D)``) along its chord, in [0, 1].

    The projection of ``x - x[0]`` onto ``x[-1] - x[0]``, made monotone (running maximum:
    noise cannot step it back) and normalised to run from 0 to 1. For a straight reach
    ``start + s(t) (goal - start)`` it is ``s(t)`` exactly (a clean velocity profile).

    Raises:
        ValueError: if the reach ends where it starts (no chord to progress along).
    """
    chord = x[-1] - x[0]
    length2 = float(chord @ chord)
    if length2 <= 1e-24:
        raise ValueError("task_progress needs a reach whose goal differs from its start")
    s = torch.cummax((x - x[0]) @ chord / length2, dim=0).values
    return (s - s[0]) / (s[-1] - s[0])


def common_phase(progress: Sequence[torch.Tensor], num_steps: int) -> torch.Tensor:
    """The mean of progress profiles (each ``(T_m,)``) in normalised time, ``(num_steps,)``:
    the timing a method knows best for a new movement when its own is unknown (the mean
    of the demonstrations' timings). Each profile is resampled linearly to ``num_steps``
    (first and last samples kept, so the phase runs from 0 to 1)."""
    return torch.stack([resample_sequence(p[:, None], num_steps)[:, 0]
                        for p in progress]).mean(0)


def retime(Y: torch.Tensor, progress: torch.Tensor, phase: torch.Tensor) -> torch.Tensor:
    """``Y (T, D)``, whose samples have made ``progress (T,)`` (monotone, 0 to 1), replayed
    along ``phase (S,)``: sample ``k`` is ``Y`` (linearly interpolated) where its progress
    reaches ``phase[k]``. ``retime(Y, p, p)`` is ``Y``; ``retime(retime(Y, p, r), r, p)``
    is ``Y`` up to the interpolation. Returns ``(S, D)`` on ``Y``'s device and dtype."""
    index = np.arange(len(Y), dtype=np.float64)
    # Strictly increasing for the inversion (the running maximum leaves flat stretches).
    known = progress.detach().cpu().numpy().astype(np.float64) + 1e-12 * index
    position = torch.as_tensor(np.interp(phase.detach().cpu().numpy(), known, index),
                               dtype=Y.dtype, device=Y.device)
    lower = position.floor().long().clamp(0, len(Y) - 2)
    return torch.lerp(Y[lower], Y[lower + 1], (position - lower)[:, None])


@dataclass(frozen=True)
class TimeRegistration:
    """The timings of a set of reaches and their common phase.

    Attributes:
        progress: per movement, its task progress ``(T_m,)`` (:func:`task_progress`).
        phase: per movement, the common phase at its length ``(T_m,)`` (:func:`common_phase`).
        identity: every movement already follows the common phase (to the tolerance of
            :func:`register_time`): :meth:`register` and :meth:`unregister` return their
            input unchanged (registering would change nothing but round-off).
    """

    progress: tuple[torch.Tensor, ...]
    phase: tuple[torch.Tensor, ...]
    identity: bool

    def register(self, m: int, Y: torch.Tensor) -> torch.Tensor:
        """Movement ``m``'s samples ``Y (T_m, D)`` replayed along the common phase."""
        return Y if self.identity else retime(Y, self.progress[m], self.phase[m])

    def unregister(self, m: int, Y: torch.Tensor) -> torch.Tensor:
        """A registered movement ``Y (T_m, D)`` (e.g. generated for movement ``m``) replayed
        along movement ``m``'s own progress."""
        return Y if self.identity else retime(Y, self.phase[m], self.progress[m])

    def phase_at(self, num_steps: int) -> torch.Tensor:
        """The common phase at ``num_steps`` samples (a new movement's timing)."""
        return common_phase(self.progress, num_steps)


def register_time(x: Sequence[torch.Tensor], tolerance: float = 1e-12) -> TimeRegistration:
    """The :class:`TimeRegistration` of reaches ``x`` (each ``(T_m, 3)``, task space).

    ``identity`` is set where every reach's progress is within ``tolerance`` of the common
    phase at its length (e.g. reaches sharing one velocity profile and duration).

    Raises:
        ValueError: if ``x`` is empty or a reach ends where it starts.
    """
    if len(x) == 0:
        raise ValueError("register_time needs at least one reach")
    progress = tuple(task_progress(x_m) for x_m in x)
    phase = tuple(common_phase(progress, len(p)) for p in progress)
    identity = all(float((p - r).abs().max()) <= tolerance for p, r in zip(progress, phase))
    return TimeRegistration(progress, phase, identity)
