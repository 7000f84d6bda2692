"""Independent numpy references for the kinematics tests (no motionlatent code).

- ``puma_fk``: product of standard Denavit-Hartenberg transforms of Corke's PUMA 560 (d1 = 0).
- ``puma_ik``: closed-form IK of that model, derived here geometrically (arm plane + ZYZ
  wrist), returning each of the 8 branches by its indicators.
- ``planar_fk`` / ``planar_min_deviation``: the 3-link planar arm and a brute-force search for
  the minimiser of (q - q*)^T W (q - q*) along its one-dimensional self-motion manifold.
"""

from __future__ import annotations

import math

import numpy as np

# Standard DH rows (a, d, alpha) of Corke's PUMA 560 with d1 = 0.
PUMA_DH = [(0.0, 0.0, math.pi / 2), (0.4318, 0.0, 0.0), (0.0203, 0.15005, -math.pi / 2),
           (0.0, 0.4318, math.pi / 2), (0.0, 0.0, -math.pi / 2), (0.0, 0.0, 0.0)]
PUMA_LIMITS_DEG = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
PLANAR_LENGTHS = np.array([1.2, 1.0, 0.8])


def dh(theta: float, a: float, d: float, alpha: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def puma_fk(q: np.ndarray, upto: int = 6) -> np.ndarray:
    """(4, 4) pose of DH frame ``upto`` for one configuration q (6,)."""
    pose = np.eye(4)
    for theta, (a, d, alpha) in zip(q[:upto], PUMA_DH[:upto]):
        pose = pose @ dh(theta, a, d, alpha)
    return pose


def puma_ik(pose: np.ndarray, righty: bool, elbow_up: bool, flip: bool) -> np.ndarray | None:
    """Closed-form IK of the PUMA model on one branch; None if out of reach.

    Arm: the wrist centre p satisfies (px, py) = r (c1, s1) + d3 (s1, -c1) with the signed
    horizontal reach r (> 0: right-handed), and in the arm plane
    (r, pz) = a2 u(q2) + L u(q2 + q3 + phi), L = |(a3, d4)|, phi = atan2(d4, a3).
    Elbow up (right arm) means the elbow above the shoulder-wrist line: sin(q3 + phi) < 0;
    for the left arm the plane is mirrored. Wrist: R_36 = Rz(q4) Ry(-q5) Rz(q6) (ZYZ);
    not flipped means sin(q5) < 0 (Paul & Zhang's convention).
    """
    (_, _, _), (a2, _, _), (a3, d3, _), (_, d4, _) = PUMA_DH[:4]
    px, py, pz = pose[:3, 3]
    rho2 = px * px + py * py
    if rho2 < d3 * d3:
        return None
    r = math.sqrt(rho2 - d3 * d3) * (1.0 if righty else -1.0)
    q1 = math.atan2(py, px) - math.atan2(-d3, r)
    length, phi = math.hypot(a3, d4), math.atan2(d4, a3)
    cos_elbow = (r * r + pz * pz - a2 * a2 - length * length) / (2 * a2 * length)
    if abs(cos_elbow) > 1:
        return None
    sign = -1.0 if elbow_up == righty else 1.0  # sign of sin(q3 + phi)
    elbow = sign * math.acos(cos_elbow)
    q3 = elbow - phi
    q2 = math.atan2(pz, r) - math.atan2(length * math.sin(elbow),
                                         a2 + length * math.cos(elbow))
    q = np.array([q1, q2, q3, 0.0, 0.0, 0.0])
    wrist = puma_fk(q, upto=3)[:3, :3].T @ pose[:3, :3]
    beta = math.atan2(math.hypot(wrist[0, 2], wrist[1, 2]), wrist[2, 2])  # sin(beta) >= 0
    alpha = math.atan2(wrist[1, 2], wrist[0, 2])
    gamma = math.atan2(wrist[2, 1], -wrist[2, 0])
    q[3:] = (alpha, -beta, gamma)  # sin(q5) <= 0: not flipped
    if flip:
        q[3:] = (alpha + math.pi, beta, gamma + math.pi)
    return q


def wrap_into(q: np.ndarray, limits_rad: np.ndarray, reference: np.ndarray) -> np.ndarray | None:
    """Shift each angle by 2*pi*k into the limits, nearest to reference; None if impossible."""
    out = np.empty_like(q)
    for i, (angle, (lo, hi), ref) in enumerate(zip(q, limits_rad, reference)):
        candidates = [angle + 2 * math.pi * k for k in range(-3, 4)
                      if lo <= angle + 2 * math.pi * k <= hi]
        if not candidates:
            return None
        out[i] = min(candidates, key=lambda c: abs(c - ref))
    return out


def planar_fk(q: np.ndarray) -> np.ndarray:
    """(..., 2) tip positions of the planar arm."""
    angles = np.cumsum(q, axis=-1)
    return np.stack([(PLANAR_LENGTHS * np.cos(angles)).sum(-1),
                     (PLANAR_LENGTHS * np.sin(angles)).sum(-1)], axis=-1)


def _manifold(x: np.ndarray, phi: np.ndarray, q_star: np.ndarray) -> np.ndarray:
    """(2, len(phi), 3) configurations reaching x with last-link angle phi (both elbows)."""
    l1, l2, l3 = PLANAR_LENGTHS
    wrist = x[None, :] - l3 * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    cos2 = ((wrist ** 2).sum(1) - l1 ** 2 - l2 ** 2) / (2 * l1 * l2)
    out = np.full((2, len(phi), 3), np.nan)
    for k, sign in enumerate((1.0, -1.0)):
        q2 = sign * np.arccos(np.clip(cos2, -1, 1))
        q1 = np.arctan2(wrist[:, 1], wrist[:, 0]) - np.arctan2(l2 * np.sin(q2),
                                                                l1 + l2 * np.cos(q2))
        q = np.stack([q1, q2, phi - q1 - q2], axis=1)
        q = q_star + (q - q_star + math.pi) % (2 * math.pi) - math.pi  # nearest to q*
        q[np.abs(cos2) > 1] = np.nan
        out[k] = q
    return out


def planar_min_deviation(x: np.ndarray, q_star: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Brute-force minimiser of (q - q*)^T W (q - q*) subject to planar_fk(q) = x.

    Searches the whole self-motion manifold (last-link angle phi in [-pi, pi), both elbow
    signs) on a grid of 20000 angles, then refines around the best one on a grid 10^4 times
    finer; the result is accurate to about 1e-6 rad.
    """
    phi = np.linspace(-math.pi, math.pi, 20000, endpoint=False)
    cost = lambda q: (((q - q_star) ** 2) * weights).sum(-1)  # noqa: E731
    configs = _manifold(x, phi, q_star)
    branch, index = np.unravel_index(np.nanargmin(cost(configs)), cost(configs).shape)
    step = phi[1] - phi[0]
    fine = phi[index] + np.linspace(-2 * step, 2 * step, 40001)
    configs = _manifold(x, fine, q_star)[branch]
    return configs[np.nanargmin(cost(configs))]
