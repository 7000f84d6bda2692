"""Discrete (goal-directed) DMP: point-to-point movements with modifiable start and goal."""

from __future__ import annotations

from typing import Any

import torch

from motionlatent.dmp.base import DMPBase, Perturbation, check_demonstrations
from motionlatent.dmp.basis import GaussianBasis
from motionlatent.dmp.functional import (
    HOST,
    Integrator,
    central_initial_velocity,
    forcing_regression,
    similarity_maps,
)

#: ``scale_forcing`` value of the axis-free form (see :class:`DiscreteDMP`).
SIMILARITY = "similarity"

# A scaled-mode demonstration whose net displacement is below this fraction of its
# extent (max - min over time) is treated as g == z0 (the forcing scale s would be ~0).
_DEGENERATE_RTOL = 1e-6


class DiscreteDMP(DMPBase):
    """Batched discrete DMP, one transformation system per ``(trajectory, dim)``.

    METHOD.md's equations (after Ijspeert, Nakanishi & Schaal), written with the effective
    time constant ``tau_eff = tau * T_demo`` (``T_demo`` the demonstration's duration):

        tau_eff dv/dt  = a_v (b_v (g - z) - v) + s f(xi)
        tau_eff dz/dt  = v
        tau_eff dxi/dt = -a_xi xi,        xi(0) = 1
        f(xi)          = xi sum_i psi_i(xi) w_i / sum_i psi_i(xi)

    Measuring time in units of the demonstration keeps the gains independent of the data's
    time units (``tau = 1`` replays the demonstrated speed, ``tau = 2`` takes twice as long).
    The forcing scale ``s`` is ``g - z0`` (``scale_forcing=True``, Ijspeert's choice: a new
    start/goal rescales the learnt shape) or ``1`` (the shape keeps its absolute size); see
    METHOD.md's ambiguity note. In scaled mode a modulated rollout is exactly the affine
    image ``z0' + (g' - z0') / (g - z0) * (z - z0)`` of the fitted one: a *per-axis* map,
    which depends on the axes and, where the demonstration barely moves along one (its
    displacement small next to its excursion), multiplies that excursion many times over
    and can flip it. ``scale_forcing="similarity"`` is the axis-free form: the forcing (and
    the initial velocity) are mapped by the similarity ``A`` (rotation and uniform scale,
    :func:`~motionlatent.dmp.functional.similarity_maps`) that takes the demonstration's
    displacement ``g - z0`` to the new one, so a modulated rollout is exactly
    ``z0' + A (z - z0)``. It equals the scaled form where the two displacements are
    parallel and scaled alike in every axis (and in one dimension), and suits latent
    spaces, whose axes are arbitrary (a GPLVM's likelihood is invariant to rotations).

    ``fit`` computes forcing targets by central differences and the weights by ridge
    regression; the default ``integrator="central"`` is the discrete-time system whose
    central differences those targets are, and the initial velocity is chosen so that its
    first step lands on the second sample. The fitted rollout therefore reproduces the
    demonstration up to the basis-function approximation error only (no ``O(dt^2)``
    differentiation error). ``"euler"`` and ``"rk4"`` integrate the continuous system.
    Rollouts start at ``(z0, v0)`` with ``v0`` that demonstrated initial velocity, scaled by
    ``s' / s`` when modulated in scaled mode (so the affine image above is exact).

    Degenerate input: in scaled mode a demonstration with ``g == z0`` (net displacement
    below 1e-6 of its extent, max - min) raises ``ValueError`` in ``fit``; use
    ``scale_forcing=False`` for movements that return to their start (in similarity mode:
    a displacement ``|g - z0|`` below 1e-6 of the extent's norm). Modulating a scaled
    policy to ``g == z0`` is allowed and gives a policy that stays at ``g``.

    Args:
        num_basis: Gaussian basis functions per dimension (centres evenly spaced in time).
        a_v: damping gain.
        b_v: spring gain; ``None`` gives critical damping, ``a_v / 4``.
        a_xi: canonical decay rate; ``xi`` falls to ``exp(-a_xi)`` (0.01 for 4.6) at the
            end of the demonstration.
        tau: temporal scale relative to the demonstration.
        scale_forcing: forcing scale ``s = g - z0`` (True), ``s = 1`` (False), or
            ``"similarity"`` (the forcing mapped by the similarity between the
            demonstrated and the new displacement; see above).
        overlap: activation of a basis function at its neighbour's centre.
        ridge: relative ridge regularisation of the weight fit.
        integrator: ``"central"``, ``"euler"`` or ``"rk4"``.
        substeps: integrator substeps per output sample.

    Example:
        >>> t = torch.linspace(0, 1, 100, dtype=torch.float64)
        >>> Y = (10 * t**3 - 15 * t**4 + 6 * t**5)[None, :, None]  # (1, 100, 1) min-jerk
        >>> dmp = DiscreteDMP().fit(Y, dt=0.01)
        >>> z, v = dmp.rollout()  # (1, 100, 1) each, aligned with Y
        >>> bool(((z - Y).abs() < 1e-6).all())
        True
        >>> z2, _ = dmp.modulate(g=torch.tensor([2.0])).rollout()

    References:
        Ijspeert, Nakanishi, Hoffmann, Pastor & Schaal (2013), Dynamical movement
        primitives: learning attractor models for motor behaviors, Neural Computation 25(2),
        https://doi.org/10.1162/NECO_a_00393.
        Bitzer, Havoutis & Vijayakumar (2008), Synthesising novel movements through latent
        space modulation of scalable control policies, SAB 2008.
    """

    z0: torch.Tensor | None
    g: torch.Tensor | None
    v0_unit: torch.Tensor | None
    demo_displacement: torch.Tensor | None

    #: ``demo_displacement`` (the demonstration's ``g - z0``, fitted, never replaced by
    #: ``modulate``) is listed so that it is broadcast with the batch like the others.
    _modulation = ("z0", "g", "v0_unit", "demo_displacement")

    def __init__(
        self,
        num_basis: int = 50,
        a_v: float = 25.0,
        b_v: float | None = None,
        a_xi: float = 4.6,
        tau: float = 1.0,
        scale_forcing: bool | str = True,
        overlap: float = 0.5,
        ridge: float = 1e-8,
        integrator: Integrator = "central",
        substeps: int = 1,
    ) -> None:
        hparams = dict(
            num_basis=num_basis,
            a_v=a_v,
            b_v=b_v,
            a_xi=a_xi,
            tau=tau,
            scale_forcing=scale_forcing,
            overlap=overlap,
            ridge=ridge,
            integrator=integrator,
            substeps=substeps,
        )
        basis = GaussianBasis(num_basis, a_xi, overlap)
        super().__init__(basis, hparams, a_v, b_v, tau, integrator, substeps, ridge)
        self.a_xi = float(a_xi)
        if isinstance(scale_forcing, str) and scale_forcing != SIMILARITY:
            raise ValueError(f"scale_forcing must be True, False or {SIMILARITY!r}, got "
                             f"{scale_forcing!r}")
        self.scale_forcing = scale_forcing if scale_forcing == SIMILARITY else bool(
            scale_forcing)

    @property
    def v0(self) -> torch.Tensor:
        """``(B, D)`` initial velocity state ``v(0)`` of a rollout (``s * v0_unit``)."""
        self._check_fitted()
        return self._scaled(self.v0_unit[..., None])[..., 0]

    def canonical(self, u: torch.Tensor) -> torch.Tensor:
        """Canonical variable ``xi = exp(-a_xi u)`` at normalised times ``u = t / tau_eff``."""
        return torch.exp(-self.a_xi * u)

    def fit(
        self, Y: torch.Tensor, dt: float | None = None, t: torch.Tensor | None = None
    ) -> DiscreteDMP:
        """Fit one policy per demonstration and dimension (in place).

        Sets ``weights`` ``(B, D, K)``, the start ``z0 = Y[:, 0]``, the goal
        ``g = Y[:, -1]``, the initial velocity and the demonstration's ``dt`` and duration.
        All demonstrations share the time step (they are one tensor).

        Args:
            Y: ``(B, T, D)`` demonstrations, ``T >= 3``.
            dt: sample spacing (time units); see ``t``.
            t: ``(T,)`` uniformly spaced time stamps instead of ``dt``. With neither, the
                demonstration lasts one time unit.

        Returns:
            ``self``.

        Raises:
            TypeError, ValueError: bad ``Y`` or sampling (see ``check_demonstrations``),
                ``g == z0`` in scaled mode, or too few samples for the integrator to be
                stable at the demonstration's step (with the default gains ``central`` needs
                ``T >= 8``; the message gives the largest stable ``a_v``).
        """
        Y, dt = check_demonstrations(Y, dt, t)
        num_samples = Y.shape[1]
        with torch.no_grad():
            Y = Y.detach()
            z0, g = Y[:, 0].to(torch.float64), Y[:, -1].to(torch.float64)
            scale = None
            low, high = torch.aminmax(Y, dim=1)
            extent = (high - low).to(torch.float64)
            if self.scale_forcing == SIMILARITY:
                self._check_displacement(g - z0, extent)
            elif self.scale_forcing:
                scale = self._check_scale(g - z0, extent)
            # Fit at tau = 1: the demonstration spans normalised time [0, 1].
            h = 1.0 / (num_samples - 1)
            self._check_stable_at(h)
            features = self._features(h * torch.arange(num_samples, **HOST))
            features = features.to(Y.device)
            weights = forcing_regression(
                Y, g, scale, features, h, self.a_v, self.b_v, self.ridge
            )
            e01 = Y[:, :2].to(torch.float64) - g[:, None]
            if scale is not None:
                e01 = e01 / scale[:, None]
            v0_unit = central_initial_velocity(
                e01[:, 0], e01[:, 1], weights @ features[0], h, self.a_v, self.b_v
            )
        scalars = {"dt": dt, "duration": (num_samples - 1) * dt}
        self._set_fit(weights.to(Y.dtype), scalars, z0=z0, g=g, v0_unit=v0_unit,
                      demo_displacement=g - z0)
        return self

    def modulate(
        self, z0: Any = None, g: Any = None, tau: float | None = None
    ) -> DiscreteDMP:
        """A new policy with another start, goal or temporal scale; the weights are shared.

        Args:
            z0: start, broadcastable to ``(B, D)`` (a ``(1, D)``-batch policy modulated with
                ``(N, D)`` starts becomes ``N`` policies).
            g: goal, broadcastable to ``(B, D)``.
            tau: temporal scale relative to the demonstration.

        Returns:
            The modulated :class:`DiscreteDMP`; its initial velocity is scaled with the
            forcing scale (scaled mode) or kept (``s = 1``).
        """
        replacements = {}
        if z0 is not None:
            replacements["z0"] = self._state_argument(z0, "z0")
        if g is not None:
            replacements["g"] = self._state_argument(g, "g")
        return self._derived(tau, **replacements)

    def rollout(
        self,
        num_steps: int | None = None,
        dt: float | None = None,
        *,
        z0: Any = None,
        g: Any = None,
        tau: float | None = None,
        perturbation: Perturbation | None = None,
        integrator: Integrator | None = None,
        substeps: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrate the policies from ``(z0, v0)``; sample 0 is the start.

        Args:
            num_steps: number of output samples ``T``; defaults to the demonstration's
                duration times ``tau`` at ``dt`` (with the defaults: the demo's sampling).
            dt: output sample spacing; defaults to the demonstration's.
            z0: start override (as in :meth:`modulate`).
            g: goal override.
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
        if z0 is not None or g is not None or tau is not None:
            policy = self.modulate(z0=z0, g=g, tau=tau)
        return policy._rollout(num_steps, dt, perturbation, integrator, substeps)

    def estimate_modulation(self, Y: torch.Tensor, dt: float | None = None) -> dict[str, Any]:
        """Modulation parameters that make this policy imitate another movement.

        ``z0`` and ``g`` are ``Y``'s first and last samples, ``tau`` the ratio of its
        duration to the demonstration's, so ``policy.modulate(**est).rollout()`` returns
        ``Y.shape[1]`` samples aligned with ``Y`` (at the demonstration's ``dt``).

        Args:
            Y: ``(B', T', D)`` target movements.
            dt: their sample spacing; defaults to the demonstration's.

        Returns:
            ``{"z0": (B', D), "g": (B', D), "tau": float}``.
        """
        self._check_fitted()
        Y, dt = check_demonstrations(Y, self.dt if dt is None else dt, None)
        if Y.shape[2] != self.num_dims:
            raise ValueError(f"Y must have {self.num_dims} dims, got shape {tuple(Y.shape)}")
        tau = (Y.shape[1] - 1) * dt / self.duration
        return {"z0": Y[:, 0].detach(), "g": Y[:, -1].detach(), "tau": tau}

    # -- DMPBase interface ---------------------------------------------------------------

    def _features(self, u: torch.Tensor) -> torch.Tensor:
        xi = self.canonical(u)
        return xi[..., None] * self.basis(xi)

    def _time_unit(self) -> float:
        return self.duration

    def _scaled(self, values: torch.Tensor) -> torch.Tensor:
        """``(B, D, C)`` columns of per-dimension forcing inputs, times the forcing scale:
        ``s * values`` (``s = g - z0`` or 1), or ``A @ values`` in similarity mode."""
        if self.scale_forcing == SIMILARITY:
            return similarity_maps(self.demo_displacement, self.g - self.z0) @ values
        if self.scale_forcing:
            return (self.g - self.z0)[..., None] * values
        return values

    def _coefficients(self) -> tuple[torch.Tensor, torch.Tensor]:
        self._check_fitted()
        weights = self.weights.expand(*self.g.shape, self.weights.shape[-1])
        forcing = self._scaled(torch.cat((weights, self.v0_unit[..., None]), dim=-1))
        initial = (self.z0 - self.g)[..., None]
        return torch.cat((forcing[..., :-1], initial, forcing[..., -1:]), dim=-1), self.g

    def _homogeneous_columns(self) -> bool:
        return True

    def _warmup_steps(self, phi: torch.Tensor) -> int:
        return 0

    @staticmethod
    def _check_displacement(displacement: torch.Tensor, extent: torch.Tensor) -> None:
        norm = torch.linalg.vector_norm(displacement, dim=-1)
        degenerate = norm <= _DEGENERATE_RTOL * torch.linalg.vector_norm(extent, dim=-1)
        if degenerate.any():
            raise ValueError(
                f"scale_forcing={SIMILARITY!r} needs g != z0, but the demonstrations "
                f"{degenerate.nonzero().flatten().tolist()[:10]} end where they start "
                "(|g - z0| ~ 0: no displacement to map); use scale_forcing=False for "
                "movements that return to their start"
            )

    @staticmethod
    def _check_scale(scale: torch.Tensor, extent: torch.Tensor) -> torch.Tensor:
        degenerate = scale.abs() <= _DEGENERATE_RTOL * extent
        if degenerate.any():
            index = degenerate.nonzero().tolist()
            raise ValueError(
                "scale_forcing=True needs g != z0, but the demonstrations (batch, dim) "
                f"{index[:10]} end where they start (forcing scale s = g - z0 ~ 0); use "
                "scale_forcing=False for movements that return to their start"
            )
        return scale
