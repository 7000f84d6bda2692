"""The (phase, height) punch policy (motionlatent.experiments.punch_policy)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motionlatent.data import shipped_mocap
from motionlatent.experiments.punch_policy import (
    PhaseHeightSpace,
    cross_validated_scale,
    full_extension_time,
    registered_phase,
)


def test_registered_phase_puts_the_peak_at_the_common_phase():
    phase = registered_phase(11, 3, peak_phase=0.4)
    assert phase[0] == 0 and phase[-1] == pytest.approx(1.0)
    assert phase[3] == pytest.approx(0.4)
    assert phase[1] == pytest.approx(0.4 / 3) and phase[7] == pytest.approx(0.4 + 0.6 * 4 / 7)
    assert bool((phase.diff() > 0).all())
    with pytest.raises(ValueError, match="peak_frame"):
        registered_phase(11, 10)
    with pytest.raises(ValueError, match="peak_phase"):
        registered_phase(11, 5, peak_phase=1.0)


def test_full_extension_time_is_the_interpolated_crossing_on_the_rise():
    # A reach rising linearly, 0.2 + 0.2 t, into a locked arm (1.0 from frame 4 on): the
    # crossing of 0.995 is at (0.995 - 0.2) / 0.2 = 3.975 frames, of 0.5 at 1.5, exact for
    # this piecewise-linear reach; the largest reach is any frame of the plateau.
    reach = np.minimum(1.0, 0.2 + 0.2 * np.arange(10.0))
    reach[6:] = [0.999, 1.0, 0.98, 0.9]  # a later frame of the plateau ties the largest
    assert full_extension_time(reach) == pytest.approx(3.975, abs=1e-12)
    assert full_extension_time(torch.as_tensor(reach), level=0.5) == pytest.approx(1.5)
    # A smooth strict maximum between frames, r = 1 - a (t - t0)^2 at t0 = 7.3: the
    # crossing of level times the largest sample r_max (frame 7, 1 - 0.09 a) is analytic,
    # t0 - d with d = sqrt((1 - level r_max) / a). The chord between two frames lies
    # under the parabola by at most a / 4, so where the chord crosses the level the
    # parabola is at most a / 4 above it: late by at most d - sqrt(d^2 - 1/4) frames.
    a, t0 = 0.004, 7.3
    t = np.arange(15.0)
    smooth = 1 - a * (t - t0) ** 2
    for level in (0.995, 0.98, 0.9):
        d = np.sqrt((1 - level * smooth.max()) / a)
        late = full_extension_time(smooth, level) - (t0 - d)
        assert 0 <= late <= d - np.sqrt(d ** 2 - 0.25), (level, late)
    assert full_extension_time(smooth, level=1.0) == 7.0  # no frame below: the largest
    with pytest.raises(ValueError, match="level"):
        full_extension_time(smooth, level=0.0)
    with pytest.raises(ValueError, match="1-D"):
        full_extension_time(smooth[:1])


def test_registered_phase_at_a_sub_frame_peak():
    peak = full_extension_time(np.minimum(1.0, 0.2 + 0.2 * np.arange(10.0)))  # 3.975
    phase = registered_phase(10, peak).numpy()
    # Phase 0.5 at the landmark's time, between frames 3 and 4: every frame has the phase
    # of the continuous-time piecewise-linear map through (0, 0), (3.975, 0.5), (9, 1).
    t = np.arange(10.0)
    expected = np.where(t <= 3.975, 0.5 * t / 3.975, 0.5 + 0.5 * (t - 3.975) / 5.025)
    np.testing.assert_allclose(phase, expected, rtol=0, atol=1e-12)
    assert (0.5 - phase[3]) / (3.975 - 3) == pytest.approx(0.5 / 3.975)
    assert (phase[4] - 0.5) / (4 - 3.975) == pytest.approx(0.5 / 5.025)
    assert not np.isclose(phase, 0.5).any()  # no frame sits at the landmark


def _poses(h, s):
    """Poses ``f(phase) + h g(phase)`` at phases ``s (T,)``: a known linear dependence."""
    bump = torch.exp(-((s - 0.5) / 0.15) ** 2)
    return torch.stack([torch.sin(np.pi * s), bump * (1 + 2 * h), h * s, bump], dim=1)


def _linear_punches(heights, lengths, peaks):
    return [_poses(h, registered_phase(n, p)) for h, n, p in zip(heights, lengths, peaks)]


HEIGHTS = [0.0, 0.2, 0.4, 0.6]
LENGTHS = [40, 48, 44, 52]
PEAKS = [18, 25, 22, 27]


def test_phase_height_space_recovers_a_linear_dependence_on_height():
    Y = _linear_punches(HEIGHTS, LENGTHS, PEAKS)
    space = PhaseHeightSpace(Y, HEIGHTS, PEAKS, height_scale=0.1)
    # A punch between the captured heights, with the timing the space gives it.
    num_frames = 45
    truth = _poses(0.5, space.phase_at(num_frames, 0.5))
    new = space.synthesise(0.5, num_frames)
    # Ignoring height (the mean punch, h = 0.3) would be off by 2 * 0.2 at the peak of
    # channel 1; the regression across the four punches recovers the dependence.
    assert float((new - truth).abs().max()) < 0.05
    assert float((space.synthesise(0.3, num_frames) - truth).abs().max()) > 0.3


def test_a_representation_is_regressed_and_mapped_back():
    class Affine:
        """Y -> 2 Y + 1 per column: the GPLVM's standardisation undoes it exactly."""

        references = []

        def encode(self, Y):
            return 2 * Y + 1

        def decode(self, F, reference):
            self.references.append(reference)
            return (F - 1) / 2

    Y = _linear_punches(HEIGHTS, LENGTHS, PEAKS)
    plain = PhaseHeightSpace(Y, HEIGHTS, PEAKS, height_scale=0.1)
    coded = PhaseHeightSpace(Y, HEIGHTS, PEAKS, height_scale=0.1, representation=Affine())
    torch.testing.assert_close(coded.synthesise(0.5, 45), plain.synthesise(0.5, 45),
                               atol=1e-6, rtol=0)
    # decode starts from the training punches' mean first frame (a pose of Y, not of F).
    torch.testing.assert_close(Affine.references[-1], torch.stack([y[0] for y in Y]).mean(0))


