"""The GPLVM: learnable latents and kernel hyperparameters, with priors / back-constraints."""

from __future__ import annotations

import copy
import functools
import logging
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import torch
from torch import nn

from motionlatent._checks import as_matrix, check_latent_dim, check_positive
from motionlatent.gplvm.back_constraints import BackConstraint
from motionlatent.gplvm.constraints import positive_parameter, softplus
from motionlatent.gplvm.init import init_pca
from motionlatent.gplvm.kernels import rbf_kernel, squared_distances
from motionlatent.gplvm.likelihood import (
    rbf_gaussian_nll,
    rbf_gaussian_nll_and_gradient,
    robust_cholesky,
)
from motionlatent.gplvm.priors import LatentPrior, sequence_slices
from motionlatent.gplvm.settings import gplvm_target

__all__ = ["GPLVM"]

log = logging.getLogger(__name__)

#: Band of the mean per-dimension data variance the kernel hyperparameters are fitted in
#: without rescaling. Outside it the data are divided by one power of two (exact in floating
#: point) that brings the variance to [0.5, 2): at a variance of 1e-30 the signal variance
#: sits on the positivity floor (1e-30) and the fit returns the mean (nMSE 0.05 instead of
#: 5e-8 on a 60-point test curve); at 1e16 the fit stopped 1000x short of the unit-scale
#: optimum.
SAFE_DATA_VARIANCE = (1e-6, 1e6)

InitFunction = Callable[[torch.Tensor, int], torch.Tensor]


class _Posterior(NamedTuple):
    Z: torch.Tensor  # (N, q) training latents
    L: torch.Tensor  # (N, N) lower Cholesky factor of K
    alpha: torch.Tensor  # (N, D) K^-1 Y
    signal_variance: torch.Tensor
    lengthscale: torch.Tensor


def _as_priors(prior: LatentPrior | Sequence[LatentPrior] | None) -> list[LatentPrior]:
    priors = [] if prior is None else [prior] if isinstance(prior, nn.Module) else list(prior)
    for item in priors:
        if not isinstance(item, LatentPrior):
            raise TypeError(
                f"prior must be a LatentPrior (e.g. GaussianPrior, DynamicsPrior) or a list of "
                f"them, got {type(item).__name__}"
            )
    # Copies: a prior learns hyperparameters, so one config object (a Hydra partial) that
    # builds several models must not share them.
    return [copy.deepcopy(item) for item in priors]


