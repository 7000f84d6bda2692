"""Dynamic movement primitives (DMPs): control policies fitted to and modulated in latent space.

Steps 3-5 of the method (METHOD.md): fit one policy per latent dimension to a
demonstrated trajectory, change its parameters, integrate it into a new trajectory.
Both forms are ``nn.Module`` s batched over ``(trajectory, dim)``.

Notation (METHOD.md, after Ijspeert et al. 2003/2013):

===============  ============================================================================
``z``, ``v``     position and velocity state, ``tau_eff dz/dt = v``; rollouts return both
                 ``(B, T, D)``
``z0``, ``g``    start and goal of a discrete DMP ``(B, D)``
``A``, ``z_m``   amplitude (1 = as demonstrated) and baseline of a periodic DMP ``(B, D)``
``xi``           discrete canonical variable, ``tau_eff dxi/dt = -a_xi xi``, ``xi(0) = 1``
``phi``          periodic phase (rad), ``tau dphi/dt = omega``, ``phi(0) = 0``
``omega``        angular frequency of the periodic demonstration (rad per time unit)
``tau``          temporal scale relative to the demonstration (1 = demonstrated speed)
``tau_eff``      time constant of the ODEs: ``tau * T_demo`` (discrete, ``T_demo`` the
                 demonstration's duration) or ``tau / omega`` (periodic)
``u``            normalised time ``t / tau_eff``; the basis and integrators work in ``u``
``a_v, b_v``     damping and spring gains (``b_v = a_v / 4``: critically damped)
``f``, ``w``     forcing term and its weights ``(B, D, K)``, ``K = num_basis``
``psi_i``        basis functions (Gaussians in ``xi``, von Mises in ``phi``)
``s``            forcing scale of the discrete DMP: ``g - z0``, 1, or the similarity that
                 maps the demonstrated displacement to the new one (``scale_forcing``)
``e``            error coordinate ``z - g`` or ``z - z_m`` used by the functional cores
===============  ============================================================================

Time is in the units of ``dt`` (seconds for recorded data); ``v`` is in position units per
unit of normalised time. Vocabulary map: movement_primitives' ``imitate`` is ``fit``,
``open_loop`` is ``rollout``, ``configure(start_y, goal_y)`` is ``modulate(z0, g)``.

Roles: ``discrete`` and ``periodic`` (the policies), ``basis`` (normalised basis
functions), ``functional`` (pure cores: forcing targets and their ridge regression, integrator
discretisation, stepping, frequency estimation), ``base`` (what the two forms share).
"""

from __future__ import annotations

from motionlatent.dmp.basis import GaussianBasis, VonMisesBasis
from motionlatent.dmp.discrete import DiscreteDMP
from motionlatent.dmp.functional import (
    INTEGRATORS,
    discretise,
    estimate_frequency,
    forcing_regression,
    forcing_targets,
    propagate,
    similarity_maps,
)
from motionlatent.dmp.periodic import PeriodicDMP

__all__ = [
    "INTEGRATORS",
    "DiscreteDMP",
    "GaussianBasis",
    "PeriodicDMP",
    "VonMisesBasis",
    "discretise",
    "estimate_frequency",
    "forcing_regression",
    "forcing_targets",
    "propagate",
    "similarity_maps",
]
