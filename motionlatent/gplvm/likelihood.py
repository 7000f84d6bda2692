"""Negative log-likelihood of D GPs sharing one covariance, with closed-form gradients.

For data ``Y (N, D)`` whose columns are independent draws from ``N(0, K)``:

    nll(K, Y) = D/2 * log|K| + 1/2 * tr(K^-1 Y Y^T) + N*D/2 * log(2*pi)

    dnll/dK = 1/2 * (D * K^-1 - K^-1 Y Y^T K^-1),      dnll/dY = K^-1 Y

Autograd through ``cholesky`` + ``cholesky_solve`` differentiates the factorisation step by
step and is about 5x slower than the closed form above, which costs one Cholesky (forward)
and one inverse from it (backward). :func:`gaussian_nll` is a ``torch.autograd.Function``
with that backward for any covariance (autograd then differentiates the kernel, as for
the GPDM prior); :func:`rbf_gaussian_nll`, the GPLVM's data term, also fuses the chain rule
through the RBF + noise kernel in closed form.

On the CPU the Cholesky factor comes from scipy's LAPACK ``potrf`` on the column-major view
of ``K``: ``torch.linalg.cholesky_ex`` spends most of its time (78 % at N = 1024, 3x the
factorisation itself) zeroing the other triangle of its column-major result, which no
consumer here reads.
"""

from __future__ import annotations

import logging
import math

import torch
from scipy.linalg import lapack

__all__ = [
    "NotPositiveDefiniteError",
    "gaussian_nll",
    "rbf_gaussian_nll",
    "robust_cholesky",
]

log = logging.getLogger(__name__)

# Jitter, relative to the mean of diag(K), tried in turn when K is not numerically positive
# definite: K already holds the noise variance on its diagonal, so jitter is only a guard
# against round-off (coincident latents with a tiny noise floor).
JITTER_SCHEDULE = (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)


class NotPositiveDefiniteError(torch.linalg.LinAlgError):
    """A covariance matrix stayed indefinite after the last jitter escalation."""


def robust_cholesky(K: torch.Tensor) -> tuple[torch.Tensor, float]:
    """Lower Cholesky factor of ``K (N, N)``, adding escalating jitter if needed.

    Args:
        K: symmetric matrix (only its lower triangle is read).

    Returns:
        ``(L, jitter)``: ``L`` with ``L L^T = K + jitter * I``; ``jitter`` is 0 unless an
        escalation was needed, in which case a warning is logged.

    Raises:
        ValueError: if ``K`` holds NaN/inf (diverged latents or hyperparameters).
        NotPositiveDefiniteError: if ``K`` is indefinite even with the largest jitter
            ``JITTER_SCHEDULE[-1] * mean(diag K)``.
    """
    L, info = torch.linalg.cholesky_ex(K)
    if int(info) == 0:
        return L, 0.0
    # Failure path only: the finiteness check costs as much as a small Cholesky.
    if not bool(torch.isfinite(K).all()):
        raise ValueError(
            f"covariance matrix ({K.shape[-2]} x {K.shape[-1]}) holds NaN/inf: the latents "
            "or hyperparameters have diverged"
        )
    scale = float(K.diagonal().mean())
    for relative in JITTER_SCHEDULE:
        jitter = relative * scale
        K_jittered = K.clone()
        K_jittered.diagonal().add_(jitter)
        L, info = torch.linalg.cholesky_ex(K_jittered)
        if int(info) == 0:
            log.warning(
                "covariance (%d x %d) not positive definite; added jitter %.3g "
                "(%.0e of its mean diagonal)",
                K.shape[-1],
                K.shape[-1],
                jitter,
                relative,
            )
            return L, jitter
    raise NotPositiveDefiniteError(
        f"covariance matrix ({K.shape[-1]} x {K.shape[-1]}, mean diagonal {scale:.3g}) is not "
        f"positive definite even with jitter {JITTER_SCHEDULE[-1]:.0e} x its mean diagonal; "
        "the noise variance may have collapsed or latents coincide"
    )


_POTRF = {torch.float64: lapack.dpotrf, torch.float32: lapack.spotrf}