def test_timing_is_the_phase_speed_regressed_with_the_poses_weights():
    space = PhaseHeightSpace(_linear_punches(HEIGHTS, LENGTHS, PEAKS), HEIGHTS, PEAKS,
                             height_scale=0.1)
    # By hand: each punch's phase speeds (frames per unit phase: peak / 0.5 before the
    # peak, (T - 1 - peak) / 0.5 after) on all its frames, and the GP mean with the fitted
    # kernel: mean s + k(z, Z) (K + noise I)^-1 (s - mean s), the RBF written out; the
    # first speed applies up to the peak phase, the second after it.
    Z = space.model.Z.detach().numpy()
    speeds = np.concatenate([np.tile([p / 0.5, (n - 1 - p) / 0.5], (n, 1))
                             for n, p in zip(LENGTHS, PEAKS)])
    b1 = float(space.model.signal_variance.detach())
    ell = float(space.model.lengthscale.detach())
    noise = float(space.model.noise_variance.detach())

    def kernel(a, b):
        return b1 * np.exp(-((a[:, None, :] - b[None, :, :]) ** 2).sum(-1) / (2 * ell ** 2))

    weights = np.linalg.solve(kernel(Z, Z) + noise * np.eye(len(Z)), speeds - speeds.mean(0))
    height = 0.3
    u = (height - np.mean(HEIGHTS)) / np.std(HEIGHTS) * 0.1

    def by_hand(phase):
        both = speeds.mean(0) + kernel(np.stack([phase, np.full(len(phase), u)], 1), Z) @ weights
        return np.where(phase <= 0.5, both[:, 0], both[:, 1])

    phase = np.linspace(0, 1, 7)
    np.testing.assert_allclose(space.phase_speed(torch.as_tensor(phase), height).numpy(),
                               by_hand(phase), rtol=1e-6)
    # The peak's frame is the integral of the phase speed up to the peak phase.
    fine = np.linspace(0, 0.5, 20001)
    speed = by_hand(fine)
    integral = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(fine)))
    assert space.peak_at(60, height) == pytest.approx(integral, abs=1e-3)
    # Between the training punches' peak frames (18-27), not the mean fraction of 60.
    assert 18 < space.peak_at(60, height) < 27
    phase_at = space.phase_at(60, height)
    assert phase_at[0] == 0 and phase_at[-1] == pytest.approx(1.0)
    assert bool((phase_at.diff() > 0).all())
    assert space.peak_at(12, 0.5) == pytest.approx(10.0)  # kept inside a short punch


def test_synthesise_solves_the_height_through_the_decoder():
    Y = _linear_punches(HEIGHTS, LENGTHS, PEAKS)
    space = PhaseHeightSpace(Y, HEIGHTS, PEAKS, height_scale=0.1)

    def peak_height(movement: torch.Tensor) -> float:  # channel 1 at its peak: ~1 + 2 h
        return float(movement[:, 1].max())

    asked = 1.0 + 2 * 0.45 - 0.05  # not what decoding at 0.45 gives
    assert abs(peak_height(space.synthesise(0.45, 45)) - asked) > 0.04
    assert peak_height(space.synthesise(asked, 45, peak_height)) == pytest.approx(asked,
                                                                                  abs=1e-4)


def test_cross_validated_scale_prefers_smooth_height_dependence_on_linear_data():
    Y = _linear_punches(HEIGHTS, LENGTHS, PEAKS)

    def error(new: torch.Tensor, j: int) -> float:
        return float((new - Y[j]).pow(2).mean())

    scale, errors = cross_validated_scale(Y, HEIGHTS, PEAKS, error, height_scales=(0.1, 3.0))
    # (Not by a wide margin: these noise-free punches' peak frames are not linear in
    # height, and the GP, fitted with almost no noise, extrapolates a held-out punch's
    # timing poorly.)
    assert scale == 0.1 and errors[0.1] < errors[3.0]
    with pytest.raises(ValueError, match=">= 3 punches"):
        cross_validated_scale(Y[:2], HEIGHTS[:2], PEAKS[:2], error)


@pytest.mark.slow
def test_phase_height_punches_of_the_cmu_take_move_at_captured_speeds():
    from motionlatent.experiments.punch_loo import (
        _phase_height_space,
        _Take,
        load_all_punches,
        plausibility,
    )

    take = _Take.from_punches(load_all_punches(shipped_mocap("cmu_14_03_excerpt.bvh")))
    space = _phase_height_space(take, list(range(len(take.Y))))
    height = 0.5 * (take.heights[1] + take.heights[2])
    new = space.synthesise(height, round(0.5 * (len(take.Y[1]) + len(take.Y[2]))),
                           take.peak_height)
    checks = plausibility(take, new, height)
    assert checks["peak_hand_speed"]["passed"], checks["peak_hand_speed"]
    assert checks["peak_height_error"]["value"] <= 0.02