class GPLVM(nn.Module):
    r"""Gaussian process latent variable model (Lawrence 2005) with an RBF + noise kernel.

    ``D`` independent GPs map latent points ``Z (N, q)`` to the normalised data
    ``Y (N, D)``, sharing the covariance

        K_mn = b1 * exp(-||z_m - z_n||^2 / (2 * b2^2)) + delta_mn * b3

    with ``b1`` = ``signal_variance``, ``b2`` = ``lengthscale``, ``b3`` = ``noise_variance``
    (stored as ``raw_*``, positive through softplus). ``nll()`` is

        -log p(Y | Z, b) = D/2 log|K| + 1/2 tr(K^-1 Y Y^T) + N D/2 log(2 pi)

    plus the negative log densities of the latent ``prior`` (s). With a ``back_constraint``
    the latents are ``Z = g(Y)`` and its parameters are learnt instead of free latents.

    The data are normalised once, here: centred per dimension (the zero-mean GP of the
    paper) and, with ``scale_data=True``, divided by each dimension's standard deviation
    (constant dimensions keep scale 1). Without ``scale_data``, data whose mean variance
    lies outside :data:`SAFE_DATA_VARIANCE` (a capture in kilometres, a simulation in 1e-10
    units) are divided by one power of two, so that the positivity floors of the
    hyperparameters never bite. ``Y`` holds the normalised data; ``data_mean`` and
    ``data_scale`` map back to data units, in which ``predict`` and ``reconstruct`` answer;
    the hyperparameters are in normalised units.

    The module knows nothing of optimizers: train it with ``motionlatent.training``.
    ``metadata`` (a plain dict, empty here) travels with latent-space exports.

    Args:
        Y: ``(N, D)`` training data in data units (tensor or array); float ``dtype``.
        latent_dim: ``q``, the latent dimension (``< N``).
        Z_init: initial latents: a ``(N, q)`` tensor/array, or a function ``(Y, q) -> Z``
            applied to the *normalised* data (``init_pca``, the default; ``init_laplacian``;
            a Hydra partial of any ``init_*``).
        prior: a ``LatentPrior`` or a list of them (``GaussianPrior``, ``DynamicsPrior``);
            copied, so one object can configure several models.
        back_constraint: a ``BackConstraint`` (``KernelBackConstraint``); a copy is set up
            here with the normalised data and ``Z_init``.
        sequence_lengths: lengths of the sequences stacked in ``Y`` (summing to ``N``); the
            dynamics prior models transitions within each, never across a boundary.
        scale_data: also scale each data dimension to unit variance.
        signal_variance: initial ``b1``; ``None`` takes the mean per-dimension variance of
            the normalised data.
        lengthscale: initial ``b2``; ``None`` takes the median distance between the
            initial latents.
        noise_variance: initial ``b3``; ``None`` takes 1 % of ``signal_variance``.
        min_noise_variance: floor added to the softplus of ``raw_noise_variance``; ``None``
            takes 1e-5 of the mean data variance. Noise-free data (IK solutions) drive the
            noise to 0, where the likelihood is unbounded and ``K`` singular and L-BFGS
            creeps on for thousands of iterations; the 1e-5 floor converges and still
            reconstructs noise-free data to an nMSE of ~1e-6 (measurements:
            ``scripts/benchmarks/NOTES.md``).
        dtype: floating dtype of data, latents and hyperparameters (float64 for GP work).

    Raises:
        ValueError: if ``Y`` is not ``(N, D)`` or holds NaN/inf, ``N <= latent_dim``,
            ``Z_init`` has the wrong shape or holds NaN/inf, a hyperparameter is not
            positive, or ``sequence_lengths`` does not sum to ``N``.
        TypeError: if ``prior`` / ``back_constraint`` are not of the right kind.

    Example:
        >>> t = torch.linspace(0, 3, 40, dtype=torch.float64)
        >>> model = GPLVM(torch.stack([t.sin(), t.cos(), t], dim=1), latent_dim=1)
        >>> model.Z.shape, model.nll().shape
        (torch.Size([40, 1]), torch.Size([]))

    References:
        Lawrence, N. D. (2005). Probabilistic non-linear principal component analysis with
        Gaussian process latent variable models. JMLR 6, 1783-1816.
    """

    def __init__(
        self,
        Y: Any,
        latent_dim: int = 2,
        *,
        Z_init: Any | InitFunction | None = None,
        prior: LatentPrior | Sequence[LatentPrior] | None = None,
        back_constraint: BackConstraint | None = None,
        sequence_lengths: Sequence[int] | None = None,
        scale_data: bool = False,
        signal_variance: float | None = None,
        lengthscale: float | None = None,
        noise_variance: float | None = None,
        min_noise_variance: float | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be a floating dtype, got {dtype}")
        Y = as_matrix(Y, "Y", dtype=dtype)
        num_data = Y.shape[0]
        check_latent_dim(latent_dim, num_data)
        self.latent_dim = latent_dim
        self.scale_data = bool(scale_data)
        self.sequence_lengths = (
            None if sequence_lengths is None else [int(n) for n in sequence_lengths]
        )
        sequence_slices(num_data, self.sequence_lengths)  # validates

        mean = Y.mean(dim=0)
        scale = Y.std(dim=0, correction=0) if self.scale_data else torch.ones_like(mean)
        scale = torch.where(scale > 0, scale, torch.ones_like(scale))
        if not self.scale_data:
            scale = scale * _unit_power_of_two(Y - mean)
        self.register_buffer("data_mean", mean)
        self.register_buffer("data_scale", scale)
        self.register_buffer("Y", (Y - mean) / scale)

        data_variance = float(self.Y.var(dim=0, correction=0).mean())
        if not data_variance > 0:
            raise ValueError("Y is constant in every dimension: there is nothing to model")
        Z0 = self._initial_latents(Z_init)
        b1 = (
            data_variance
            if signal_variance is None
            else check_positive(signal_variance, "signal_variance")
        )
        b2 = (
            self._median_distance(Z0)
            if lengthscale is None
            else check_positive(lengthscale, "lengthscale")
        )
        b3 = (
            0.01 * b1
            if noise_variance is None
            else check_positive(noise_variance, "noise_variance")
        )
        floor = 1e-5 * data_variance if min_noise_variance is None else float(min_noise_variance)
        if not (math.isfinite(floor) and 0.0 <= floor < b3):
            raise ValueError(
                f"min_noise_variance must be in [0, noise_variance = {b3:.3g}), got {floor!r}"
            )
        self.register_buffer("min_noise_variance", Y.new_tensor(floor, dtype=dtype))
        raw = functools.partial(positive_parameter, dtype=dtype, device=Y.device)
        self.raw_signal_variance = raw(b1)
        self.raw_lengthscale = raw(b2)
        self.raw_noise_variance = raw(b3 - floor)

        if back_constraint is None:
            self.back_constraint = None
            self.latents = nn.Parameter(Z0)
        else:
            if not isinstance(back_constraint, BackConstraint):
                raise TypeError(
                    "back_constraint must be a BackConstraint (e.g. KernelBackConstraint), got "
                    f"{type(back_constraint).__name__}"
                )
            back_constraint = copy.deepcopy(back_constraint)  # see _as_priors
            back_constraint.setup(self.Y, Z0)
            self.back_constraint = back_constraint.to(dtype=dtype, device=Y.device)
            self.latents = None
        self.priors = nn.ModuleList(_as_priors(prior)).to(dtype=dtype, device=Y.device)
        self.metadata: dict[str, Any] = {}

    def _initial_latents(self, Z_init: Any) -> torch.Tensor:
        if Z_init is None:
            Z_init = init_pca
        if callable(Z_init):
            name = f"Z_init (returned by {getattr(Z_init, '__name__', type(Z_init).__name__)})"
            Z_init = Z_init(self.Y, self.latent_dim)
        else:
            name = "Z_init"
        Z = as_matrix(Z_init, name, dtype=self.Y.dtype, device=self.Y.device)
        if Z.shape != (self.num_data, self.latent_dim):
            raise ValueError(
                f"{name} must have shape ({self.num_data}, {self.latent_dim}), got "
                f"{tuple(Z.shape)}"
            )
        # Contiguous: optimizers such as L-BFGS view parameters and gradients flat.
        return Z.detach().clone(memory_format=torch.contiguous_format)

    @staticmethod
    def _median_distance(Z: torch.Tensor) -> float:
        dist = squared_distances(Z, Z)
        upper = dist[torch.triu_indices(*dist.shape, offset=1, device=Z.device).unbind()]
        value = float(upper.median().sqrt())
        if not value > 0:
            raise ValueError("the initial latents coincide: cannot choose a length-scale")
        return value

    # -- hyperparameters -------------------------------------------------------------------

    @property
    def signal_variance(self) -> torch.Tensor:
        """``b1 > 0``, prior variance of each output function (normalised data units^2)."""
        return softplus(self.raw_signal_variance)

    @property
    def lengthscale(self) -> torch.Tensor:
        """``b2 > 0``, the kernel length-scale in latent units."""
        return softplus(self.raw_lengthscale)

    @property
    def noise_variance(self) -> torch.Tensor:
        """``b3 = softplus(raw) + min_noise_variance``, the observation noise variance."""
        return softplus(self.raw_noise_variance) + self.min_noise_variance

    @property
    def config(self) -> dict[str, Any]:
        """The settings that rebuild this model's structure, as plain data.

        ``{"_target_": "motionlatent.gplvm.GPLVM", "latent_dim", "num_data", "data_dim",
        "scale_data", "dtype" (e.g. "float64"), "sequence_lengths", "prior": [config of each
        prior], "back_constraint": its config or None}``. With the state dict (which holds
        the data, latents and hyperparameters) it is what a latent-space file stores
        (``motionlatent.gplvm.serialization``).
        """
        return {
            "_target_": gplvm_target(self),
            "latent_dim": self.latent_dim,
            "num_data": self.num_data,
            "data_dim": self.data_dim,
            "scale_data": self.scale_data,
            "dtype": str(self.Y.dtype).removeprefix("torch."),
            "sequence_lengths": self.sequence_lengths,
            "prior": [p.config for p in self.priors],
            "back_constraint": (
                None if self.back_constraint is None else self.back_constraint.config
            ),
        }

    @property
    def num_data(self) -> int:
        """``N``, the number of training points."""
        return self.Y.shape[0]

    @property
    def data_dim(self) -> int:
        """``D``, the data dimension."""
        return self.Y.shape[1]

    @property
    def Z(self) -> torch.Tensor:
        """Training latents ``(N, q)``: the free parameter, or ``g(Y)`` when back-constrained."""
        if self.back_constraint is None:
            return self.latents
        return self.back_constraint(self.Y, self.Y)

    # -- likelihood ------------------------------------------------------------------------

    def covariance(self, Z: torch.Tensor | None = None) -> torch.Tensor:
        """``K (N, N)`` of the training latents (or of given ``Z``), noise on the diagonal."""
        Z = self.Z if Z is None else Z
        K = rbf_kernel(Z, Z, self.signal_variance, self.lengthscale)
        return K + torch.diag_embed(self.noise_variance.expand(Z.shape[0]))

    def nll(self, include_prior: bool = True) -> torch.Tensor:
        """Negative log-likelihood (scalar, nats) of the normalised training data.

        ``-log p(Y | Z, b)`` of METHOD.md (not divided by ``N``), plus each prior's ``nll``
        unless ``include_prior=False``.

        Raises:
            NotPositiveDefiniteError: if ``K`` stays indefinite after jitter escalation.
        """
        Z = self.Z
        value = rbf_gaussian_nll(
            Z,
            self.raw_signal_variance,
            self.raw_lengthscale,
            self.raw_noise_variance,
            self.Y,
            self.min_noise_variance,
        )
        if include_prior:
            for prior in self.priors:
                value = value + prior.nll(Z, self.sequence_lengths)
        return value

    def training_nll(self) -> torch.Tensor:
        """What one training evaluation minimises: :meth:`nll` (full batch).

        Mini-batch models (``StochasticSparseGPLVM``) return an unbiased estimate instead.
        """
        return self.nll()

    @property
    def has_closed_form_gradient(self) -> bool:
        """Whether :meth:`nll_and_gradient` applies: no priors and no back-constraint."""
        return self.back_constraint is None and len(self.priors) == 0

    def nll_and_gradient(self) -> tuple[torch.Tensor, dict[nn.Parameter, torch.Tensor]]:
        """``nll()`` and its gradient w.r.t. the latents and ``raw_*``, without autograd.

        The same numbers as ``nll().backward()`` (``rbf_gaussian_nll_and_gradient``), for
        optimizers that take the gradient directly: ``GPLVMLitModule`` uses it whenever
        :attr:`has_closed_form_gradient`.

        Returns:
            ``(value, {parameter: gradient})``, detached.

        Raises:
            ValueError: if the model has priors or a back-constraint (their gradients come
                from autograd: use ``nll().backward()``).
        """
        if not self.has_closed_form_gradient:
            raise ValueError(
                "nll_and_gradient covers the data term only; this model has priors or a "
                "back-constraint: use nll().backward()"
            )
        parameters = (
            self.latents, self.raw_signal_variance, self.raw_lengthscale, self.raw_noise_variance
        )
        value, gradients = rbf_gaussian_nll_and_gradient(
            *parameters, self.Y, self.min_noise_variance
        )
        return value, dict(zip(parameters, gradients, strict=True))

    # -- prediction ------------------------------------------------------------------------

    def _posterior(self) -> _Posterior:
        """Everything prediction needs, with the Cholesky factor of ``K`` computed once."""
        Z = self.Z
        L, _ = robust_cholesky(self.covariance(Z))
        return _Posterior(
            Z, L, torch.cholesky_solve(self.Y, L), self.signal_variance, self.lengthscale
        )

    @staticmethod
    def _predict_normalised(
        Z_new: torch.Tensor, posterior: _Posterior
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean ``(M, D)`` (normalised units) and variance ``(M,)`` at ``Z_new (M, q)``."""
        k_star = rbf_kernel(Z_new, posterior.Z, posterior.signal_variance, posterior.lengthscale)
        mean = k_star @ posterior.alpha
        v = torch.linalg.solve_triangular(posterior.L, k_star.T, upper=False)  # L^-1 k*
        variance = (posterior.signal_variance - v.pow(2).sum(dim=0)).clamp_min(0.0)
        return mean, variance

    def _check_latents(self, Z_new: torch.Tensor, name: str) -> torch.Tensor:
        if not isinstance(Z_new, torch.Tensor):
            Z_new = torch.as_tensor(Z_new)
        if Z_new.ndim < 1 or Z_new.shape[-1] != self.latent_dim:
            raise ValueError(
                f"{name} must have shape (..., {self.latent_dim}), got {tuple(Z_new.shape)}"
            )
        if not bool(torch.isfinite(Z_new).all()):
            raise ValueError(f"{name} holds NaN/inf values")
        return Z_new

    def predict(self, Z_new: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and variance of the data at latents ``Z_new (..., q)``.

        ``mean = data_mean + data_scale * k*^T K^-1 Y`` in data units; the variance
        ``k** - k*^T K^-1 k*`` of the noise-free function, shared by all dimensions, is in
        *normalised* units (multiply by ``data_scale[d]**2`` for dimension ``d``; data
        units when ``data_scale`` is 1). Differentiable w.r.t. ``Z_new``.
        Outputs follow ``Z_new``'s dtype and device.

        Returns:
            ``(mean (..., D), variance (...))``.

        Raises:
            ValueError: if ``Z_new`` is not ``(..., q)`` or holds NaN/inf.
        """
        Z_new = self._check_latents(Z_new, "Z_new")
        flat = Z_new.reshape(-1, self.latent_dim).to(self.Y)
        mean, variance = self._predict_normalised(flat, self._posterior())
        mean = mean * self.data_scale + self.data_mean
        out = dict(dtype=Z_new.dtype, device=Z_new.device)
        return (
            mean.reshape(*Z_new.shape[:-1], self.data_dim).to(**out),
            variance.reshape(Z_new.shape[:-1]).to(**out),
        )

    def confidence(self, Z_grid: torch.Tensor) -> torch.Tensor:
        """Mapping confidence ``1 - var(z) / b1`` in ``[0, 1]`` at latents ``Z_grid (..., q)``.

        1 where the GP is pinned by training data, 0 far from it (the predictive variance
        returns to the prior ``b1``): the shading of the paper's latent plots.
        """
        _, variance = self.predict(Z_grid)
        return 1.0 - variance / self.signal_variance.to(variance)

    def reconstruct(self) -> torch.Tensor:
        """Posterior mean ``(N, D)`` at the training latents, in data units."""
        alpha = self._posterior().alpha
        # K_f K^-1 Y with K_f = K - b3 I: Y - b3 K^-1 Y, no second kernel evaluation.
        return (self.Y - self.noise_variance * alpha) * self.data_scale + self.data_mean

    def normalise(self, Y_new: Any) -> torch.Tensor:
        """Data ``Y_new (M, D)`` in data units -> the model's normalised units."""
        Y_new = as_matrix(
            Y_new, "Y_new", dtype=self.Y.dtype, device=self.Y.device, num_cols=self.data_dim
        )
        return (Y_new - self.data_mean) / self.data_scale

    def project(self, Y_new: Any, max_iter: int = 200, tolerance: float = 1e-10) -> torch.Tensor:
        """Latents ``(M, q)`` of new data ``Y_new (M, D)`` (data units), by maximum likelihood.

        Each ``z*`` minimises ``-log N(y* | mu(z*), (var(z*) + b3) I)`` (the GP's predictive
        density of the normalised ``y*``), starting from the latent of the nearest training
        point in data space; priors are not used. All points are optimised at once by
        L-BFGS on the sum of their (independent) objectives, with the factorisation of
        ``K`` computed once. The result is detached.

        Args:
            Y_new: data to place in the latent space.
            max_iter: L-BFGS iterations.
            tolerance: L-BFGS gradient and change tolerance.

        Raises:
            ValueError: if ``Y_new`` is not ``(M, D)`` or holds NaN/inf.
        """
        Y_target = self.normalise(Y_new)
        if Y_target.shape[0] == 0:  # nothing to project (L-BFGS cannot start on no points)
            return Y_target.new_zeros(0, self.latent_dim)
        with torch.no_grad():
            posterior = self._posterior()
            nearest = squared_distances(Y_target, self.Y).argmin(dim=1)
            start = posterior.Z[nearest]
        Z_star = nn.Parameter(start.clone())
        noise = self.noise_variance.detach()  # the posterior was computed without grad
        optimizer = torch.optim.LBFGS(
            [Z_star],
            max_iter=max_iter,
            line_search_fn="strong_wolfe",
            tolerance_grad=tolerance,
            tolerance_change=tolerance,
        )

        def closure() -> torch.Tensor:
            optimizer.zero_grad()
            mean, variance = self._predict_normalised(Z_star, posterior)
            total = variance + noise
            loss = (
                0.5
                * (self.data_dim * total.log() + (Y_target - mean).pow(2).sum(dim=1) / total).sum()
            )
            loss.backward()
            return loss

        with torch.enable_grad():
            optimizer.step(closure)
        return Z_star.detach()


def _unit_power_of_two(Y: torch.Tensor) -> float:
    """1, or the power of two that brings the mean variance of centred ``Y`` near 1 when it
    lies outside :data:`SAFE_DATA_VARIANCE` (see the class docstring)."""
    variance = float(Y.pow(2).mean())
    low, high = SAFE_DATA_VARIANCE
    if variance == 0.0 or low <= variance <= high:
        return 1.0
    exponent = round(math.log2(variance) / 2)
    log.info("GPLVM data variance %.3g lies outside %s: scaled by 2^%d internally "
             "(predictions stay in data units)", variance, SAFE_DATA_VARIANCE, exponent)
    return math.ldexp(1.0, exponent)
