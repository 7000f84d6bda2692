"""Pure tensor cores of the DMPs: forcing targets, ridge regression, discretisation, stepping.

Everything here works on the *error coordinates* of the transformation system in
*normalised time* ``u = t / tau_eff`` (see :mod:`motionlatent.dmp`):

    de/du = v,    dv/du = -a_v b_v e - a_v v + F(u),

with ``e = z - g`` (discrete) or ``e = z - z_m`` (periodic) and the forcing input
``F = s f(xi)`` or ``F = A f(phi)``. The state ``x = (e, v)`` is stored last, ``(..., 2)``.
The system is linear, so one step of any integrator is an affine map
``x_{k+1} = Phi x_k + sum_j Gamma_j F(u_k + c_j h)``; :func:`discretise` computes
``Phi`` and ``Gamma`` once and the DMPs reuse them for every trajectory of a batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import torch

#: Where the DMPs' time grids, basis features, transition matrices and unit responses are
#: computed: float64 on the CPU, whatever device a policy's data are on. They are tiny and
#: sequential (a rollout's unit response is a ``T``-step recurrence of 2x2 matrices: ``T``
#: kernel launches on a GPU); their products with the data run on the data's device
#: (``motionlatent.devices``).
HOST = {"dtype": torch.float64, "device": "cpu"}

Integrator = Literal["central", "euler", "rk4"]

INTEGRATORS: tuple[str, ...] = ("central", "euler", "rk4")

# Fractions of one substep at which each integrator evaluates the forcing input.
_EVAL_OFFSETS: dict[str, tuple[float, ...]] = {
    "central": (0.0, 1.0),
    "euler": (0.0,),
    "rk4": (0.0, 0.5, 1.0),
}

# Rollouts of a periodic DMP start on the limit cycle: the free response of the
# transformation system is integrated away until it has shrunk below this factor.
_TRANSIENT_DECAY = 1e-20


def _forcing_taps(h: float, a_v: float, b_v: float) -> tuple[float, float, float]:
    # F_k = c_minus e_{k-1} + c_zero e_k + c_plus e_{k+1}: the central second difference, the
    # damping on the central first difference and the spring, as one 3-tap filter.
    return (1.0 / h**2 - 0.5 * a_v / h, a_v * b_v - 2.0 / h**2, 1.0 / h**2 + 0.5 * a_v / h)


def forcing_targets(e: torch.Tensor, h: float, a_v: float, b_v: float) -> torch.Tensor:
    """Forcing input that makes the central-difference scheme reproduce samples exactly.

    Inverts ``(e_{k+1} - 2 e_k + e_{k-1}) / h^2 = -a_v b_v e_k - a_v v_k + F_k`` with the
    central-difference velocity ``v_k = (e_{k+1} - e_{k-1}) / (2 h)``. These are the usual
    finite-difference targets of DMP imitation, but read as the inverse of the discrete-time
    system that ``integrator="central"`` rolls out (:func:`discretise`), so a policy whose
    basis reproduces ``F`` reproduces ``e`` to rounding instead of to ``O(h^2)``.

    Args:
        e: ``(..., T, D)`` error coordinates sampled every ``h`` units of normalised time,
            ``T >= 3``.
        h: sample spacing in normalised time (``dt / tau_eff``).
        a_v: damping gain of the transformation system.
        b_v: spring gain (relative to ``a_v``).

    Returns:
        ``(..., T - 2, D)`` forcing targets at the interior samples ``k = 1 .. T - 2``.
    """
    c_minus, c_zero, c_plus = _forcing_taps(h, a_v, b_v)
    return c_minus * e[..., :-2, :] + c_zero * e[..., 1:-1, :] + c_plus * e[..., 2:, :]


def forcing_regression(
    Y: torch.Tensor,
    anchor: torch.Tensor,
    scale: torch.Tensor | None,
    features: torch.Tensor,
    h: float,
    a_v: float,
    b_v: float,
    ridge: float = 1e-8,
) -> torch.Tensor:
    """Ridge regression of the forcing targets of ``e = (Y - anchor) / scale`` on a basis.

    Equal to ridge least squares of ``forcing_targets(e, h, a_v, b_v)`` on
    ``features[1:-1]`` (the interior samples), but without forming the targets: they are a
    3-tap filter ``F = D e``, so the normal equations' right-hand side
    ``X^T D e = (D^T X)^T e`` is one matrix product of the data with filtered features.
    The ``(K, K)`` system ``(X^T X + lam I) w = X^T F`` with
    ``lam = ridge * mean(diag(X^T X))`` (independent of the features' scale) is solved by
    one Cholesky factorisation shared by all series, in float64.

    Args:
        Y: ``(B, T, D)`` samples, every ``h`` units of normalised time.
        anchor: ``(B, D)`` goal or baseline subtracted from ``Y``.
        scale: ``(B, D)`` forcing scale dividing ``Y - anchor``, or ``None`` for 1.
        features: ``(T, K)`` forcing features at the samples (device of ``Y``).
        h: sample spacing in normalised time.
        a_v: damping gain.
        b_v: spring gain.
        ridge: relative Tikhonov regularisation, ``>= 0``.

    Returns:
        ``(B, D, K)`` float64 weights.
    """
    x = features.to(torch.float64)
    interior = x[1:-1]
    c_minus, c_zero, c_plus = _forcing_taps(h, a_v, b_v)
    filtered = torch.zeros_like(x)  # D^T X, (T, K)
    filtered[:-2] += c_minus * interior
    filtered[1:-1] += c_zero * interior
    filtered[2:] += c_plus * interior
    y = Y.to(torch.float64)
    rhs = torch.einsum("btd,tk->bdk", y, filtered) - anchor.to(y)[..., None] * filtered.sum(0)
    if scale is not None:
        rhs = rhs / scale.to(y)[..., None]
    gram = interior.T @ interior
    gram = gram + ridge * gram.diagonal().mean() * torch.eye(
        gram.shape[0], dtype=gram.dtype, device=gram.device
    )
    chol = torch.linalg.cholesky(gram)
    flat = rhs.reshape(-1, rhs.shape[-1]).T
    return torch.cholesky_solve(flat, chol).T.reshape(rhs.shape)


def central_initial_velocity(
    e0: torch.Tensor, e1: torch.Tensor, forcing0: torch.Tensor, h: float, a_v: float, b_v: float
) -> torch.Tensor:
    """Initial velocity whose first central-difference step lands exactly on ``e1``.

    Solves ``e1 = e0 + h v0 + h^2 / 2 (-a_v b_v e0 - a_v v0 + F0)`` for ``v0``: the
    first step of ``integrator="central"``. With it, a rollout from ``(e0, v0)`` passes
    through the second demonstrated sample; it is a second-order estimate of the
    demonstrated initial velocity.

    Args:
        e0: ``(...)`` first sample (error coordinates).
        e1: ``(...)`` second sample.
        forcing0: ``(...)`` forcing input of the fitted policy at the first sample.
        h: sample spacing in normalised time.
        a_v: damping gain.
        b_v: spring gain.

    Returns:
        ``(...)`` initial velocity ``v0`` (per unit normalised time).
    """
    return (e1 - e0 - 0.5 * h**2 * (forcing0 - a_v * b_v * e0)) / (h * (1.0 - 0.5 * a_v * h))


def _central_substep(x: torch.Tensor, forcing: torch.Tensor, m: torch.Tensor, h: float):
    # Newmark beta = 0, gamma = 1/2, which is algebraically the central-difference method:
    # it keeps (e_{k+1} - 2 e_k + e_{k-1}) / h^2 equal to the acceleration at k, the relation
    # that forcing_targets inverts. Implicit in v only, and linearly so: solved in closed form.
    e, v = x[..., 0], x[..., 1]
    a0 = m[1, 0] * e + m[1, 1] * v + forcing[..., 0]
    e_next = e + h * v + 0.5 * h**2 * a0
    v_next = (v + 0.5 * h * (a0 + m[1, 0] * e_next + forcing[..., 1])) / (1.0 - 0.5 * h * m[1, 1])
    return torch.stack((e_next, v_next), dim=-1)


def _euler_substep(x: torch.Tensor, forcing: torch.Tensor, m: torch.Tensor, h: float):
    return x + h * _rate(x, forcing[..., 0], m)


def _rk4_substep(x: torch.Tensor, forcing: torch.Tensor, m: torch.Tensor, h: float):
    k1 = _rate(x, forcing[..., 0], m)
    k2 = _rate(x + 0.5 * h * k1, forcing[..., 1], m)
    k3 = _rate(x + 0.5 * h * k2, forcing[..., 1], m)
    k4 = _rate(x + h * k3, forcing[..., 2], m)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _rate(x: torch.Tensor, forcing: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    rate = x @ m.T
    return torch.stack((rate[..., 0], rate[..., 1] + forcing), dim=-1)


_SUBSTEPS = {"central": _central_substep, "euler": _euler_substep, "rk4": _rk4_substep}


def system_matrix(a_v: float, b_v: float) -> torch.Tensor:
    """``(2, 2)`` float64 matrix ``M`` of the free system ``dx/du = M x``, ``x = (e, v)``."""
    return torch.tensor([[0.0, 1.0], [-a_v * b_v, -a_v]], **HOST)


def discretise(
    a_v: float, b_v: float, h: float, integrator: Integrator = "central", substeps: int = 1
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One step of ``integrator`` as an affine map of the state and the forcing samples.

    The step of length ``h`` (normalised time) is split into ``substeps`` substeps; it is
    ``x_{k+1} = Phi x_k + sum_j Gamma_j F(u_k + offsets_j h)``. Because every integrator
    here is linear in ``(x, F)``, ``Phi`` and ``Gamma`` are read off by stepping unit
    states and unit inputs, so the three schemes are written once, as textbook substeps.

    Args:
        a_v: damping gain, ``> 0``.
        b_v: spring gain, ``> 0``.
        h: step in normalised time, ``> 0``.
        integrator: ``"central"`` (central differences; the scheme the fit inverts),
            ``"euler"`` (explicit Euler) or ``"rk4"`` (classic Runge-Kutta).
        substeps: substeps per step, ``>= 1``.

    Returns:
        ``(Phi, Gamma, offsets)``: ``(2, 2)`` transition matrix, ``(E, 2)`` input gains and
        ``(E,)`` evaluation times as fractions of the step, all float64.

    Raises:
        ValueError: unknown integrator, bad ``substeps``, or a step at which the scheme is
            unstable (spectral radius of ``Phi`` >= 1).
    """
    if integrator not in _SUBSTEPS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be a positive int, got {substeps!r}")
    local = _EVAL_OFFSETS[integrator]
    num_eval = substeps * len(local)
    m = system_matrix(a_v, b_v)
    hs = h / substeps
    # Rows 0 and 1 follow the unit states with no input, row 2 + j the zero state driven by
    # a unit forcing sample j.
    x = torch.zeros(2 + num_eval, 2, **HOST)
    x[0, 0] = x[1, 1] = 1.0
    for step in range(substeps):
        forcing = torch.zeros(2 + num_eval, len(local), **HOST)
        for i in range(len(local)):
            forcing[2 + step * len(local) + i, i] = 1.0
        x = _SUBSTEPS[integrator](x, forcing, m, hs)
    phi = x[:2].T.contiguous()
    gamma = x[2:].contiguous()
    offsets = torch.tensor(
        [(step + c) / substeps for step in range(substeps) for c in local], **HOST
    )
    radius = torch.linalg.eigvals(phi).abs().max().item()
    if radius >= 1.0:
        raise ValueError(
            f"integrator {integrator!r} is unstable at step h = {h:.4g} (normalised time) with "
            f"{substeps} substep(s) (spectral radius {radius:.4f}); use a smaller dt or more "
            "substeps"
        )
    return phi, gamma, offsets


def settling_steps(phi: torch.Tensor) -> int:
    """Steps after which the free response of ``x_{k+1} = Phi x_k`` has decayed below 1e-20.

    From the spectral radius ``rho`` of ``Phi``: ``rho^n = 1e-20``, doubled as a margin for
    the polynomial growth of a (nearly) repeated root (the critically damped default).
    """
    radius = torch.linalg.eigvals(phi).abs().max().item()
    return 2 * math.ceil(math.log(_TRANSIENT_DECAY) / math.log(radius))


def propagate(
    phi: torch.Tensor,
    x0: torch.Tensor,
    increments: torch.Tensor,
    hook: Callable[[int, torch.Tensor], torch.Tensor] | None = None,
) -> torch.Tensor:
    """Run ``x_{k+1} = Phi x_k + increments_k`` from ``x0``, optionally editing each state.

    Args:
        phi: ``(2, 2)`` transition matrix (dtype and device of ``x0``).
        x0: ``(..., 2)`` initial state.
        increments: ``(..., S, 2)`` input contribution of each step (broadcastable to
            ``x0``'s batch shape).
        hook: optional ``hook(k, x_k) -> x_k`` applied to the state at sample ``k`` before
            it is recorded and propagated (perturbations).

    Returns:
        ``(..., S + 1, 2)`` states at the samples ``0 .. S``.
    """
    phi_t = phi.T
    states = []
    x = x0
    for k in range(increments.shape[-2] + 1):
        if hook is not None:
            x = hook(k, x)
        states.append(x)
        if k < increments.shape[-2]:
            x = x @ phi_t + increments[..., k, :]
    return torch.stack(states, dim=-2)


def estimate_frequency(
    Y: torch.Tensor, dt: float, max_subharmonic: int = 4, max_harmonics: int = 20
) -> float:
    """Fundamental angular frequency shared by a batch of periodic demonstrations.

    1. Coarse: the peak of the power spectrum summed over all trajectories and dims
       (mean removed, zero-padded to 8x the next power of two).
    2. The fundamental may lie below the peak (a figure-8's second component oscillates at
       twice the first's frequency and can dominate the spectrum), so the candidates are
       ``peak / m`` for ``m = 1 .. max_subharmonic``.
    3. Each candidate is refined on the residual of a least-squares Fourier series: the
       candidate and its harmonics up to the top frequency of the data (where a
       Hann-windowed spectrum has gathered all but 1e-8 of the energy), at most
       ``max_harmonics * m`` of them (and below 0.9 Nyquist). A grid over +- one spectral
       bin (never to periods longer than the record, where any smooth signal fits) is
       zoomed in on its best point (:func:`_zoom_minimum`).
    4. The answer is the fastest candidate whose residual is within a factor 2 (plus 1e-9 of
       the signal energy) of the best: slower candidates reach that residual only by also
       containing the true fundamental's harmonics.

    The least-squares refinement makes the estimate accurate far below one spectral bin,
    also for a demonstration of exactly one period (the Fourier series of a wrong period
    cannot close the loop): noise-free test signals give ``omega`` to ~1e-14 relative.

    Args:
        Y: ``(B, T, D)`` demonstrations sampled every ``dt``, all at the same frequency.
        dt: sample spacing (time units).
        max_subharmonic: largest divisor ``m`` of the spectral peak considered.
        max_harmonics: cap on the harmonics of a candidate, per unit of ``m``.

    Returns:
        Angular frequency ``omega`` in rad per time unit.

    Raises:
        ValueError: constant data, or no candidate with a full period inside the data.
    """
    y = Y.detach().to(torch.float64).cpu()
    num_samples = y.shape[1]
    # Series as columns: (T, B * D), mean removed.
    series = (y - y.mean(dim=1, keepdim=True)).transpose(0, 1).reshape(num_samples, -1)
    energy = series.square().sum().item()
    if energy == 0.0:
        raise ValueError("cannot estimate a frequency from constant demonstrations")
    # Summed power spectra and least-squares residuals only depend on S S^T: work with a
    # factor of it that has few columns, whatever the batch size.
    reduced = _column_space(series)
    num_fft = 8 * 2 ** math.ceil(math.log2(num_samples))
    frequencies = 2.0 * math.pi * torch.fft.rfftfreq(num_fft, d=dt, **HOST)
    power = torch.fft.rfft(reduced, n=num_fft, dim=0).abs().square().sum(dim=1)
    omega_peak = frequencies[1 + int(torch.argmax(power[1:]).item())].item()
    window = torch.hann_window(num_samples, periodic=False, **HOST)[:, None]
    windowed = torch.fft.rfft(reduced * window, n=num_fft, dim=0).abs().square().sum(dim=1)
    cumulative = windowed.cumsum(0) / windowed.sum()
    top = frequencies[int(torch.searchsorted(cumulative, 1.0 - 1e-8).clamp(max=num_fft // 2))]
    top = top.item()
    raw_bin = 2.0 * math.pi / (num_samples * dt)
    # A period longer than the record fits any smooth signal: search at most one sample
    # beyond it (a record of exactly one period, endpoint excluded, lies at T * dt).
    slowest = 2.0 * math.pi / ((num_samples + 1) * dt)
    t = torch.arange(num_samples, **HOST) * dt

    def residuals(omegas: torch.Tensor, num_harmonics: int) -> torch.Tensor:
        harmonics = torch.arange(1, num_harmonics + 1, **HOST)
        phase = omegas[:, None, None] * t[:, None] * harmonics  # (G, T, H)
        design = torch.cat((torch.ones_like(phase[..., :1]), phase.cos(), phase.sin()), dim=-1)
        # Normal equations by Cholesky (a Fourier design over >= 1 period is well
        # conditioned; batched Cholesky is far cheaper than QR on small shared CPUs). The
        # residual vector itself is summed: no cancellation near the optimum.
        chol, info = torch.linalg.cholesky_ex(design.mT @ design)
        coefficients = torch.cholesky_solve(design.mT @ reduced, chol)
        residual = (reduced - design @ coefficients).square().sum(dim=(1, 2))
        return torch.where(info == 0, residual, torch.inf)

    candidates = []
    for m in range(1, max_subharmonic + 1):
        omega_m = omega_peak / m
        lo, hi = max(omega_m - raw_bin / m, slowest), omega_m + raw_bin / m
        below_nyquist = math.floor(0.9 * math.pi / (dt * hi))
        num_harmonics = min(max_harmonics * m, max(1, math.ceil(top / omega_m)), below_nyquist)
        if lo >= hi or num_harmonics < 1 or 2 * num_harmonics + 1 > num_samples // 2:
            break
        # Short records bias the spectral peak by up to about a bin: scan +- one bin, then
        # zoom in on the best grid point until the bracket is at rounding level.
        best, residual = _zoom_minimum(lambda w, n=num_harmonics: residuals(w, n), lo, hi)
        candidates.append((best, residual))
        if candidates[-1][1] <= 1e-9 * energy:
            break  # explains the data: no slower candidate can be preferred (rule 4)
    if not candidates:
        raise ValueError(
            "cannot estimate a frequency: the demonstrations hold less than one period of their "
            "dominant oscillation, or too few samples; pass omega or period"
        )
    floor = 2.0 * min(r for _, r in candidates) + 1e-9 * energy
    return next(omega for omega, r in candidates if r <= floor)


def _zoom_minimum(
    fn: Callable[[torch.Tensor], torch.Tensor], lo: float, hi: float, rtol: float = 1e-13
) -> tuple[float, float]:
    """Minimise a unimodal-near-its-minimum 1-D function evaluated in batches.

    A 65-point scan of ``[lo, hi]`` picks the basin; each round re-grids (9 points) the
    bracket between the best point's neighbours, which keeps the minimum and shrinks 4x,
    until the vertex of the parabola through the best point and its neighbours (exact at
    the quadratic bottom of a least-squares residual) moves by less than ``rtol``. A
    handful of batched calls, which matters on busy shared CPUs where each call costs far
    more than its arithmetic.

    Returns:
        ``(x, fn(x))`` at the minimiser.
    """
    grid = torch.linspace(lo, hi, 65, **HOST)
    previous = math.inf
    for _ in range(60):
        values = fn(grid)
        i = int(torch.argmin(values))
        x = grid[i].item()
        if 0 < i < grid.numel() - 1:
            f0, f1, f2 = values[i - 1 : i + 2].tolist()
            if f0 - 2 * f1 + f2 > 0:
                x += 0.5 * (grid[1] - grid[0]).item() * (f0 - f2) / (f0 - 2 * f1 + f2)
        if abs(x - previous) <= rtol * abs(x):
            break
        previous = x
        left, right = grid[max(i - 1, 0)].item(), grid[min(i + 1, grid.numel() - 1)].item()
        grid = torch.linspace(left, right, 9, **HOST)
    return x, fn(torch.tensor([x], **HOST)).item()


def _column_space(series: torch.Tensor) -> torch.Tensor:
    """``(T, r)`` factor ``F`` with ``F F^T = S S^T`` for ``S = series (T, N)``, ``r <= T``.

    ``S`` itself when ``N <= T``; otherwise the eigenvectors of ``S S^T`` with eigenvalues
    above 1e-14 of the largest, scaled by their square roots (numerically the same spectra
    and least-squares residuals, ``|S - Q Q^T S| = |F - Q Q^T F|`` for any orthonormal Q).
    """
    if series.shape[1] <= series.shape[0]:
        return series
    eigenvalues, eigenvectors = torch.linalg.eigh(series @ series.T)
    keep = eigenvalues > 1e-14 * eigenvalues[-1]
    return eigenvectors[:, keep] * eigenvalues[keep].sqrt()


def similarity_maps(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``(..., D, D)`` similarities ``A = (|v| / |u|) R`` with ``A u = v``, batched over ``...``.

    ``R`` is the rotation in the plane of ``u`` and ``v`` that turns ``u``'s direction into
    ``v``'s and leaves the complement alone (Rodrigues: ``R = I + K + K^2 / (1 + cos)`` with
    ``K = b a^T - a b^T`` for the unit vectors ``a``, ``b``). For opposite directions any
    plane through ``u`` would do: the half turn in the plane of ``u`` and the coordinate
    axis least aligned with it is taken, so the choice is deterministic; in one dimension
    the map is the ratio ``v / u``. ``v = 0`` gives ``A = 0``.

    Args:
        u, v: ``(..., D)``, broadcast against each other; ``|u| > 0``.

    Raises:
        ValueError: if some ``u`` is zero (no direction to turn).
    """
    u, v = torch.broadcast_tensors(u, v)
    nu = torch.linalg.vector_norm(u, dim=-1, keepdim=True)
    nv = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
    if bool((nu == 0).any()):
        raise ValueError("similarity_maps needs non-zero u (the direction to turn from)")
    if u.shape[-1] == 1:
        return (v / u)[..., None]
    a = u / nu
    b = torch.where(nv > 0, v / torch.where(nv > 0, nv, 1.0), a)
    cos = (a * b).sum(-1)[..., None, None]
    eye = torch.eye(u.shape[-1], dtype=u.dtype, device=u.device)
    K = b[..., :, None] * a[..., None, :] - a[..., :, None] * b[..., None, :]
    opposite = cos[..., 0, 0] < -1 + 1e-12
    R = eye + K + K @ K / torch.where(opposite[..., None, None], 1.0, 1 + cos)
    if bool(opposite.any()):  # rare: a loop over those only
        for index in opposite.nonzero().tolist():
            a_i = a[tuple(index)]
            axis = torch.zeros_like(a_i)
            axis[int(a_i.abs().argmin())] = 1.0
            perp = axis - (axis @ a_i) * a_i
            perp = perp / torch.linalg.vector_norm(perp)
            R[tuple(index)] = eye - 2 * (torch.outer(a_i, a_i) + torch.outer(perp, perp))
    return (nv / nu)[..., None] * R
