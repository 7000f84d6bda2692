"""A punch policy conditioned on the task across all punches: a GPLVM on (phase, height).

A plain 2-D GPLVM of a take's punches tears (neighbouring frames of one punch land many
length-scales apart), so any latent path between punches decodes to jumps: hand speeds of
50-95 m/s where the captures peak at 5-9 m/s. Here the latent space is not learnt but
*given* by the task: every frame of punch ``m`` sits at

    z = (phase, c * (h_m - mean h) / std h)

with ``phase`` the frame's registered phase (:func:`registered_phase`: 0 at the first frame,
``peak_phase`` at full extension, 1 at the last, piecewise linear between) and ``h_m`` the
punch's peak hand height. Full extension is a time between frames
(:func:`full_extension_time`: when the reach rises to within 0.5 % of its largest,
interpolated), so the registration is in continuous time: at 30 frames per second a strike
is 3-4 frames, and strikes registered at the largest reach (a whole frame, any frame of a
locked arm's plateau) are averaged out of step. The GPLVM's decoder (RBF kernel, one
length-scale, its
hyperparameters by maximum marginal likelihood with the latents held fixed) then regresses
the poses of *all* punches on (phase, height). ``c``, the ratio of the length-scales along
the two axes, is chosen by leave-one-punch-out error among the training punches
(:func:`cross_validated_scale`); maximum likelihood over ``c`` prefers large ``c`` (each
punch an island, the space between decoding towards the mean pose), which loses (measured
in ``docs/results/punch_loo.md``). A new punch is the decoder's mean along the line
``(phase, height)`` over the asked number of frames, timed by the training punches' phase
speeds (frames per unit of phase before and after the peak) regressed with the poses' own
GP weights (:meth:`PhaseHeightSpace.phase_at`: a mixed shape keeps a mixed timing, so its
strike is not compressed into a duration that is not its own), its latent height solved
through the decoder so that the peak hand height is the asked one
(:meth:`PhaseHeightSpace.synthesise`). The take's punches can be given in any common
representation; the leave-one-out regresses the joints' rotation matrices
(:class:`~motionlatent.data.punches.MatrixRotations`), not their Euler angles, which near
gimbal lock wind through a whole turn in some punches and not in others. The latent path
is a straight line in phase, so no DMP is needed; the asked start and goal poses are not
used (moving the punch onto them with a minimum-jerk ramp made the leave-one-out worse on
the Bandai take, for this method and for the blend: ``docs/results/punch_loo.md``).

Time registration (a common phase at full extension) keeps the fast part of every punch
aligned, so averaging across punches does not smear the hand's speed peak.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from motionlatent.gplvm import GPLVM, rbf_kernel

__all__ = ["FULL_EXTENSION_LEVEL", "HEIGHT_SCALES", "PhaseHeightSpace", "cross_validated_scale",
           "full_extension_time", "registered_phase"]

#: Default grid of the height axis' scale ``c`` (phase runs over [0, 1]).
HEIGHT_SCALES = (0.01, 0.03, 0.1, 0.3, 1.0)


#: Full extension: the reach rises to within this fraction of its largest (Bandai's straight
#: arm holds 0.997-1.000 of its length for up to five frames, its largest an arbitrary one).
FULL_EXTENSION_LEVEL = 0.995


def full_extension_time(reach: np.ndarray | torch.Tensor,
                        level: float = FULL_EXTENSION_LEVEL) -> float:
    """The time (frames, fractional) at which a punch's ``reach (T,)`` rises to within
    ``level`` of its largest value: the crossing of ``level * max``, linearly interpolated
    between the last frame below it before the (first) largest and the next frame; the
    largest frame itself when no earlier frame lies below. Reach (hand to shoulder over
    the arm's length) rises steeply into full extension and then plateaus on a locked arm,
    so the crossing on the rise is a landmark of the strike at sub-frame precision, where
    the largest reach is any frame of the plateau.

    Raises:
        ValueError: ``reach`` not 1-D with >= 2 values, or ``level`` not in (0, 1].
    """
    r = np.asarray(reach, dtype=np.float64)
    if r.ndim != 1 or len(r) < 2:
        raise ValueError(f"reach must be 1-D with >= 2 values, got shape {r.shape}")
    if not 0 < level <= 1:
        raise ValueError(f"level must lie in (0, 1], got {level}")
    top = int(r.argmax())
    threshold = level * r[top]
    below = np.flatnonzero(r[:top] < threshold)
    if len(below) == 0:
        return float(top)
    i = int(below[-1])
    return i + float((threshold - r[i]) / (r[i + 1] - r[i]))


def registered_phase(num_frames: int, peak_frame: float, peak_phase: float = 0.5
                     ) -> torch.Tensor:
    """``(num_frames,)`` phase in [0, 1]: 0 at frame 0, ``peak_phase`` at ``peak_frame``
    (a time in frames, fractional or whole), 1 at the last frame, linear in time on either
    side (float64): each frame gets the phase of that continuous-time map, so at a
    fractional ``peak_frame`` no frame has phase ``peak_phase``, the time between frames
    does.

    Raises:
        ValueError: ``num_frames < 3``, ``peak_frame`` not strictly inside the punch, or
            ``peak_phase`` not in (0, 1).
    """
    if num_frames < 3:
        raise ValueError(f"registered_phase needs >= 3 frames, got {num_frames}")
    if not 0 < peak_frame < num_frames - 1:
        raise ValueError(f"peak_frame must lie strictly inside (0, {num_frames - 1}), got "
                         f"{peak_frame}")
    if not 0 < peak_phase < 1:
        raise ValueError(f"peak_phase must lie in (0, 1), got {peak_phase}")
    t = torch.arange(num_frames, dtype=torch.float64)
    before = t / peak_frame * peak_phase
    after = peak_phase + (t - peak_frame) / (num_frames - 1 - peak_frame) * (1 - peak_phase)
    return torch.where(t <= peak_frame, before, after)


class PhaseHeightSpace:
    """A GPLVM whose latents are each frame's (registered phase, scaled peak hand height).

    Args:
        Y: per punch ``(T_m, D)`` the joint data (any common representation).
        heights: per punch its peak hand height (m).
        peak_frames: per punch the time of full extension in frames, fractional or whole
            (strictly inside the punch; :func:`full_extension_time`).
        height_scale: ``c``, the length of the height axis per standard deviation of the
            heights, in the units of the phase (which runs over [0, 1]); small ``c`` makes
            the poses depend smoothly (near linearly) on height across all punches, large
            ``c`` makes each punch an island (:func:`cross_validated_scale` chooses it).
        peak_phase: the common phase of full extension.
        max_iter: L-BFGS iterations of the hyperparameter fit.
        representation: what the GPLVM regresses, an object with ``encode(Y) -> F`` and
            ``decode(F, reference) -> Y`` (``reference``: a pose ``(D,)`` of ``Y``, here the
            training punches' mean first frame), e.g.
            :class:`~motionlatent.data.punches.MatrixRotations`; ``None``: ``Y`` itself.
            Inputs and outputs of every method stay in ``Y``.

    Raises:
        ValueError: fewer than two punches, mismatched lengths, or ``height_scale <= 0``.
    """

    def __init__(self, Y: Sequence[torch.Tensor], heights: Sequence[float],
                 peak_frames: Sequence[float], *, height_scale: float = 0.1,
                 peak_phase: float = 0.5, max_iter: int = 200,
                 representation: Any = None) -> None:
        if len(Y) < 2 or not len(Y) == len(heights) == len(peak_frames):
            raise ValueError(f"PhaseHeightSpace needs >= 2 punches with one height and peak "
                             f"frame each, got {len(Y)}, {len(heights)}, {len(peak_frames)}")
        if not height_scale > 0:
            raise ValueError(f"height_scale must be > 0, got {height_scale}")
        heights = np.asarray(heights, dtype=float)
        self.height_scale = float(height_scale)
        self.peak_phase = float(peak_phase)
        self.height_mean = float(heights.mean())
        self.height_std = float(heights.std()) or 1.0
        self.height_range = (float(heights.min()), float(heights.max()))
        phases = [registered_phase(len(y), p, peak_phase) for y, p in zip(Y, peak_frames)]
        Z = torch.cat([self._latents(ph, h) for ph, h in zip(phases, heights)])
        self.representation = representation
        self.reference = torch.stack([y[0].to(torch.float64) for y in Y]).mean(dim=0)
        data = torch.cat([y.to(torch.float64) if representation is None else
                          representation.encode(y) for y in Y])
        self.model = _fit_hyperparameters(GPLVM(data, 2, Z_init=Z, scale_data=True), max_iter)
        # Timing: each punch's phase speeds (frames per unit of phase) before and after
        # its peak, on every one of its frames, regressed with the poses' GP weights (same
        # kernel, latents and noise): beta = (K + noise I)^-1 (s - mean s), two columns.
        speeds = torch.cat([
            torch.tensor([[p / peak_phase, (len(y) - 1 - p) / (1 - peak_phase)]],
                         dtype=torch.float64).expand(len(y), 2)
            for y, p in zip(Y, peak_frames)])
        self.phase_speed_mean = speeds.mean(dim=0)
        self.phase_speed_floor = 0.01 * float(speeds.min())
        with torch.no_grad():
            K = self.model.covariance().to(torch.float64)
            self._speed_weights = torch.linalg.solve(K, speeds - self.phase_speed_mean)

    def phase_speed(self, phase: torch.Tensor, height: float) -> torch.Tensor:
        """``(T,)`` frames per unit of phase of a punch at ``height`` (m) at ``phase (T,)``.

        The training punches' phase speeds (``peak_frame / peak_phase`` before the peak,
        ``(T_m - 1 - peak_frame) / (1 - peak_phase)`` after it; each a constant of the
        punch, given to all its frames) regressed on (phase, height) with the poses' own GP
        weights, the first at phases up to the peak, the second after it: at every phase
        the new punch's timing is the same combination of the training punches' timings as
        its poses are of theirs, so its hand speed
        ``sum_m w_m dx_m/dphase / sum_m w_m dt_m/dphase`` is a weighted mean of theirs
        (for weights >= 0; with almost no noise the GP's weights can be negative and the
        timing extrapolates poorly, see the tests' toy punches). Timing from another rule,
        e.g. the peak frame regressed on height alone, scales a mixed shape's strike by a
        duration that is not its own: on CMU the strike of the punch at 0.30 m decoded over
        the 27 frames such a line gave took 10.3 m/s against its captured 7.7. Kept above
        1 % of the slowest training phase speed.
        """
        with torch.no_grad():
            z = self._latents(phase.to(torch.float64), height)
            k = rbf_kernel(z, self.model.Z.detach().to(torch.float64),
                           float(self.model.signal_variance), float(self.model.lengthscale))
            both = self.phase_speed_mean + k @ self._speed_weights
            speed = torch.where(phase.to(torch.float64) <= self.peak_phase, both[:, 0],
                                both[:, 1])
            return speed.clamp_min(self.phase_speed_floor)

    def _frame_times(self, num_frames: int, height: float, resolution: int = 1000
                     ) -> tuple[torch.Tensor, torch.Tensor, float]:
        """Phase grid ``(2 resolution + 1,)``, each grid phase's time (frames) and the
        peak's frame (:meth:`phase_at`)."""
        pre = torch.linspace(0.0, self.peak_phase, resolution + 1, dtype=torch.float64)
        post = torch.linspace(self.peak_phase, 1.0, resolution + 1, dtype=torch.float64)
        times = []
        for grid in (pre, post[1:]):
            speed = self.phase_speed(grid, height)
            steps = 0.5 * (speed[1:] + speed[:-1]) * grid.diff()
            times.append(torch.cat([torch.zeros(1, dtype=torch.float64), steps.cumsum(0)]))
        # The first post-peak step, from the peak phase, at the post-peak speed.
        times[1] = torch.cat([torch.zeros(1, dtype=torch.float64),
                              times[1] + float(post[1] - post[0]) * float(speed[0])])
        peak = float(np.clip(float(times[0][-1]), 1.0, num_frames - 2.0))
        t = torch.cat([times[0] * peak / times[0][-1],
                       peak + times[1][1:] * (num_frames - 1 - peak) / times[1][-1]])
        return torch.cat([pre, post[1:]]), t, peak

    def phase_at(self, num_frames: int, height: float) -> torch.Tensor:
        """``(num_frames,)`` phase of each frame of a new punch at ``height`` (m).

        Frame times are the integral of :meth:`phase_speed` over phase (trapezoid rule,
        1000 points either side of the peak): up to the peak as regressed (the peak's
        frame, :meth:`peak_at`, kept strictly inside the punch), after it scaled to end at
        the last frame (a punch's length varies mostly with the rest after the
        retraction). A training punch's own speeds give back :func:`registered_phase`.
        """
        grid, t, _ = self._frame_times(num_frames, height)
        frames = np.arange(num_frames, dtype=np.float64)
        return torch.as_tensor(np.interp(frames, t.numpy(), grid.numpy()))

    def peak_at(self, num_frames: int, height: float) -> float:
        """The time (frames) of full extension of a new punch of ``num_frames`` frames at
        ``height``: the integral of :meth:`phase_speed` up to the peak phase, kept strictly
        inside the punch (the strike takes about as long whatever the punch's length)."""
        return self._frame_times(num_frames, height)[2]

    def _latents(self, phase: torch.Tensor, height: float) -> torch.Tensor:
        u = (float(height) - self.height_mean) / self.height_std * self.height_scale
        return torch.stack([phase, torch.full_like(phase, u)], dim=1)

    def decode(self, phase: torch.Tensor, height: float) -> torch.Tensor:
        """Poses ``(T, D)`` along the latent line at ``phase (T,)`` and ``height`` (m)."""
        mean = self.model.predict(self._latents(phase, height))[0].detach()
        if self.representation is None:
            return mean
        return self.representation.decode(mean, self.reference)

    def punch(self, num_frames: int, height: float) -> torch.Tensor:
        """``(num_frames, D)``: decoded at latent ``height`` (m) with its own timing
        (:meth:`phase_at`)."""
        return self.decode(self.phase_at(num_frames, height), height)

    def synthesise(self, height: float, num_frames: int,
                   peak_height: Callable[[torch.Tensor], float] | None = None,
                   iterations: int = 30) -> torch.Tensor:
        """A punch ``(num_frames, D)`` whose peak hand height (``peak_height`` of a
        movement, m) is ``height``; ``peak_height=None`` decodes at ``height`` as is.

        The latent height is solved through the decoder: the punch's peak height as a
        function of it, on a grid over the captured heights widened by a length-scale, is
        bisected on the sign change nearest ``height``; where the grid never crosses
        ``height`` (out of reach), the closest punch on the grid is returned.
        """
        if peak_height is None:
            return self.punch(num_frames, height)
        # Over the captured heights widened by a length-scale in latent units (at least one
        # standard deviation of the heights): a small height scale still reaches.
        lengthscale = float(self.model.lengthscale.detach())
        widen = self.height_std * max(1.0, lengthscale / self.height_scale)
        grid = np.linspace(self.height_range[0] - widen, self.height_range[1] + widen, 41)
        errors = np.array([peak_height(self.punch(num_frames, u)) - height for u in grid])
        crossings = np.flatnonzero(np.sign(errors[:-1]) != np.sign(errors[1:]))
        if len(crossings) == 0:
            return self.punch(num_frames, float(grid[np.abs(errors).argmin()]))
        i = crossings[np.abs(0.5 * (grid[crossings] + grid[crossings + 1]) - height).argmin()]
        a, b, f_a = grid[i], grid[i + 1], errors[i]
        for _ in range(iterations):
            mid = 0.5 * (a + b)
            f_mid = peak_height(self.punch(num_frames, mid)) - height
            if np.sign(f_mid) == np.sign(f_a):
                a, f_a = mid, f_mid
            else:
                b = mid
        return self.punch(num_frames, 0.5 * (a + b))


def cross_validated_scale(
    Y: Sequence[torch.Tensor], heights: Sequence[float], peak_frames: Sequence[float],
    error: Callable[[torch.Tensor, int], float],
    peak_height: Callable[[torch.Tensor], float] | None = None,
    height_scales: Sequence[float] = HEIGHT_SCALES,
    **options: Any,
) -> tuple[float, dict[float, float]]:
    """The height scale ``c`` of least leave-one-punch-out error among ``Y``'s punches.

    For every ``c`` each punch ``j`` is synthesised (:meth:`PhaseHeightSpace.synthesise`,
    at its own height and length) from the others and scored by ``error(Y_new, j)``;
    returns the best ``c`` and the mean error of each. ``options`` go to every
    :class:`PhaseHeightSpace`. Only the punches given are used, so
    a caller that holds a punch out for testing keeps it out of this choice.

    Raises:
        ValueError: fewer than three punches.
    """
    if len(Y) < 3:
        raise ValueError(f"cross-validating the height scale needs >= 3 punches, got {len(Y)}")
    mean_error = {}
    for c in height_scales:
        errors = []
        for j in range(len(Y)):
            rest = [m for m in range(len(Y)) if m != j]
            space = PhaseHeightSpace([Y[m] for m in rest], [heights[m] for m in rest],
                                     [peak_frames[m] for m in rest], height_scale=c,
                                     **options)
            errors.append(error(space.synthesise(float(heights[j]), len(Y[j]), peak_height), j))
        mean_error[float(c)] = float(np.mean(errors))
    return min(mean_error, key=mean_error.get), mean_error


def _fit_hyperparameters(model: GPLVM, max_iter: int) -> GPLVM:
    """Maximum marginal likelihood of the kernel hyperparameters, the latents held fixed."""
    model.latents.requires_grad_(False)
    raw = [model.raw_signal_variance, model.raw_lengthscale, model.raw_noise_variance]
    optimizer = torch.optim.LBFGS(raw, max_iter=max_iter, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = model.nll()
        loss.backward()
        return loss

    with torch.enable_grad():
        optimizer.step(closure)
    return model
