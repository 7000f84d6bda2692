"""Periodic (rhythmic) DMP: oscillations with modifiable amplitude and baseline."""

from __future__ import annotations

import logging
import math
from typing import Any

import torch

from motionlatent._checks import check_positive
from motionlatent.dmp.base import DMPBase, Perturbation, check_demonstrations
from motionlatent.dmp.basis import VonMisesBasis
from motionlatent.dmp.functional import (
    HOST,
    Integrator,
    estimate_frequency,
    forcing_regression,
    settling_steps,
)

logger = logging.getLogger(__name__)


class PeriodicDMP(DMPBase):
    """Batched periodic DMP, one transformation system per ``(trajectory, dim)``.

    METHOD.md's equations, with the effective time constant ``tau_eff = tau / omega``
    (``omega`` the demonstration's angular frequency, rad per time unit):

        tau_eff dv/dt = a_v (b_v (z_m - z) - v) + A f(phi)
        tau_eff dz/dt = v
        tau dphi/dt   = omega,            phi(0) = 0 at the first demonstrated sample
        f(phi)        = sum_i psi_i(phi) w_i / sum_i psi_i(phi)
        psi_i(phi)    = exp(-h (1 - cos(phi - c_i)))

    As in Ijspeert et al. (2013) the transformation system runs in units of ``1 / omega``
    (``tau_eff`` = period / 2 pi at ``tau = 1``), so its gains do not depend on the data's
    time units or frequency; ``tau = 2`` halves the frequency.

    ``fit`` sets the baseline ``z_m`` to the data mean and the amplitude ``A = 1`` (the
    weights carry the demonstrated amplitude), computes forcing targets by central
    differences (exactly the discrete-time system of ``integrator="central"``) and the
    weights by ridge regression. The frequency is given (``omega`` or ``period``) or
    estimated by :func:`~motionlatent.dmp.functional.estimate_frequency`; all
    demonstrations of one ``fit`` share it (fit different frequencies separately).

    Initial state: every rollout starts *on the limit cycle*. The free response of the
    transformation system decays (``a_v > 0``), so integrating from the zero state for as
    many steps before sample 0 as it takes the transient to fall below 1e-20
    (:func:`~motionlatent.dmp.functional.settling_steps`) lands exactly on the periodic
    steady state at ``phi = 0``. Consequences: the fitted rollout reproduces the
    demonstration sample by sample from ``t = 0`` (no transient, no lag), and because the
    system is linear a modulated rollout is exactly ``z_m + A (z_fit - z_m_demo)``, the
    demonstrated oscillation scaled by ``A`` about the new baseline.

    Args:
        num_basis: von Mises basis functions per dimension (centres evenly spaced in phase).
        a_v: damping gain.
        b_v: spring gain; ``None`` gives critical damping, ``a_v / 4``.
        tau: temporal scale relative to the demonstration.
        overlap: activation of a basis function at its neighbour's centre.
        ridge: relative ridge regularisation of the weight fit.
        integrator: ``"central"``, ``"euler"`` or ``"rk4"``.
        substeps: integrator substeps per output sample.

    Example:
        >>> t = torch.arange(200, dtype=torch.float64) * 0.01
        >>> Y = torch.stack((torch.sin(math.pi * t), torch.sin(2 * math.pi * t)), -1)[None]
        >>> dmp = PeriodicDMP().fit(Y, dt=0.01)  # frequency estimated: pi rad/s
        >>> round(dmp.period, 6)
        2.0
        >>> z, v = dmp.modulate(A=0.5).rollout()  # half the figure-8, (1, 200, 2)

    References:
        Ijspeert, Nakanishi, Hoffmann, Pastor & Schaal (2013), Dynamical movement
        primitives: learning attractor models for motor behaviors, Neural Computation 25(2),
        https://doi.org/10.1162/NECO_a_00393.
        Bitzer, Havoutis & Vijayakumar (2008), Synthesising novel movements through latent
        space modulation of scalable control policies, SAB 2008.
    """

    z_m: torch.Tensor | None
    A: torch.Tensor | None

    _fitted_scalars = ("dt", "duration", "omega")
    _modulation = ("z_m", "A")

    def __init__(
        self,
        num_basis: int = 50,
        a_v: float = 25.0,
        b_v: float | None = None,
        tau: float = 1.0,
        overlap: float = 0.5,
        ridge: float = 1e-8,
        integrator: Integrator = "central",
        substeps: int = 1,
    ) -> None:
        hparams = dict(
            num_basis=num_basis,
            a_v=a_v,
            b_v=b_v,
            tau=tau,
            overlap=overlap,
            ridge=ridge,
            integrator=integrator,
            substeps=substeps,
        )
        basis = VonMisesBasis(num_basis, overlap)
        super().__init__(basis, hparams, a_v, b_v, tau, integrator, substeps, ridge)

    @property
    def period(self) -> float:
        """Period of the fitted oscillation at ``tau = 1`` (time units)."""
        self._check_fitted()
        return 2.0 * math.pi / self.omega

    def fit(
        self,
        Y: torch.Tensor,
        dt: float | None = None,
        t: torch.Tensor | None = None,
        omega: float | None = None,
        period: float | None = None,
    ) -> PeriodicDMP:
        """Fit one periodic policy per demonstration and dimension (in place).

        Sets ``weights`` ``(B, D, K)``, ``z_m = Y.mean(1)``, ``A = 1``, ``omega`` and the
        demonstration's ``dt`` and duration.

        Args:
            Y: ``(B, T, D)`` demonstrations covering at least one period.
            dt: sample spacing (time units); see ``t``.
            t: ``(T,)`` uniformly spaced time stamps instead of ``dt``. With neither, the
                demonstration lasts one time unit.
            omega: angular frequency (rad per time unit), shared by the batch.
            period: period instead of ``omega``. With neither, ``omega`` is estimated.

        Returns:
            ``self``.

        Raises:
            TypeError, ValueError: bad ``Y`` or sampling, inconsistent ``omega``/``period``,
                fewer than 2 samples per period, less than one period of data, or too coarse
                a sampling for the integrator to be stable (with the default gains
                ``central`` needs about 44 samples per period; the message gives the largest
                stable ``a_v``).
        """
        Y, dt = check_demonstrations(Y, dt, t)
        num_samples = Y.shape[1]
        omega = self._frequency(Y, dt, omega, period)
        h = omega * dt
        if h >= math.pi:
            raise ValueError(
                f"omega * dt = {h:.4g} >= pi: fewer than 2 samples per period (aliasing)"
            )
        self._check_stable_at(h)
        if (num_samples - 1) * h < 2.0 * math.pi - 2.0 * h:
            raise ValueError(
                f"a periodic demonstration must cover at least one period: {num_samples} "
                f"samples at dt = {dt:.4g} cover {(num_samples - 1) * h / (2 * math.pi):.3f} "
                f"periods of {2 * math.pi / omega:.4g}"
            )
        with torch.no_grad():
            Y = Y.detach()
            z_m = Y.mean(dim=1, dtype=torch.float64)
            features = self._features(h * torch.arange(num_samples, **HOST))
            weights = forcing_regression(
                Y, z_m, None, features.to(Y.device), h, self.a_v, self.b_v, self.ridge
            )
        scalars = {"dt": dt, "duration": (num_samples - 1) * dt, "omega": omega}
        self._set_fit(weights.to(Y.dtype), scalars, z_m=z_m, A=torch.ones_like(z_m))
        return self

    def modulate(self, A: Any = None, z_m: Any = None, tau: float | None = None) -> PeriodicDMP:
        """A new policy with another amplitude, baseline or temporal scale; weights shared.

        Args:
            A: amplitude relative to the demonstration's (``1`` reproduces it; ``0`` rests
                at ``z_m``; negative values mirror the oscillation about ``z_m``),
                broadcastable to ``(B, D)``.
            z_m: baseline, broadcastable to ``(B, D)``.
            tau: temporal scale relative to the demonstration (``2`` halves the frequency).

        Returns:
            The modulated :class:`PeriodicDMP`.
        """
        replacements = {}
        if A is not None:
            replacements["A"] = self._state_argument(A, "A")
        if z_m is not None:
            replacements["z_m"] = self._state_argument(z_m, "z_m")
        return self._derived(tau, **replacements)

    def rollout(
        self,
        num_steps: int | None = None,
        dt: float | None = None,
        *,
        A: Any = None,
        z_m: Any = None,
        tau: float | None = None,
        perturbation: Perturbation | None = None,
        integrator: Integrator | None = None,
        substeps: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrate the policies from the limit cycle at ``phi = 0``.

        Args:
            num_steps: number of output samples ``T``; defaults to the demonstration's
                duration times ``tau`` at ``dt`` (with the defaults: the demo's sampling).
            dt: output sample spacing; defaults to the demonstration's.
            A: amplitude override (as in :meth:`modulate`).
            z_m: baseline override.
            tau: temporal scale override.
            perturbation: ``{step: (delta_z, delta_v)}`` kicks added to the state at those
                samples, or a callable ``(step, z, v) -> (z, v)`` applied at every sample
                (``z``, ``v`` of shape ``(B, D)``); the edited state is recorded and
                integrated on.
            integrator: override of the module's integrator.
            substeps: override of the module's substeps.

        Returns:
            ``(z, v)``, each ``(B, T, D)``: positions and velocity states
            ``v = tau_eff dz/dt``, in the dtype/device of the weights.
        """
        policy = self
        if A is not None or z_m is not None or tau is not None:
            policy = self.modulate(A=A, z_m=z_m, tau=tau)
        return policy._rollout(num_steps, dt, perturbation, integrator, substeps)

    def estimate_modulation(self, Y: torch.Tensor, dt: float | None = None) -> dict[str, Any]:
        """Amplitude and baseline that make this policy imitate another oscillation.

        Per ``(trajectory, dim)``, the least-squares fit ``Y ~ z_m + A r`` with ``r`` this
        policy's limit cycle at unit amplitude about 0, sampled like ``Y`` from ``phi = 0``
        (``Y`` must share the demonstration's frequency and start phase). Over whole
        periods this is ``z_m = mean(Y)`` and ``A`` = the least-squares scale of the
        centred signal against the centred reproduction. A dimension whose learnt cycle is
        constant keeps ``A = 1``.

        Args:
            Y: ``(B', T', D)`` target oscillations (broadcast against this policy's batch).
            dt: their sample spacing; defaults to the demonstration's.

        Returns:
            ``{"A": (B, D), "z_m": (B, D)}``; use ``policy.modulate(**est)`` and roll out
            ``T'`` steps.
        """
        self._check_fitted()
        Y, dt = check_demonstrations(Y, self.dt if dt is None else dt, None)
        if Y.shape[2] != self.num_dims:
            raise ValueError(f"Y must have {self.num_dims} dims, got shape {tuple(Y.shape)}")
        with torch.no_grad():
            unit = self.modulate(A=1.0, z_m=0.0)
            r, _ = unit.rollout(num_steps=Y.shape[1], dt=dt)
            y = Y.detach().to(r)
            r_mean, y_mean = r.mean(dim=1, keepdim=True), y.mean(dim=1, keepdim=True)
            covariance = ((r - r_mean) * (y - y_mean)).mean(dim=1)
            variance = (r - r_mean).square().mean(dim=1)
            A = torch.where(variance > 0, covariance / variance, torch.ones_like(variance))
            z_m = y_mean[:, 0] - A * r_mean[:, 0]
        return {"A": A, "z_m": z_m}

    # -- DMPBase interface ---------------------------------------------------------------

    def _frequency(
        self, Y: torch.Tensor, dt: float, omega: float | None, period: float | None
    ) -> float:
        if period is not None:
            from_period = 2.0 * math.pi / check_positive(period, "period")
            if omega is not None and not math.isclose(
                check_positive(omega, "omega"), from_period, rel_tol=1e-9
            ):
                raise ValueError(f"omega = {omega} and period = {period} disagree")
            return from_period
        if omega is not None:
            return check_positive(omega, "omega")
        estimate = estimate_frequency(Y, dt)
        logger.info("estimated omega = %.6g (period %.6g)", estimate, 2 * math.pi / estimate)
        return estimate

    def _features(self, u: torch.Tensor) -> torch.Tensor:
        # tau_eff = tau / omega makes the phase equal to the normalised time.
        return self.basis(u)

    def _time_unit(self) -> float:
        return 1.0 / self.omega

    def _coefficients(self) -> tuple[torch.Tensor, torch.Tensor]:
        self._check_fitted()
        return self.A[..., None] * self.weights, self.z_m

    def _homogeneous_columns(self) -> bool:
        return False

    def _warmup_steps(self, phi: torch.Tensor) -> int:
        return settling_steps(phi)