def _factorise(K: torch.Tensor) -> tuple[torch.Tensor, bool]:
    """Cholesky factor of symmetric ``K (N, N)`` from its lower triangle: ``(factor, upper)``.

    On the CPU ``factor`` is the upper ``U`` with ``K = U^T U``, column-major, its other
    triangle left unzeroed (``cholesky_solve`` and ``cholesky_inverse`` read only the upper
    one): ``K``'s row-major lower triangle is the upper triangle of the column-major array
    ``K^T``, so LAPACK factorises a plain copy. Elsewhere, and whenever ``K`` is not
    positive definite, it is :func:`robust_cholesky`'s lower factor (jitter, clear errors).
    """
    potrf = _POTRF.get(K.dtype) if K.device.type == "cpu" else None
    if potrf is not None:
        factor, info = potrf(K.detach().numpy().T, lower=0, clean=0, overwrite_a=0)
        if info == 0:
            return torch.from_numpy(factor), True
    L, _ = robust_cholesky(K)
    return L, False


def _nll_from_cholesky(
    factor: torch.Tensor, upper: bool, Y: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(nll, alpha = K^-1 Y)`` from the Cholesky factor of ``K`` (see :func:`_factorise`)."""
    num_data, data_dim = Y.shape
    alpha = torch.cholesky_solve(Y, factor, upper=upper)
    # Scalars are combined as Python floats: at N = 256 each 0-d tensor op costs as much as
    # an elementwise pass over K.
    log_det = 2.0 * float(factor.diagonal().log().sum())
    quadratic = float(torch.dot(Y.reshape(-1), alpha.reshape(-1)))
    value = 0.5 * (data_dim * log_det + quadratic + num_data * data_dim * math.log(2 * math.pi))
    return torch.tensor(value, dtype=Y.dtype, device=Y.device), alpha


def _grad_covariance(
    factor: torch.Tensor, upper: bool, alpha: torch.Tensor, grad: float
) -> torch.Tensor:
    """``grad * dnll/dK = grad/2 (D K^-1 - alpha alpha^T)``, built in the buffer of ``K^-1``."""
    G = torch.cholesky_inverse(factor, upper=upper)
    if not G.is_contiguous():  # symmetric: the transpose is the same matrix, contiguous
        G = G.mT
    return G.addmm_(alpha, alpha.T, beta=0.5 * grad * alpha.shape[1], alpha=-0.5 * grad)


class _GaussianNLL(torch.autograd.Function):
    """``nll(K, Y)`` with the closed-form backward of the module docstring."""

    @staticmethod
    def forward(ctx, K: torch.Tensor, Y: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        factor, ctx.upper = _factorise(K)
        value, alpha = _nll_from_cholesky(factor, ctx.upper, Y)
        ctx.save_for_backward(factor, alpha)
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None]:  # type: ignore[override]
        factor, alpha = ctx.saved_tensors
        grad_K = (
            _grad_covariance(factor, ctx.upper, alpha, float(grad))
            if ctx.needs_input_grad[0]
            else None
        )
        grad_Y = grad * alpha if ctx.needs_input_grad[1] else None
        return grad_K, grad_Y


class _RBFGaussianNLL(torch.autograd.Function):
    """``nll(K(Z, b1, b2, b3), Y)`` for the GPLVM's RBF + noise kernel, kernel gradient fused.

    With ``G = dnll/dK``, ``K_f = b1 exp(-R / (2 b2^2))`` (``R`` the squared distances) and
    ``W = G * K_f`` (elementwise):

        dnll/db1 = sum(W) / b1,   dnll/db2 = sum(W * R) / b2^3,   dnll/db3 = tr(G),
        dnll/dz_n = -2/b2^2 * sum_m W_nm (z_n - z_m)

    with ``sum(W * R) = 2 sq^T w - 2 sum(Z * (W Z))`` (``sq`` the squared norms of the
    latents, ``w`` the row sums of ``W``), so ``R`` need not be kept. Each ``(N, N)``
    temporary is allocated once and reused in place: three of them (``K_f``, the factor and
    ``G``) stay in a core's L2 cache at N = 256, and at N = 2000 a fresh 32 MB buffer costs
    about as much in page faults as an elementwise pass over it.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx,
        Z: torch.Tensor,
        signal_variance: torch.Tensor,
        lengthscale: torch.Tensor,
        noise_variance: torch.Tensor,
        Y: torch.Tensor,
    ) -> torch.Tensor:
        b1, b2, b3 = float(signal_variance), float(lengthscale), float(noise_variance)
        sq = Z.pow(2).sum(dim=1)
        R = torch.addmm(sq[:, None], Z, Z.T, alpha=-2.0).add_(sq).clamp_min_(0.0)
        K_f = R.mul_(-0.5 / b2**2).add_(math.log(b1)).exp_()  # in R's buffer
        # K = K_f + b3 I, built in K_f's buffer and undone after the factorisation: a copy
        # of an (N, N) matrix is not free at N = 2000.
        diagonal = K_f.diagonal()
        signal = diagonal.clone()
        diagonal.add_(b3)
        factor, ctx.upper = _factorise(K_f)
        diagonal.copy_(signal)
        value, alpha = _nll_from_cholesky(factor, ctx.upper, Y)
        ctx.hyperparameters = (b1, b2)
        ctx.save_for_backward(Z, sq, K_f, factor, alpha)
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:  # type: ignore[override]
        Z, sq, K_f, factor, alpha = ctx.saved_tensors
        b1, b2 = ctx.hyperparameters
        G = _grad_covariance(factor, ctx.upper, alpha, float(grad))
        grad_noise = G.diagonal().sum()
        W = G.mul_(K_f)
        w = W.sum(dim=1)
        WZ = W @ Z
        grad_signal = w.sum().div_(b1)
        weighted_distances = 2.0 * (torch.dot(sq, w) - torch.dot(Z.reshape(-1), WZ.reshape(-1)))
        grad_lengthscale = weighted_distances.div_(b2**3)
        grad_Z = WZ.addcmul_(w[:, None], Z, value=-1.0).mul_(2.0 / b2**2)
        return grad_Z, grad_signal, grad_lengthscale, grad_noise, None


