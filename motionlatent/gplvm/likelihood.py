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
from typing import NamedTuple

import torch
from scipy.linalg import blas, lapack

from motionlatent.gplvm.constraints import POSITIVE_FLOOR, softplus_with_slope

__all__ = [
    "NotPositiveDefiniteError",
    "gaussian_nll",
    "rbf_gaussian_nll",
    "rbf_gaussian_nll_and_gradient",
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


def _sync_free(tensor: torch.Tensor) -> bool:
    """Whether to evaluate without host synchronisation: off the CPU (a GPU), where every
    ``float(...)`` of a device tensor waits for the device. The CPU path combines scalars as
    Python floats instead (cheaper there) and escalates jitter on a failed factorisation;
    the sync-free path keeps 0-d tensors and turns a failed factorisation into a NaN value
    (the trainer's per-step finiteness check sees it)."""
    return tensor.device.type != "cpu"


def _noise_floor(value: float | torch.Tensor) -> float | torch.Tensor:
    """The noise floor as a float, or as the 0-d device tensor on the sync-free path."""
    if isinstance(value, torch.Tensor) and _sync_free(value):
        return value.detach()
    return float(value)


def _softplus_with_slope_tensor(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`softplus_with_slope` on a 0-d tensor, without leaving the device."""
    value = torch.nn.functional.softplus(raw.detach())
    slope = torch.where(value < POSITIVE_FLOOR, 0.0, torch.exp(raw.detach() - value))
    return value.clamp_min(POSITIVE_FLOOR), slope


def _factorise(K: torch.Tensor) -> tuple[torch.Tensor, bool]:
    """Cholesky factor of symmetric ``K (N, N)`` from its lower triangle: ``(factor, upper)``.

    On the CPU ``factor`` is the upper ``U`` with ``K = U^T U``, column-major, its other
    triangle left unzeroed (the triangular solves and ``cholesky_inverse`` read only the upper
    one): ``K``'s row-major lower triangle is the upper triangle of the column-major array
    ``K^T``, so LAPACK factorises a plain copy. Elsewhere, and whenever ``K`` is not
    positive definite, it is :func:`robust_cholesky`'s lower factor (jitter, clear errors).
    """
    if _sync_free(K):
        L, info = torch.linalg.cholesky_ex(K)
        return L, False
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
    # Two triangular solves with L (K = L L^T): 40 % faster than cholesky_solve at N = 256.
    lower = factor.mT if upper else factor
    v = torch.linalg.solve_triangular(lower, Y, upper=False)
    alpha = torch.linalg.solve_triangular(lower.mT, v, upper=True)
    constant = num_data * data_dim * math.log(2 * math.pi)
    if _sync_free(Y):
        # A failed factorisation (cholesky_ex does not raise) has a non-positive or NaN
        # diagonal: its log makes the value NaN, on the device.
        log_det = 2.0 * factor.diagonal().log().sum()
        quadratic = torch.dot(v.reshape(-1), v.reshape(-1))
        return 0.5 * (data_dim * log_det + quadratic + constant), alpha
    # Scalars are combined as Python floats: at N = 256 each 0-d tensor op costs as much as
    # an elementwise pass over K.
    log_det = 2.0 * float(factor.diagonal().log().sum())
    quadratic = float(torch.dot(v.reshape(-1), v.reshape(-1)))  # Y^T K^-1 Y = |L^-1 Y|^2
    value = 0.5 * (data_dim * log_det + quadratic + constant)
    return torch.tensor(value, dtype=Y.dtype, device=Y.device), alpha


def _grad_covariance(
    factor: torch.Tensor, upper: bool, alpha: torch.Tensor, grad: float | torch.Tensor
) -> torch.Tensor:
    """``grad * dnll/dK = grad/2 (D K^-1 - alpha alpha^T)``, built in the buffer of ``K^-1``
    (``grad`` a float, or a 0-d tensor on the sync-free path)."""
    G = torch.cholesky_inverse(factor, upper=upper)
    if not G.is_contiguous():  # symmetric: the transpose is the same matrix, contiguous
        G = G.mT
    if isinstance(grad, torch.Tensor):
        return G.addmm_(alpha, alpha.T, beta=alpha.shape[1], alpha=-1.0).mul_(0.5 * grad)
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
            _grad_covariance(factor, ctx.upper, alpha,
                             grad if _sync_free(grad) else float(grad))
            if ctx.needs_input_grad[0]
            else None
        )
        grad_Y = grad * alpha if ctx.needs_input_grad[1] else None
        return grad_K, grad_Y


class _RBFSaved(NamedTuple):
    """What the RBF NLL's backward needs from its forward."""

    Z: torch.Tensor
    K_f: torch.Tensor  # (N, N) noise-free kernel matrix
    factor: torch.Tensor  # Cholesky factor of K (see _factorise)
    upper: bool
    alpha: torch.Tensor  # K^-1 Y
    # b1, b2 and the three softplus slopes: floats, or 0-d tensors on the sync-free path
    scalars: tuple[float | torch.Tensor, ...]


def _rbf_nll_forward(
    Z: torch.Tensor,
    raw_signal_variance: torch.Tensor,
    raw_lengthscale: torch.Tensor,
    raw_noise_variance: torch.Tensor,
    Y: torch.Tensor,
    min_noise_variance: float | torch.Tensor,
) -> tuple[torch.Tensor, _RBFSaved]:
    """The value of :func:`rbf_gaussian_nll` and what its gradient needs (no autograd)."""
    raw = (raw_signal_variance, raw_lengthscale, raw_noise_variance)
    if _sync_free(Z):
        (b1, slope1), (b2, slope2), (b3, slope3) = map(_softplus_with_slope_tensor, raw)
        log_b1 = b1.log()
    else:
        (b1, slope1), (b2, slope2), (b3, slope3) = (softplus_with_slope(float(r)) for r in raw)
        log_b1 = math.log(b1)
    b3 = b3 + min_noise_variance
    scaled = Z / b2
    half_sq = scaled.pow(2).sum(dim=1).mul_(-0.5)
    K_f = torch.addmm(half_sq[:, None], scaled, scaled.T).add_(half_sq)
    K_f = K_f.add_(log_b1).exp_()
    diagonal = K_f.diagonal()  # exactly b1 (zero distance), whatever the rounding above
    diagonal.fill_(b1 + b3)  # K = K_f + b3 I, in K_f's buffer: no (N, N) copy
    factor, upper = _factorise(K_f)
    diagonal.fill_(b1)
    value, alpha = _nll_from_cholesky(factor, upper, Y)
    return value, _RBFSaved(Z, K_f, factor, upper, alpha, (b1, b2, slope1, slope2, slope3))


_POTRI = {torch.float64: lapack.dpotri, torch.float32: lapack.spotri}
_SYMM = {torch.float64: blas.dsymm, torch.float32: blas.ssymm}


def _rbf_weights_lapack(
    factor: torch.Tensor, K_f: torch.Tensor, alpha: torch.Tensor, grad: float, Z1: torch.Tensor
) -> tuple[torch.Tensor, float]:
    """``(W [Z | 1], tr G)`` with ``W = G * K_f``, from the CPU factor of :func:`_factorise`.

    LAPACK ``potri`` turns the (column-major, upper) factor into the upper triangle of
    ``K^-1``; ``G = grad/2 (D K^-1 - alpha alpha^T)`` and ``W`` are formed in its buffer, and
    BLAS ``symm`` multiplies by ``[Z | 1]`` reading the upper triangle only. So no symmetric
    copy is made: ``torch.cholesky_inverse`` writes both triangles of a fresh matrix, which
    at N = 256 cost more than the inverse itself.
    """
    # A copy (overwrite_c=0): the factor is saved for backward, which may run twice.
    inverse, info = _POTRI[factor.dtype](factor.numpy(), lower=0, overwrite_c=0)
    if info != 0:  # potrf succeeded, so this is a LAPACK error, not indefiniteness
        raise NotPositiveDefiniteError(f"LAPACK potri failed with info = {info}")
    G = torch.from_numpy(inverse)  # column-major: the strides of a transpose
    G.addmm_(alpha, alpha.T, beta=0.5 * grad * alpha.shape[1], alpha=-0.5 * grad)
    trace = float(G.diagonal().sum())
    W = G.mul_(K_f.mT)  # K_f is symmetric: its transpose has G's layout
    WZ1 = _SYMM[factor.dtype](1.0, W.numpy(), Z1.numpy().T.T, side=0, lower=0)
    return torch.from_numpy(WZ1).contiguous(), trace


def _rbf_nll_backward(saved: _RBFSaved, grad: float | torch.Tensor) -> tuple[torch.Tensor, ...]:
    """``grad`` times the gradient of :func:`rbf_gaussian_nll` w.r.t. ``Z`` and the ``raw_*``.

    ``saved`` is left as it is (autograd may run the backward twice).
    """
    Z, K_f, factor, upper, alpha, (b1, b2, slope1, slope2, slope3) = saved
    latent_dim = Z.shape[1]
    Z1 = torch.nn.functional.pad(Z, (0, 1), value=1.0)
    if upper:  # the CPU factor: Python floats cost no device synchronisation
        WZ1, grad_noise = _rbf_weights_lapack(factor, K_f, alpha, float(grad), Z1)
        grad_noise = torch.tensor(grad_noise * slope3, dtype=Z.dtype)
    else:
        G = _grad_covariance(factor, upper, alpha, grad)
        grad_noise = G.diagonal().sum().mul_(slope3)
        WZ1 = G.mul_(K_f) @ Z1  # [W Z | w]
    w = WZ1[:, latent_dim:]
    # Out of place: a fresh contiguous (N, q) tensor, laid out like Z (optimizers view it).
    grad_Z = torch.addcmul(WZ1[:, :latent_dim], w, Z, value=-1.0).mul_(2.0 / b2**2)
    grad_signal = w.sum().mul_(slope1 / b1)
    grad_lengthscale = torch.dot(Z.reshape(-1), grad_Z.reshape(-1)).mul_(-slope2 / b2)
    return grad_Z, grad_signal, grad_lengthscale, grad_noise


class _RBFGaussianNLL(torch.autograd.Function):
    """``nll(K(Z, b1, b2, b3), Y)`` for the GPLVM's RBF + noise kernel, kernel gradient fused.

    The hyperparameters come in the GPLVM's parametrisation, ``b = softplus(raw)`` (plus the
    noise floor), so that the whole NLL is one autograd node: recording the three softplus
    transforms cost 0.15 ms per evaluation at N = 256, 10 % of the evaluation.

    With ``G = dnll/dK``, ``K_f = b1 exp(-R / (2 b2^2))`` (``R`` the squared distances),
    ``W = G * K_f`` (elementwise) and ``w`` its row sums:

        dnll/dz_n = 2/b2^2 ((W Z)_n - w_n z_n),     dnll/db1 = sum(w) / b1,
        dnll/db2 = sum(W * R) / b2^3 = -sum(Z * dnll/dZ) / b2,     dnll/db3 = tr(G)

    and ``W [Z | 1]`` gives ``W Z`` and ``w`` in one pass. The kernel is built as
    ``exp(log b1 - |z_m / b2|^2 / 2 - |z_n / b2|^2 / 2 + (z_m / b2) . (z_n / b2))`` in three
    passes over ``(N, N)``. Each ``(N, N)`` temporary is allocated once and reused in place:
    three of them (``K_f``, the factor and ``G``) stay in a core's L2 cache at N = 256, and
    at N = 2000 a fresh 32 MB buffer costs about as much in page faults as an elementwise
    pass over it.
    """

    @staticmethod
    def forward(ctx, *inputs: torch.Tensor | float) -> torch.Tensor:  # type: ignore[override]
        value, ctx.saved = _rbf_nll_forward(*inputs)
        ctx.save_for_backward(inputs[0])  # the input Z, so that in-place changes are caught
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:  # type: ignore[override]
        (Z,) = ctx.saved_tensors
        scale = grad if _sync_free(grad) else float(grad)
        return (*_rbf_nll_backward(ctx.saved._replace(Z=Z), scale), None, None)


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


def _check_latents_and_data(Z: torch.Tensor, Y: torch.Tensor) -> None:
    if Z.ndim != 2 or Y.ndim != 2 or Y.shape[0] != Z.shape[0]:
        raise ValueError(
            f"need Z (N, q) and Y (N, D); got Z {tuple(Z.shape)} and Y {tuple(Y.shape)}"
        )


def rbf_gaussian_nll(
    Z: torch.Tensor,
    raw_signal_variance: torch.Tensor,
    raw_lengthscale: torch.Tensor,
    raw_noise_variance: torch.Tensor,
    Y: torch.Tensor,
    min_noise_variance: float | torch.Tensor = 0.0,
) -> torch.Tensor:
    """The GPLVM's data term ``gaussian_nll(rbf_kernel(Z, Z, b1, b2) + b3 I, Y)``, fused.

    The hyperparameters are given as the GPLVM stores them: ``b1 = softplus(raw_signal_
    variance)``, ``b2 = softplus(raw_lengthscale)``, ``b3 = softplus(raw_noise_variance) +
    min_noise_variance`` (:func:`~motionlatent.gplvm.constraints.softplus`). Same value as
    the composition; the backward is closed form for ``Z`` and the three ``raw_*`` (no
    gradient for ``Y``: training data are constants).

    Args:
        Z: ``(N, q)`` latents.
        raw_signal_variance: scalar tensor, ``b1`` before the softplus.
        raw_lengthscale: scalar tensor, ``b2`` before the softplus.
        raw_noise_variance: scalar tensor, ``b3 - min_noise_variance`` before the softplus.
        Y: ``(N, D)`` centred data.
        min_noise_variance: the noise floor added to the softplus (a float, or a 0-d
            tensor, kept on its device off the CPU).
    """
    _check_latents_and_data(Z, Y)
    return _RBFGaussianNLL.apply(
        Z, raw_signal_variance, raw_lengthscale, raw_noise_variance, Y,
        _noise_floor(min_noise_variance),
    )


@torch.no_grad()
def rbf_gaussian_nll_and_gradient(
    Z: torch.Tensor,
    raw_signal_variance: torch.Tensor,
    raw_lengthscale: torch.Tensor,
    raw_noise_variance: torch.Tensor,
    Y: torch.Tensor,
    min_noise_variance: float | torch.Tensor = 0.0,
) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]:
    """:func:`rbf_gaussian_nll` and its gradient w.r.t. ``Z`` and the three ``raw_*``.

    The same numbers as ``rbf_gaussian_nll(...).backward()``, without autograd: no graph is
    recorded or walked (0.15 ms of an evaluation at N = 256). For optimizers that take the
    gradient directly (``GPLVMLitModule``'s closure).

    Returns:
        ``(value, (grad_Z, grad_raw_signal_variance, grad_raw_lengthscale,
        grad_raw_noise_variance))``, all detached.
    """
    _check_latents_and_data(Z, Y)
    value, saved = _rbf_nll_forward(
        Z, raw_signal_variance, raw_lengthscale, raw_noise_variance, Y,
        _noise_floor(min_noise_variance),
    )
    return value, _rbf_nll_backward(saved, 1.0)
