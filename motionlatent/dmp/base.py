"""What DiscreteDMP and PeriodicDMP share: the transformation system, its checks and rollout.

A rollout is affine in a per-trajectory coefficient vector (the forcing weights scaled by
``s`` or ``A``, plus, for the discrete form, the initial error and velocity), with
response columns that depend only on the time grid. The responses are computed once per
call in float64 by :func:`~motionlatent.dmp.functional.propagate` on the ``(C, 2)`` unit
columns and then applied to the whole batch as one matrix product; a perturbed rollout
steps the batch itself through the same discretisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Union

import torch
from torch import nn

from motionlatent._checks import as_float_tensor, check_broadcastable, check_positive
from motionlatent.dmp.functional import (
    HOST,
    INTEGRATORS,
    Integrator,
    discretise,
    propagate,
)


def _stable(a_v: float, b_v: float, h: float, integrator: Integrator, substeps: int) -> bool:
    try:
        discretise(a_v, b_v, h, integrator, substeps)
    except ValueError:
        return False
    return True

PerturbationFn = Callable[[int, torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
Perturbation = Union[PerturbationFn, Mapping[int, tuple[Any, Any]]]

# Relative tolerance on the spacing of time stamps passed to fit(t=...).
_UNIFORM_RTOL = 1e-6


def check_demonstrations(
    Y: torch.Tensor, dt: float | None, t: torch.Tensor | None
) -> tuple[torch.Tensor, float]:
    """Validate a batch of demonstrations and its sampling; return ``(Y, dt)``.

    Args:
        Y: ``(B, T, D)`` demonstrations, floating point, finite, ``T >= 3``.
        dt: sample spacing; with neither ``dt`` nor ``t`` the demonstration is taken to last
            one time unit, ``dt = 1 / (T - 1)``.
        t: ``(T,)`` uniformly spaced, increasing time stamps (alternative to ``dt``).

    Raises:
        TypeError: ``Y`` is not a floating-point tensor.
        ValueError: wrong shape, fewer than 3 samples, NaN/inf, non-uniform or inconsistent
            sampling.
    """
    if not isinstance(Y, torch.Tensor) or not Y.is_floating_point():
        raise TypeError(f"Y must be a floating-point torch.Tensor, got {type(Y).__name__}")
    if Y.ndim != 3 or Y.shape[0] == 0 or Y.shape[2] == 0:
        raise ValueError(
            f"Y must have shape (B, T, D) with B, D >= 1, got {tuple(Y.shape)} "
            "(use Y[None] for a single demonstration)"
        )
    num_samples = Y.shape[1]
    if num_samples < 3:
        raise ValueError(
            f"a demonstration needs at least 3 samples (central differences), got T = "
            f"{num_samples}"
        )
    if not torch.isfinite(Y).all():
        raise ValueError("Y contains NaN or inf")
    if t is not None:
        stamps = torch.as_tensor(t, dtype=torch.float64).detach().cpu()
        if stamps.shape != (num_samples,):
            raise ValueError(f"t must have shape ({num_samples},), got {tuple(stamps.shape)}")
        if not torch.isfinite(stamps).all():
            raise ValueError("t contains NaN or inf")
        steps = stamps.diff()
        step = (stamps[-1] - stamps[0]).item() / (num_samples - 1)
        if not step > 0.0 or (steps - step).abs().max().item() > _UNIFORM_RTOL * step:
            raise ValueError(
                "t must be increasing and uniformly spaced (the policies are fitted on a fixed "
                "time step); resample the demonstration first"
            )
        if dt is not None and abs(dt - step) > _UNIFORM_RTOL * step:
            raise ValueError(f"dt = {dt} disagrees with the spacing of t ({step})")
        dt = step
    elif dt is None:
        dt = 1.0 / (num_samples - 1)
    return Y, check_positive(dt, "dt")


class DMPBase(nn.Module):
    """Common base of the DMPs: transformation system, checks, modulation and rollout.

    ``tau_eff dv/dt = a_v (b_v (anchor - z) - v) + F``, ``tau_eff dz/dt = v``, with the
    anchor ``g`` or ``z_m`` and the forcing input ``F = s f(xi)`` or ``A f(phi)``.

    Subclasses define the forcing features as a function of normalised time, the time unit
    (``tau_eff = tau * time_unit``), the coefficients and anchor of a rollout, and how many
    steps a rollout runs before its first sample.

    Args:
        basis: the basis-function module of the forcing term.
        hparams: constructor arguments of the subclass (used by ``modulate``).
        a_v: damping gain, ``> 0``.
        b_v: spring gain; ``None`` gives critical damping, ``a_v / 4``.
        tau: temporal scale relative to the demonstration, ``> 0``.
        integrator: ``"central"``, ``"euler"`` or ``"rk4"``.
        substeps: integrator substeps per output sample, ``>= 1``.
        ridge: relative ridge regularisation of the weight fit, ``>= 0``.
    """

    weights: nn.Parameter | None

    #: Fitted scalars, kept as Python floats (immune to ``.to(dtype)``) and saved in the
    #: state dict's extra state: the demonstration's time step and duration (+ subclass).
    _fitted_scalars: tuple[str, ...] = ("dt", "duration")
    #: The ``(B, D)`` buffers that ``modulate`` may replace (created by ``fit``).
    _modulation: tuple[str, ...] = ()

    def __init__(
        self,
        basis: nn.Module,
        hparams: dict[str, Any],
        a_v: float,
        b_v: float | None,
        tau: float,
        integrator: Integrator,
        substeps: int,
        ridge: float,
    ) -> None:
        super().__init__()
        self.a_v = check_positive(a_v, "a_v")
        self.b_v = self.a_v / 4.0 if b_v is None else check_positive(b_v, "b_v")
        self.tau = check_positive(tau, "tau")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be a positive int, got {substeps!r}")
        if not (math.isfinite(ridge) and ridge >= 0.0):
            raise ValueError(f"ridge must be finite and >= 0, got {ridge!r}")
        self.integrator = integrator
        self.substeps = substeps
        self.ridge = float(ridge)
        self.hparams = dict(hparams)
        self.basis = basis
        self.register_parameter("weights", None)
        for name in self._modulation:
            self.register_buffer(name, None)
        for name in self._fitted_scalars:
            setattr(self, name, None)

    # -- subclass interface -------------------------------------------------------------

    def _features(self, u: torch.Tensor) -> torch.Tensor:
        """``(..., K)`` forcing features at normalised times ``u`` (float64, ``(...)``)."""
        raise NotImplementedError

    def _time_unit(self) -> float:
        """Seconds (time units) per unit of normalised time at ``tau = 1``."""
        raise NotImplementedError

    def _coefficients(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, D, C)`` response coefficients and ``(B, D)`` anchor (``g`` or ``z_m``)."""
        raise NotImplementedError

    def _homogeneous_columns(self) -> bool:
        """Whether the coefficients end with the initial state (``C = K + 2``)."""
        raise NotImplementedError

    def _warmup_steps(self, phi: torch.Tensor) -> int:
        """Steps integrated before sample 0 (from the zero state)."""
        raise NotImplementedError

    # -- shared API -------------------------------------------------------------------

    @property
    def is_fitted(self) -> bool:
        """Whether ``fit`` (or ``load_state_dict``) has set the weights."""
        return self.weights is not None

    @property
    def num_basis(self) -> int:
        """Number of basis functions ``K`` per dimension."""
        return self.basis.num_basis

    @property
    def batch_size(self) -> int:
        """Number of policies ``B`` (the batch of the modulation parameters)."""
        self._check_fitted()
        return getattr(self, self._modulation[0]).shape[0]

    @property
    def num_dims(self) -> int:
        """Number of dimensions ``D`` (one DMP each)."""
        self._check_fitted()
        return self.weights.shape[1]

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit(Y, dt) first")

    def _set_fit(self, weights: torch.Tensor, scalars: dict[str, float], **buffers) -> None:
        self.weights = nn.Parameter(weights)
        for name, value in scalars.items():
            setattr(self, name, float(value))
        for name, value in buffers.items():
            setattr(self, name, value.to(dtype=weights.dtype, device=weights.device))

    def get_extra_state(self) -> dict[str, float | None]:
        """The fitted scalars (``dt``, ``duration``, ...) for ``state_dict``."""
        return {name: getattr(self, name) for name in self._fitted_scalars}

    def set_extra_state(self, state: dict[str, float | None]) -> None:
        """Restore the fitted scalars from ``load_state_dict``."""
        for name in self._fitted_scalars:
            setattr(self, name, state[name])

    def _derived(self, tau: float | None, **replacements: torch.Tensor) -> DMPBase:
        """A new policy sharing the weights (the same Parameter), with new modulation buffers.

        The modulation buffers (replaced or kept) are broadcast against each other and the
        weights' batch, so every buffer of the new policy has the full shape ``(B, D)``.
        """
        self._check_fitted()
        hparams = dict(self.hparams)
        if tau is not None:
            hparams["tau"] = check_positive(tau, "tau")
        policy = type(self)(**hparams)
        policy.weights = self.weights
        policy.set_extra_state(self.get_extra_state())
        values = {name: replacements.get(name, getattr(self, name)) for name in self._modulation}
        shapes = [tuple(value.shape) for value in values.values()]
        try:
            batch = torch.broadcast_shapes(self.weights.shape[:2], *shapes)
        except RuntimeError:
            raise ValueError(
                f"modulation parameters of shapes {shapes} do not broadcast against "
                f"{self.weights.shape[0]} fitted policies of {self.num_dims} dims"
            ) from None
        for name, value in values.items():
            setattr(policy, name, value.expand(batch).clone())
        return policy

    def _check_stable_at(self, h: float) -> None:
        """Raise in ``fit`` if the default rollout could not run at the demonstration's step.

        Substeps would stabilise the rollout but break its exact consistency with the
        fitted forcing, which at such coarse steps is far from the continuous one; so the
        advice is a finer sampling or softer gains (the largest stable ``a_v``, ``b_v``
        scaled alike).
        """
        if _stable(self.a_v, self.b_v, h, self.integrator, self.substeps):
            return
        factor = next(f for f in (0.95**k for k in range(1, 400)) if _stable(
            f * self.a_v, f * self.b_v, h, self.integrator, self.substeps
        ))
        raise ValueError(
            f"the demonstration is sampled too coarsely for integrator {self.integrator!r} "
            f"with a_v = {self.a_v:g}, b_v = {self.b_v:g} (unstable at its step, h = {h:.4g} "
            f"in normalised time); sample more finely or use a_v <= {factor * self.a_v:.3g} "
            f"(and b_v <= {factor * self.b_v:.3g})"
        )

    def _state_argument(self, value: Any, name: str) -> torch.Tensor:
        """Check and convert a modulation parameter to a ``(B', D)`` tensor."""
        like = self.weights
        value = torch.as_tensor(value, dtype=like.dtype, device=like.device)
        if value.ndim > 2:
            raise ValueError(f"{name} must be broadcastable to (B, D), got {tuple(value.shape)}")
        value = value.reshape((1,) * (2 - value.ndim) + tuple(value.shape))
        if value.shape[-1] not in (1, self.num_dims):
            raise ValueError(
                f"{name} must have {self.num_dims} dims (or 1) in its last axis, got "
                f"{tuple(value.shape)}"
            )
        if not torch.isfinite(value).all():
            raise ValueError(f"{name} contains NaN or inf")
        return value.expand(value.shape[0], self.num_dims)

    def _rollout(
        self,
        num_steps: int | None,
        dt: float | None,
        perturbation: Perturbation | None,
        integrator: Integrator | None,
        substeps: int | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        self._check_fitted()
        dt = self.dt if dt is None else check_positive(dt, "dt")
        if num_steps is None:
            num_steps = round(self.tau * self.duration / dt) + 1
        if not isinstance(num_steps, int) or num_steps < 1:
            raise ValueError(f"num_steps must be a positive int, got {num_steps!r}")
        h = dt / (self.tau * self._time_unit())
        phi, gamma, offsets = discretise(
            self.a_v,
            self.b_v,
            h,
            self.integrator if integrator is None else integrator,
            self.substeps if substeps is None else substeps,
        )
        warmup = self._warmup_steps(phi)
        coefficients, anchor = self._coefficients()
        like = dict(dtype=coefficients.dtype, device=coefficients.device)

        # Input gains of every step per unit forcing weight: (K, S, 2), S = warmup + T - 1.
        u = h * (torch.arange(-warmup, num_steps - 1, **HOST)[:, None] + offsets)
        gains = torch.einsum("sek,ej->ksj", self._features(u), gamma)
        num_basis = gains.shape[0]
        # Unit columns: one per forcing weight (zero state, unit input), then for the
        # discrete form the two unit initial states (no input).
        unit_states = torch.zeros(coefficients.shape[-1], 2, **HOST)
        unit_gains = torch.zeros(coefficients.shape[-1], *gains.shape[1:], **HOST)
        unit_gains[:num_basis] = gains
        if self._homogeneous_columns():
            unit_states[num_basis:] = torch.eye(2, **HOST)
        response = propagate(phi, unit_states, unit_gains)[:, warmup:].to(**like)  # (C, T, 2)

        if perturbation is None:
            # One matrix product for the whole batch; the anchor rides along as a column
            # with unit response in z (no extra pass over the output).
            flat = torch.cat((coefficients, anchor[..., None]), dim=-1).flatten(0, 1)
            anchor_response = torch.zeros(1, num_steps, 2, **like)
            anchor_response[..., 0] = 1.0
            response = torch.cat((response, anchor_response))
            states = flat @ response.permute(2, 1, 0).flatten(0, 1).T
            states = states.reshape(*coefficients.shape[:2], 2, num_steps)
            z, v = states[:, :, 0], states[:, :, 1]
        else:
            hook = _perturbation_hook(perturbation, anchor, num_steps)
            x0 = torch.einsum("bdc,cj->bdj", coefficients, response[:, 0])
            increments = torch.einsum(
                "bdk,ksj->bdsj", coefficients[..., :num_basis], gains[:, warmup:].to(**like)
            )
            states = propagate(phi.to(**like), x0, increments, hook)
            z = anchor[..., None] + states[..., 0]
            v = states[..., 1]
        return z.transpose(1, 2), v.transpose(1, 2)

    def _load_from_state_dict(
        self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, errors
    ):
        # Fitted tensors are created lazily by fit(); materialise them (with the stored
        # shapes) so that an unfitted module can load a fitted one's state dict.
        key = prefix + "weights"
        if key in state_dict and (
            self.weights is None or self.weights.shape != state_dict[key].shape
        ):
            self.weights = nn.Parameter(torch.empty_like(state_dict[key]))
        for name in self._modulation:
            key = prefix + name
            current = self._buffers.get(name)
            if key in state_dict and (current is None or current.shape != state_dict[key].shape):
                self._buffers[name] = torch.empty_like(state_dict[key])
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, errors
        )