def gaussian_nll(K: torch.Tensor, Y: torch.Tensor) -> torch.Tensor:
    """``-log p(Y | K)`` for ``D`` independent zero-mean GPs with covariance ``K``.

    Args:
        K: ``(N, N)`` symmetric positive definite covariance (noise included). Only the lower
            triangle is read; the gradient returned for it is the symmetric ``dnll/dK``, which
            is correct for any symmetric parametrisation of ``K``.
        Y: ``(N, D)`` data, columns centred (zero-mean GP).

    Returns:
        Scalar ``D/2 log|K| + 1/2 tr(K^-1 Y Y^T) + N D/2 log(2 pi)`` (in nats, not normalised).

    Raises:
        ValueError: on mismatched shapes or NaN/inf in ``K``.
        NotPositiveDefiniteError: see :func:`robust_cholesky`.

    References:
        Lawrence, N. D. (2005). Probabilistic non-linear principal component analysis with
        Gaussian process latent variable models. JMLR 6, 1783-1816, eq. 6.
    """
    if K.ndim != 2 or K.shape[0] != K.shape[1] or Y.ndim != 2 or Y.shape[0] != K.shape[0]:
        raise ValueError(
            f"need K (N, N) and Y (N, D); got K {tuple(K.shape)} and Y {tuple(Y.shape)}"
        )
    return _GaussianNLL.apply(K, Y)


def rbf_gaussian_nll(
    Z: torch.Tensor,
    signal_variance: torch.Tensor,
    lengthscale: torch.Tensor,
    noise_variance: torch.Tensor,
    Y: torch.Tensor,
) -> torch.Tensor:
    """``gaussian_nll(rbf_kernel(Z, Z, b1, b2) + b3 I, Y)`` with a fused closed-form gradient.

    Same value as the composition; the backward is closed form for ``Z`` and the three
    (positive) hyperparameters, no gradient for ``Y`` (training data are constants).

    Args:
        Z: ``(N, q)`` latents.
        signal_variance: ``b1``, a scalar tensor.
        lengthscale: ``b2``, a scalar tensor.
        noise_variance: ``b3``, a scalar tensor.
        Y: ``(N, D)`` centred data.
    """
    if Z.ndim != 2 or Y.ndim != 2 or Y.shape[0] != Z.shape[0]:
        raise ValueError(
            f"need Z (N, q) and Y (N, D); got Z {tuple(Z.shape)} and Y {tuple(Y.shape)}"
        )
    return _RBFGaussianNLL.apply(Z, signal_variance, lengthscale, noise_variance, Y)