def _perturbation_hook(
    perturbation: Perturbation, anchor: torch.Tensor, num_steps: int
) -> Callable[[int, torch.Tensor], torch.Tensor]:
    """Wrap a kick schedule or a ``(step, z, v) -> (z, v)`` callable as a state hook."""
    if isinstance(perturbation, Mapping):
        schedule = dict(perturbation)
        for step, kick in schedule.items():
            if not isinstance(step, int) or not 0 <= step < num_steps:
                raise ValueError(
                    f"perturbation steps must be ints in [0, {num_steps}), got {step!r}"
                )
            if not isinstance(kick, (tuple, list)) or len(kick) != 2:
                raise ValueError(
                    f"perturbation[{step}] must be a pair (delta_z, delta_v), got {kick!r}"
                )

        # Kicks are checked here, before the rollout: a NaN would silently poison every
        # later sample, and a wrong shape would surface as a torch broadcast error.
        kicks = {
            step: tuple(_check_kick(value, f"perturbation[{step}][{i}] ({part})", anchor)
                        for i, (part, value) in enumerate(zip(("delta_z", "delta_v"), kick)))
            for step, kick in schedule.items()
        }

        def apply(step: int, z: torch.Tensor, v: torch.Tensor):
            if step not in kicks:
                return z, v
            delta_z, delta_v = kicks[step]
            return z + delta_z, v + delta_v

        function = apply
    elif callable(perturbation):
        function = perturbation
    else:
        raise TypeError(
            "perturbation must be a mapping {step: (delta_z, delta_v)} or a callable "
            f"(step, z, v) -> (z, v), got {type(perturbation).__name__}"
        )

    def hook(step: int, x: torch.Tensor) -> torch.Tensor:
        z, v = function(step, anchor + x[..., 0], x[..., 1])
        if function is not perturbation:
            return torch.stack((z - anchor, v), dim=-1)
        # A user callable: its output is checked like a kick, naming the step.
        z = _check_kick(z, f"perturbation({step}, z, v)[0] (z)", anchor)
        v = _check_kick(v, f"perturbation({step}, z, v)[1] (v)", anchor)
        return torch.stack(torch.broadcast_tensors(z - anchor, v), dim=-1)

    return hook


def _check_kick(value: Any, name: str, anchor: torch.Tensor) -> torch.Tensor:
    """A kick or perturbed state: finite, broadcastable to the (B, D) state."""
    tensor = as_float_tensor(value, name).to(anchor)
    check_broadcastable(tensor, anchor.shape, name, "(trajectories, dims)")
    return tensor
