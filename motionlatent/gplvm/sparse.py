r"""Sparse (inducing-point) GPLVMs for 10^4-10^5 data points: O(N M^2), no N x N matrix.

``M`` inducing inputs ``Z_u (M, q)`` in latent space carry the GP: with ``K_uu = k(Z_u,
Z_u)``, ``K_uf = k(Z_u, Z)`` and ``Q_nn = K_fu K_uu^-1 K_uf``, the models here replace the
exact GPLVM's ``log N(Y | 0, K_nn + b3 I)`` by

- ``"vfe"`` (default): Titsias' (2009) collapsed variational bound (Titsias & Lawrence 2010
  use it for the GPLVM; here on point latents, as in Lawrence 2007's sparse GPLVM)

      F = log N(Y | 0, Q_nn + b3 I) - D / (2 b3) tr(K_nn - Q_nn)  <=  log p(Y | Z, b);

- ``"dtc"``: the same without the trace term (Seeger et al. 2003; the "projected
  process"), not a bound;
- ``"fitc"``: ``log N(Y | 0, Q_nn + diag(K_nn - Q_nn) + b3 I)`` (Snelson & Ghahramani 2006).

With ``Z_u = Z`` (``M = N`` inducing inputs at the training latents) ``Q_nn = K_nn``, so
all three equal the exact log-likelihood, and so do the predictions; since ``F <= log p``
with equality there, the bound's gradient w.r.t. ``Z`` and the hyperparameters equals the
exact one and its gradient w.r.t. ``Z_u`` vanishes (the tests check all of these).

Evaluation (``Lambda`` the per-point noise, ``b3`` except for FITC): ``L_uu L_uu^T = K_uu +
jitter``, ``V = L_uu^-1 K_uf`` and ``A = V Lambda^-1/2`` (``M x N``), ``L_B L_B^T = I + A
A^T``, ``c = L_B^-1 A Lambda^-1/2 Y``. Then ``log|Q_nn + Lambda| = sum log Lambda + 2 sum
log diag L_B`` and ``Y^T (Q_nn + Lambda)^-1 Y = |Lambda^-1/2 Y|^2 - |c|^2`` (matrix
inversion lemma): two ``M x N`` triangular solves / products, one ``M x M`` Cholesky.

:class:`StochasticSparseGPLVM` keeps ``q(u)`` explicit (Hensman, Fusi & Lawrence 2013,
whitened): its bound is a sum over data points, so a mini-batch gives an unbiased estimate
and each Adam step costs ``O(B M^2)`` for a batch of ``B``, whatever ``N``. The collapsed
bound cannot be split so (its ``log|I + A A^T|`` couples every point), hence the choice.

References:
    Titsias, M. (2009). Variational learning of inducing variables in sparse Gaussian
    processes. AISTATS.
    Lawrence, N. D. (2007). Learning for larger datasets with the Gaussian process latent
    variable model. AISTATS.
    Hensman, J., Fusi, N., Lawrence, N. D. (2013). Gaussian processes for big data. UAI.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from scipy.linalg import blas
from torch import nn

from motionlatent._checks import as_matrix
from motionlatent.gplvm.constraints import softplus_with_slope
from motionlatent.gplvm.kernels import rbf_kernel, squared_distances
from motionlatent.gplvm.likelihood import robust_cholesky
from motionlatent.gplvm.model import GPLVM

__all__ = [
    "APPROXIMATIONS",
    "SparseGPLVM",
    "StochasticSparseGPLVM",
    "inducing_kmeans",
    "inducing_subset",
    "sparse_rbf_nll_and_gradient",
]

#: The sparse approximations of :class:`SparseGPLVM` (see the module docstring).
APPROXIMATIONS = ("vfe", "dtc", "fitc")

InducingInit = Callable[[torch.Tensor, int], torch.Tensor]

#: Points per chunk of :func:`sparse_rbf_nll_and_gradient` on large problems.
CHUNK_SIZE = 2048

# Latents used to pick the initial length-scale (median pairwise distance): a subset keeps
# it O(N) at N = 10^5 (the exact model's all-pairs median would be a 10^10 matrix).
_MEDIAN_SUBSET = 2000


def _evenly_spaced(num: int, count: int, device: torch.device) -> torch.Tensor:
    """``count`` indices spread evenly over ``range(num)`` (deterministic, no duplicates)."""
    return torch.linspace(0, num - 1, count, device=device).round().long().unique()


def inducing_subset(Z: torch.Tensor, num_inducing: int) -> torch.Tensor:
    """``num_inducing`` of the latents ``Z (N, q)``, evenly spaced in order (a copy).

    With ``num_inducing = N`` these are all of them (the exact model's limit). Stacked
    sequences are sampled along time, so every movement gets its share.
    """
    index = _evenly_spaced(Z.shape[0], num_inducing, Z.device)
    return Z.detach()[index].clone()


def inducing_kmeans(Z: torch.Tensor, num_inducing: int, iterations: int = 25) -> torch.Tensor:
    """``num_inducing`` k-means centres ``(M, q)`` of the latents ``Z (N, q)`` (Lloyd).

    Deterministic: started from :func:`inducing_subset`; an empty cluster keeps its centre.
    Each iteration costs one ``N x M`` distance matrix.
    """
    Z = Z.detach()
    centres = inducing_subset(Z, num_inducing)
    for _ in range(iterations):
        label = squared_distances(Z, centres).argmin(dim=1)
        sums = torch.zeros_like(centres).index_add_(0, label, Z)
        counts = torch.bincount(label, minlength=centres.shape[0]).to(Z.dtype)[:, None]
        updated = torch.where(counts > 0, sums / counts.clamp_min(1.0), centres)
        if torch.equal(updated, centres):
            break
        centres = updated
    return centres


_TRSM = {torch.float64: blas.dtrsm, torch.float32: blas.strsm}
_SYRK = {torch.float64: blas.dsyrk, torch.float32: blas.ssyrk}


def _solve_lower_(L: torch.Tensor, B: torch.Tensor, transpose: bool = False) -> torch.Tensor:
    """``L^-1 B`` (or ``L^-T B``) written into ``B``, for lower ``L (M, M)`` and ``B (M, n)``.

    ``B`` must be a contiguous (row-major) block; it is returned. On the CPU this is BLAS
    ``trsm`` on the column-major view ``B^T`` (a right-hand solve, ``B^T L^-T``): the same
    triangular solve as ``torch.linalg.solve_triangular``, without the column-major copy of
    ``B`` in and out that torch makes (at ``N = 10^4``, ``M = 100`` those copies were about
    a sixth of an evaluation). Elsewhere it is torch's solve, copied back.
    """
    trsm = _TRSM.get(B.dtype) if B.device.type == "cpu" and B.is_contiguous() else None
    if trsm is None:
        B.copy_(torch.linalg.solve_triangular(L.mT if transpose else L, B, upper=transpose))
        return B
    # B^T (column-major view of B) times op(L^T)^-1: L^-T for L^-1 B, L^-1 for L^-T B.
    # L^T is the column-major view of L: upper triangular.
    out = trsm(1.0, L.detach().numpy().T, B.numpy().T, side=1, lower=0,
               trans_a=int(transpose), overwrite_b=1)
    if not out.flags.f_contiguous or out.ctypes.data != B.data_ptr():
        B.copy_(torch.from_numpy(out.T))  # scipy had to copy: write the result back
    return B


def _cross_kernel(inducing: torch.Tensor, Z: torch.Tensor, b1: float, b2: float) -> torch.Tensor:
    """``k(Z_u, Z) (M, n)`` as :func:`~motionlatent.gplvm.kernels.rbf_kernel` gives it, in
    one product and one ``exp`` in place.

    The exponent ``log b1 - |z_u - z|^2 / (2 b2^2)`` is the product of ``[Z_u / b2^2,
    log b1 - |z_u|^2 / (2 b2^2), 1]`` and ``[Z, 1, -|z|^2 / (2 b2^2)]^T``, clamped at
    ``log b1`` against round-off (the distance clamped at 0): two passes over the ``(M,
    n)`` result where ``rbf_kernel`` makes six (at ``N = 10^4``, ``M = 100``: 11 ms of a
    67 ms evaluation before, on a loaded machine).
    """
    scale = 1.0 / b2**2
    log_b1 = math.log(b1)
    ones = torch.ones_like(Z[:, :1])
    left = torch.cat([inducing * scale,
                      log_b1 - 0.5 * scale * inducing.pow(2).sum(1, keepdim=True),
                      torch.ones_like(inducing[:, :1])], dim=1)
    right = torch.cat([Z, ones, -0.5 * scale * Z.pow(2).sum(1, keepdim=True)], dim=1)
    return (left @ right.T).clamp_max_(log_b1).exp_()


def _gram_add_(V: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """``out += V V^T`` for ``V (M, n)`` and ``out (M, M)``; returns ``out``.

    On the CPU this is BLAS ``syrk`` (half the multiplications of ``V @ V.T``) on the
    column-major view ``V^T``, whose triangle is then mirrored; elsewhere ``addmm``.
    """
    syrk = _SYRK.get(V.dtype) if V.device.type == "cpu" and V.is_contiguous() else None
    if syrk is None:
        return out.addmm_(V, V.T)
    upper = torch.from_numpy(syrk(1.0, V.numpy().T, trans=1))  # the upper triangle holds V V^T
    return out.add_(upper.triu()).add_(upper.triu(1).T)


def _cross_kernel_gradient(
    E: torch.Tensor, Z_u: torch.Tensor, Z: torch.Tensor, b2: float
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Chain ``E = G * K`` (``G = dnll/dK`` of ``K = k(Z_u, Z)``) to ``Z_u``, ``Z`` and ``b2``.

    ``dnll/dz_n = (E^T Z_u - e_n z_n) / b2^2`` (``e`` column sums), ``dnll/dz_u_m = (E Z -
    r_m z_u_m) / b2^2`` (``r`` row sums) and ``dnll/db2 = sum(E * R) / b2^3``, where the
    squared distances ``R`` enter only through ``sum(E * R) = e.|z|^2 + r.|z_u|^2 - 2 sum(Z_u *
    E Z)``: no second pass over ``R``.
    """
    q = Z.shape[1]
    EZ1 = E @ torch.nn.functional.pad(Z, (0, 1), value=1.0)  # [E Z | r]
    EtZu1 = E.T @ torch.nn.functional.pad(Z_u, (0, 1), value=1.0)  # [E^T Z_u | e]
    EZ, r = EZ1[:, :q], EZ1[:, q]
    EtZu, e = EtZu1[:, :q], EtZu1[:, q]
    grad_Z = (EtZu - e[:, None] * Z) / b2**2
    grad_Z_u = (EZ - r[:, None] * Z_u) / b2**2
    weighted_R = float(e @ Z.pow(2).sum(1) + r @ Z_u.pow(2).sum(1) - 2.0 * (Z_u * EZ).sum())
    return grad_Z, grad_Z_u, weighted_R / b2**3


@torch.no_grad()
def sparse_rbf_nll_and_gradient(
    Z: torch.Tensor,
    inducing: torch.Tensor,
    raw_signal_variance: torch.Tensor,
    raw_lengthscale: torch.Tensor,
    raw_noise_variance: torch.Tensor,
    Y: torch.Tensor,
    min_noise_variance: float = 0.0,
    jitter: float = 1e-6,
    trace_term: bool = True,
    chunk_size: int | None = None,
) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
    r"""The VFE (``trace_term=True``) or DTC negative log-likelihood and its gradient, closed form.

    With ``V = L_uu^-1 K_uf``, ``T = V V^T`` (BLAS ``syrk``), ``V_y = V Y``,
    ``B = I + T / b3 = L_B L_B^T`` and ``c = L_B^-1 V_y / b3``:

        nll = N D / 2 log(2 pi b3) + D sum log diag L_B + |Y|^2 / (2 b3) - |c|^2 / 2
              [+ D / (2 b3) (N b1 - tr T)]

    The value depends on ``K_uu`` and ``K_uf`` only through ``Q_nn = V^T V``, so from
    ``G_V = dnll/dV = 2 G_T V + G_y Y^T`` (``G_T = (D B^-1 + w w^T [- D I]) / (2 b3)``,
    ``G_y = -w / b3``, ``w = B^-1 V_y / b3``): ``dnll/dK_uf = L_uu^-T G_V`` and ``dnll/dK_uu =
    -L_uu^-T (G_V V^T) L_uu^-1 / 2``, where ``G_V V^T = 2 G_T T + G_y V_y^T`` is ``M x M``.
    Per evaluation: two triangular solves with ``N`` right-hand sides, ``M x M x N`` and
    ``M x D x N`` products for the statistics and one ``M x (M + D) x N`` for ``G_V``
    (``Y`` used in place, never copied transposed), the kernel in one thin product and an
    ``exp`` (:func:`_cross_kernel`), a few elementwise passes over ``(M, N)``, ``O(M^3)``;
    no autograd graph. The solves are BLAS ``trsm`` in place (:func:`_solve_lower_`): at
    ``N = 10^4``, ``D = 74``, ``M = 100`` an evaluation took 0.052 s of CPU against 0.062 s
    through ``torch.linalg.solve_triangular`` (0.64 against 0.78 s at ``N = 10^5``); the
    fused kernel, ``syrk`` and the untransposed ``Y`` then took 11 % off
    (scripts/benchmarks/NOTES.md, fifth pass). ``dnll/dK_uf`` is not formed as ``(L_uu^-T
    2 G_T L_uu^-1) K_uf + ...``, which saves the second solve but lost three digits of the
    inducing inputs' gradient (a badly conditioned ``K_uu`` enters twice).
    Large problems are taken in chunks of points, in two passes (the statistics ``T``,
    ``V_y``, then the gradient, recomputing the chunk's ``K_uf`` and ``V``), so the ``(M,
    chunk)`` temporaries stay in cache: at ``N = 10^5``, ``M = 100`` whole ``(M, N)``
    matrices are 80 MB each, and chunks of 2048 took 0.78 s of CPU instead of 1.35 s; at
    ``N = 10^4`` (8 MB) one chunk was faster (60 ms against 76 ms), the recomputation
    costing more than the cache misses.
    ``V`` is formed by a solve, never ``L_uu^-1 (K_uf K_fu) L_uu^-T``, which would square the
    condition number of ``K_uu`` (at the noise floor of noise-free data that wrecked the
    gradient).

    Args:
        Z: ``(N, q)`` latents; ``inducing``: ``(M, q)``.
        raw_signal_variance, raw_lengthscale, raw_noise_variance: as :class:`GPLVM` stores
            them (``b = softplus(raw)``, plus ``min_noise_variance`` for ``b3``).
        Y: ``(N, D)`` centred data.
        jitter: added to ``diag K_uu`` relative to ``b1``.
        trace_term: ``True`` for Titsias' bound, ``False`` for DTC.
        chunk_size: data points per chunk; ``None``: all of them while ``M N <= 2^21``
            (16 MB per matrix), else :data:`CHUNK_SIZE`.

    Returns:
        ``(value, (grad_Z, grad_inducing, grad_raw_signal_variance, grad_raw_lengthscale,
        grad_raw_noise_variance))``.
    """
    b1, slope1 = softplus_with_slope(float(raw_signal_variance))
    b2, slope2 = softplus_with_slope(float(raw_lengthscale))
    b3, slope3 = softplus_with_slope(float(raw_noise_variance))
    b3 += min_noise_variance
    N, D = Y.shape
    M = inducing.shape[0]
    eye = torch.eye(M, dtype=Z.dtype, device=Z.device)
    k_uu = rbf_kernel(inducing, inducing, b1, b2)
    L_uu, _ = robust_cholesky(k_uu + (jitter * b1) * eye)
    if chunk_size is None:
        chunk_size = N if M * N <= 2**21 else CHUNK_SIZE
    chunks = [slice(start, min(start + chunk_size, N)) for start in range(0, N, chunk_size)]

    def kernel_and_v(rows: slice) -> tuple[torch.Tensor, torch.Tensor]:
        """``K_uf`` of the chunk and ``V = L_uu^-1 K_uf`` (a second buffer)."""
        K_uf = _cross_kernel(inducing, Z[rows], b1, b2)
        return K_uf, _solve_lower_(L_uu, K_uf.clone())

    # Pass 1: T = sum over chunks of V V^T, V_y of V Y.
    T = torch.zeros(M, M, dtype=Z.dtype, device=Z.device)
    Vy = torch.zeros(M, D, dtype=Z.dtype, device=Z.device)
    saved = None
    for rows in chunks:
        K_uf, V = kernel_and_v(rows)
        _gram_add_(V, T)
        Vy.addmm_(V, Y[rows])
        saved = (K_uf, V) if len(chunks) == 1 else None  # one chunk: pass 2 reuses it
    L_B, _ = robust_cholesky(eye + T / b3)
    c = torch.linalg.solve_triangular(L_B, Vy, upper=False) / b3
    B_inv = torch.cholesky_inverse(L_B)
    w = B_inv @ Vy / b3
    yy = float(Y.pow(2).sum())
    trace_T = float(T.diagonal().sum())
    value = (
        0.5 * N * D * math.log(2 * math.pi * b3)
        + D * float(L_B.diagonal().log().sum())
        + 0.5 * yy / b3
        - 0.5 * float(c.pow(2).sum())
    )
    G_T = (D * B_inv + w @ w.T) / (2 * b3)
    w_norm = float(w.pow(2).sum())
    grad_b3 = (
        0.5 * N * D / b3
        - 0.5 * D * float((B_inv * T).sum()) / b3**2
        - 0.5 * yy / b3**2
        + w_norm / b3
        + 0.5 * float((w * (T @ w)).sum()) / b3**2
    )
    grad_b1 = 0.0
    if trace_term:
        value += 0.5 * D * (N * b1 - trace_T) / b3
        G_T = G_T - (0.5 * D / b3) * eye
        grad_b3 -= 0.5 * D * (N * b1 - trace_T) / b3**2
        grad_b1 += 0.5 * D * N / b3
    G_y = -w / b3
    # Pass 2, per chunk: G_V = 2 G_T V + G_y Y^T, dnll/dK_uf = L_uu^-T G_V, E = that * K_uf.
    G_T2 = 2.0 * G_T
    grad_Z = torch.empty_like(Z)
    grad_inducing = torch.zeros_like(inducing)
    grad_b2 = 0.0
    for rows in chunks:
        K_uf, V = saved if saved is not None else kernel_and_v(rows)
        G_V = torch.mm(G_T2, V).addmm_(G_y, Y[rows].T)
        E = _solve_lower_(L_uu, G_V, transpose=True).mul_(K_uf)
        grad_Z[rows], grad_chunk, grad_b2_chunk = _cross_kernel_gradient(
            E, inducing, Z[rows], b2
        )
        grad_inducing += grad_chunk
        grad_b2 += grad_b2_chunk
        grad_b1 += float(E.sum()) / b1
    GVVt = 2.0 * G_T @ T + G_y @ Vy.T  # G_V V^T, (M, M)
    G_uu = torch.linalg.solve_triangular(
        L_uu.mT, torch.linalg.solve_triangular(L_uu.mT, GVVt, upper=True).mT, upper=True
    )
    G_uu = -0.25 * (G_uu + G_uu.mT)  # -L^-T (G_V V^T) L^-1 / 2, symmetrised
    # K_uu = k(Z_u, Z_u) + jitter b1 I: both arguments move, so twice the cross-kernel chain.
    E_uu = G_uu * k_uu
    _, grad_uu, grad_b2_uu = _cross_kernel_gradient(E_uu, inducing, inducing, b2)
    grad_inducing = grad_inducing + 2.0 * grad_uu
    grad_b2 += grad_b2_uu
    grad_b1 += float(E_uu.sum()) / b1 + jitter * float(G_uu.diagonal().sum())
    scalar = functools.partial(torch.tensor, dtype=Z.dtype, device=Z.device)
    return scalar(value), (
        grad_Z,
        grad_inducing,
        scalar(grad_b1 * slope1),
        scalar(grad_b2 * slope2),
        scalar(grad_b3 * slope3),
    )


class _SparseRBFNLL(torch.autograd.Function):
    """:func:`sparse_rbf_nll_and_gradient` as one autograd node (for models with priors)."""

    @staticmethod
    def forward(  # type: ignore[override]
        ctx, Z, inducing, raw1, raw2, raw3, Y, floor, jitter, trace
    ):
        value, gradients = sparse_rbf_nll_and_gradient(
            Z, inducing, raw1, raw2, raw3, Y, floor, jitter, trace
        )
        ctx.save_for_backward(*gradients)
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        return (*(grad * g for g in ctx.saved_tensors), None, None, None, None)


class _SparsePosterior(NamedTuple):
    """What prediction needs: ``f* = a^T m`` and ``var f* = b1 - |a|^2 + a^T S a``.

    ``a = L_uu^-1 k(Z_u, z*)`` (whitened), ``m`` and ``S`` the whitened ``q(u)``.
    """

    Z: torch.Tensor  # (N, q) training latents (project starts from them)
    inducing: torch.Tensor  # (M, q)
    L_uu: torch.Tensor  # (M, M) lower Cholesky factor of K_uu + jitter
    mean: torch.Tensor  # (M, D) whitened posterior mean of u
    covariance: torch.Tensor  # (M, M) whitened posterior covariance of u
    signal_variance: torch.Tensor
    lengthscale: torch.Tensor


class _Terms(NamedTuple):
    """The pieces of the collapsed bound shared by ``nll`` and the posterior."""

    V: torch.Tensor  # (M, N) L_uu^-1 K_uf
    scale: torch.Tensor  # Lambda^-1/2: scalar (vfe, dtc) or (N,) (fitc)
    L_B: torch.Tensor  # (M, M) lower Cholesky factor of I + A A^T
    c: torch.Tensor  # (M, D) L_B^-1 A Lambda^-1/2 Y


class SparseGPLVM(GPLVM):
    """A GPLVM whose likelihood uses ``M`` learnable inducing inputs: ``O(N M^2)`` per step.

    The interface is :class:`GPLVM`'s (``nll``, ``predict``, ``confidence``, ``project``,
    ``reconstruct``, priors on the point latents ``Z``, training with ``GPLVMLitModule`` /
    ``fit_gplvm`` / ``LatentSpaceFitter``, ``export_latent_space`` / ``load_latent_space``);
    the approximation is the module docstring's. ``nll()`` is ``-F`` (for ``"vfe"`` an
    upper bound on the exact NLL) plus the priors' terms. Predictions use the optimal
    ``q(u)`` of the approximation (for ``"vfe"`` and ``"dtc"`` the same:
    ``mean = K_*u (K_uu + K_uf K_fu / b3)^-1 K_uf Y / b3``). Float64 throughout.

    The priors apply unchanged, but ``DynamicsPrior`` and ``KernelBackConstraint`` are
    themselves exact GPs / kernel regressions (``N x N``): with them the model no longer
    scales; ``GaussianPrior`` does.

    Args:
        Y: ``(N, D)`` data in data units.
        latent_dim: ``q``.
        num_inducing: ``M`` (``<= N``).
        inducing_init: initial inducing inputs: an ``(M, q)`` array, or a function
            ``(Z0, M) -> (M, q)`` of the initial latents (default :func:`inducing_kmeans`;
            :func:`inducing_subset`).
        learn_inducing: optimise the inducing inputs (else they stay where they start).
        approximation: ``"vfe"``, ``"dtc"`` or ``"fitc"`` (:data:`APPROXIMATIONS`).
        jitter: added to ``diag K_uu``, relative to ``b1``: inducing inputs that move
            close together make ``K_uu`` singular in float64 (1e-6 is GPflow's default).
        **options: the keyword arguments of :class:`GPLVM` (``Z_init``, ``prior``,
            ``sequence_lengths``, ``scale_data``, initial hyperparameters, ``dtype``, ...).

    Raises:
        ValueError: as :class:`GPLVM`, and for ``num_inducing`` not in ``[1, N]``, an
            unknown ``approximation``, a negative ``jitter`` or inducing inputs of the wrong
            shape.
    """

    def __init__(
        self,
        Y: Any,
        latent_dim: int = 2,
        *,
        num_inducing: int = 100,
        inducing_init: Any | InducingInit | None = None,
        learn_inducing: bool = True,
        approximation: str = "vfe",
        jitter: float = 1e-6,
        **options: Any,
    ) -> None:
        super().__init__(Y, latent_dim, **options)
        if approximation not in APPROXIMATIONS:
            raise ValueError(
                f"approximation must be one of {APPROXIMATIONS}, got {approximation!r}"
            )
        if isinstance(num_inducing, bool) or not isinstance(num_inducing, int) or not (
            1 <= num_inducing <= self.num_data
        ):
            raise ValueError(
                f"num_inducing must be an int in [1, N = {self.num_data}], got {num_inducing!r}"
            )
        if not (math.isfinite(jitter) and jitter >= 0):
            raise ValueError(f"jitter must be a finite number >= 0, got {jitter!r}")
        self.approximation = approximation
        self.jitter = float(jitter)
        self.learn_inducing = bool(learn_inducing)
        with torch.no_grad():
            Z0 = self.Z.detach()
        if inducing_init is None:
            inducing_init = inducing_kmeans
        name = "inducing_init"
        if callable(inducing_init):
            name = (
                "inducing_init (returned by "
                f"{getattr(inducing_init, '__name__', type(inducing_init).__name__)})"
            )
            inducing_init = inducing_init(Z0, num_inducing)
        Z_u = as_matrix(inducing_init, name, dtype=self.Y.dtype, device=self.Y.device)
        if Z_u.shape != (num_inducing, latent_dim):
            raise ValueError(
                f"{name} must have shape ({num_inducing}, {latent_dim}), got "
                f"{tuple(Z_u.shape)}"
            )
        self.inducing = nn.Parameter(
            Z_u.detach().clone(memory_format=torch.contiguous_format),
            requires_grad=self.learn_inducing,
        )

    @staticmethod
    def _median_distance(Z: torch.Tensor) -> float:
        """The exact model's length-scale start, on at most 2000 evenly spaced latents."""
        subset = Z[_evenly_spaced(Z.shape[0], min(Z.shape[0], _MEDIAN_SUBSET), Z.device)]
        return GPLVM._median_distance(subset)

    @property
    def num_inducing(self) -> int:
        """``M``, the number of inducing inputs."""
        return self.inducing.shape[0]

    @property
    def sparse_options(self) -> dict[str, Any]:
        """The constructor arguments beyond :class:`GPLVM`'s (plain data)."""
        return {
            "num_inducing": self.num_inducing,
            "learn_inducing": self.learn_inducing,
            "approximation": self.approximation,
            "jitter": self.jitter,
        }

    @property
    def config(self) -> dict[str, Any]:
        """:class:`GPLVM`'s ``config`` plus ``options`` (:attr:`sparse_options`).

        A latent-space file stores it; ``load_latent_space`` passes ``options`` back to the
        constructor (the inducing inputs themselves are in the state dict).
        """
        return {**super().config, "options": self.sparse_options}

    # -- the bound -------------------------------------------------------------------------

    def _inducing_factor(self, b1: torch.Tensor, b2: torch.Tensor) -> torch.Tensor:
        """Lower Cholesky factor of ``K_uu + jitter b1 I`` (escalating if still singular)."""
        K_uu = rbf_kernel(self.inducing, self.inducing, b1, b2)
        K_uu = K_uu + torch.diag_embed((self.jitter * b1).expand(self.num_inducing))
        L_uu, _ = robust_cholesky(K_uu)
        return L_uu

    def _terms(
        self, Z: torch.Tensor, L_uu: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor,
        b3: torch.Tensor,
    ) -> _Terms:
        V = torch.linalg.solve_triangular(L_uu, rbf_kernel(self.inducing, Z, b1, b2), upper=False)
        if self.approximation == "fitc":
            # diag(K_nn - Q_nn) >= 0 in exact arithmetic; round-off must not make Lambda < b3.
            scale = (b3 + (b1 - V.pow(2).sum(dim=0)).clamp_min(0.0)).rsqrt()
            A = V * scale
            AY = A @ (self.Y * scale[:, None])
        else:
            scale = b3.rsqrt()
            A = V * scale
            AY = (A @ self.Y) * scale
        B = torch.addmm(torch.eye(self.num_inducing, dtype=A.dtype, device=A.device), A, A.T)
        L_B = torch.linalg.cholesky(B)  # B >= I: always positive definite
        c = torch.linalg.solve_triangular(L_B, AY, upper=False)
        return _Terms(V, scale, L_B, c)

    def data_nll(self) -> torch.Tensor:
        """``-F``, the approximation's negative log-likelihood of the data (no priors), nats.

        VFE and DTC take :func:`sparse_rbf_nll_and_gradient` (closed-form gradient, one
        autograd node); FITC, whose per-point noise needs ``diag Q_nn``, goes through
        autograd (:meth:`data_nll_autograd`).
        """
        if self.approximation == "fitc":
            return self.data_nll_autograd()
        return _SparseRBFNLL.apply(
            self.Z, self.inducing, self.raw_signal_variance, self.raw_lengthscale,
            self.raw_noise_variance, self.Y, float(self.min_noise_variance), self.jitter,
            self.approximation == "vfe",
        )

    def data_nll_autograd(self) -> torch.Tensor:
        """:meth:`data_nll` written with differentiable tensor operations (the reference)."""
        b1, b2, b3 = self.signal_variance, self.lengthscale, self.noise_variance
        terms = self._terms(self.Z, self._inducing_factor(b1, b2), b1, b2, b3)
        N, D = self.Y.shape
        if terms.scale.ndim == 0:
            log_noise = -2.0 * N * terms.scale.log()
            data_fit = self.Y.pow(2).sum() * terms.scale.pow(2)
        else:
            log_noise = -2.0 * terms.scale.log().sum()
            data_fit = (self.Y.pow(2).sum(dim=1) * terms.scale.pow(2)).sum()
        log_det = log_noise + 2.0 * terms.L_B.diagonal().log().sum()
        value = 0.5 * (
            D * log_det + data_fit - terms.c.pow(2).sum() + N * D * math.log(2 * math.pi)
        )
        if self.approximation == "vfe":
            # tr(K_nn - Q_nn) / b3 = N b1 / b3 - |V|^2 / b3
            value = value + 0.5 * D * (N * b1 - terms.V.pow(2).sum()) / b3
        return value

    def nll(self, include_prior: bool = True) -> torch.Tensor:
        """``-F`` plus each prior's ``nll`` (unless ``include_prior=False``); scalar, nats.

        For ``"vfe"`` the data term is an upper bound on :class:`GPLVM`'s ``nll`` at the
        same latents and hyperparameters (equal when ``Z_u = Z``).
        """
        value = self.data_nll()
        if include_prior:
            Z = self.Z
            for prior in self.priors:
                value = value + prior.nll(Z, self.sequence_lengths)
        return value

    @property
    def has_closed_form_gradient(self) -> bool:
        """VFE / DTC without priors or back-constraint: :meth:`nll_and_gradient` is direct."""
        return (
            type(self) is SparseGPLVM
            and self.approximation != "fitc"
            and self.back_constraint is None
            and len(self.priors) == 0
        )

    def nll_and_gradient(self) -> tuple[torch.Tensor, dict[nn.Parameter, torch.Tensor]]:
        """``nll()`` and its gradient w.r.t. every trainable parameter.

        Closed form (:func:`sparse_rbf_nll_and_gradient`) when
        :attr:`has_closed_form_gradient`, autograd otherwise: the same numbers.

        Returns:
            ``(value, {parameter: gradient})``, detached; ``.grad`` is left untouched.
        """
        if self.has_closed_form_gradient:
            value, gradients = sparse_rbf_nll_and_gradient(
                self.latents, self.inducing, self.raw_signal_variance, self.raw_lengthscale,
                self.raw_noise_variance, self.Y, float(self.min_noise_variance), self.jitter,
                self.approximation == "vfe",
            )
            named = (self.latents, self.inducing, self.raw_signal_variance,
                     self.raw_lengthscale, self.raw_noise_variance)
            return value, {
                p: g for p, g in zip(named, gradients, strict=True) if p.requires_grad
            }
        parameters = [p for p in self.parameters() if p.requires_grad]
        with torch.enable_grad():
            value = self.nll()
            gradients = torch.autograd.grad(value, parameters, allow_unused=True)
        return value.detach(), {
            p: torch.zeros_like(p) if g is None else g
            for p, g in zip(parameters, gradients, strict=True)
        }

    # -- prediction ------------------------------------------------------------------------

    def _posterior(self) -> _SparsePosterior:
        """The approximation's optimal ``q(u)``, whitened: ``m = L_B^-T c``, ``S = B^-1``."""
        b1, b2, b3 = self.signal_variance, self.lengthscale, self.noise_variance
        Z = self.Z
        L_uu = self._inducing_factor(b1, b2)
        terms = self._terms(Z, L_uu, b1, b2, b3)
        mean = torch.linalg.solve_triangular(terms.L_B.mT, terms.c, upper=True)
        covariance = torch.cholesky_inverse(terms.L_B)
        return _SparsePosterior(Z, self.inducing, L_uu, mean, covariance, b1, b2)

    @staticmethod
    def _predict_normalised(  # type: ignore[override]
        Z_new: torch.Tensor, posterior: _SparsePosterior
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean ``(P, D)`` (normalised units) and variance ``(P,)`` at ``Z_new (P, q)``."""
        K_up = rbf_kernel(
            posterior.inducing, Z_new, posterior.signal_variance, posterior.lengthscale
        )
        a = torch.linalg.solve_triangular(posterior.L_uu, K_up, upper=False)  # (M, P)
        mean = a.T @ posterior.mean
        variance = posterior.signal_variance - a.pow(2).sum(dim=0)
        variance = variance + (a * (posterior.covariance @ a)).sum(dim=0)
        return mean, variance.clamp_min(0.0)

    def reconstruct(self) -> torch.Tensor:
        """Posterior mean ``(N, D)`` at the training latents, in data units."""
        posterior = self._posterior()
        mean, _ = self._predict_normalised(posterior.Z, posterior)
        return mean * self.data_scale + self.data_mean


class StochasticSparseGPLVM(SparseGPLVM):
    r"""Sparse GPLVM with an explicit ``q(u)``, trained on mini-batches (``N >= 10^5``).

    ``q(v) = N(m, S)`` with ``u = L_uu v`` (whitened; ``m (M, D)``, ``S = L_S L_S^T (M,
    M)`` shared by the ``D`` outputs) and the uncollapsed bound (Hensman et al. 2013)

        F = sum_n E_q[log N(y_n | f_n, b3 I)] - KL(q(v) || N(0, I)),

    ``E_q[...] = -D/2 log(2 pi b3) - (|y_n - a_n^T m|^2 + D (b1 - |a_n|^2 + a_n^T S a_n))
    / (2 b3)`` with ``a_n = L_uu^-1 k(Z_u, z_n)``. At its optimal ``q`` it equals the
    collapsed (``"vfe"``) bound, and ``q`` starts there (computed once from the initial
    latents). ``nll()`` is ``-F`` on all the data; ``training_nll()`` is the unbiased
    estimate ``N / B`` times a random batch of ``B = batch_size`` points (drawn without
    replacement from torch's global generator, so ``seed_everything`` fixes it), which
    ``GPLVMLitModule`` minimises: train it with Adam (``trainer=adam_stochastic``), not
    L-BFGS, whose line search needs a deterministic objective. Only the latents of the
    batch get a gradient from the data term in a step. With ``natural_gradient_lr`` the
    ``q(u)`` part is instead taken by natural-gradient steps (Hensman et al. 2013's SVI),
    one per :meth:`training_nll` call, and Adam optimises only the rest.

    Args:
        Y, latent_dim: as :class:`SparseGPLVM`.
        batch_size: ``B``, points per step (capped at ``N``).
        q_update_every: every this many :meth:`training_nll` calls, set ``q(u)`` to its
            optimum at the current latents and hyperparameters first (:meth:`optimal_q_`,
            one ``O(N M^2)`` pass); ``"epoch"``: once per pass over the data (every
            ``ceil(N / batch_size)`` calls; at N = 10^5 this halved the reconstruction
            nMSE of a 3000-step fit for 30 % more time, ``scripts/benchmarks/NOTES.md``);
            ``0`` (default): never, ``q(u)`` follows its gradient.
        natural_gradient_lr: ``rho`` in ``[0, 1]``: if positive, every :meth:`training_nll`
            call first takes a natural-gradient step of this size on ``q(u)`` from its
            batch (:meth:`natural_gradient_step_`, Hensman et al. 2013) and ``q_mean`` /
            ``q_sqrt`` are frozen to the optimiser (``requires_grad=False``): Adam then
            moves only the latents, inducing inputs and hyperparameters (at N = 10^5 and
            300 s of CPU, rho = 0.1 reached nMSE 0.034 where Adam on ``q(u)`` with
            ``q_update_every="epoch"`` reached 0.041; the ``sparse_gplvm_stochastic``
            preset's setting, ``scripts/benchmarks/NOTES.md``). ``0`` (default): ``q(u)``
            is one more Adam parameter.
        **options: the keyword arguments of :class:`SparseGPLVM` (``approximation`` must
            stay ``"vfe"``: the uncollapsed bound is the variational one).
    """

    def __init__(
        self, Y: Any, latent_dim: int = 2, *, batch_size: int = 1000,
        q_update_every: int | str = 0, natural_gradient_lr: float = 0.0, **options: Any,
    ) -> None:
        if options.get("approximation", "vfe") != "vfe":
            raise ValueError(
                "StochasticSparseGPLVM is the variational ('vfe') bound; got approximation="
                f"{options['approximation']!r}"
            )
        super().__init__(Y, latent_dim, **options)
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        self.batch_size = min(batch_size, self.num_data)
        if q_update_every == "epoch":
            q_update_every = -(-self.num_data // self.batch_size)
        if (isinstance(q_update_every, bool) or not isinstance(q_update_every, int)
                or q_update_every < 0):
            raise ValueError(f"q_update_every must be an int >= 0 or 'epoch', got "
                             f"{q_update_every!r}")
        self.q_update_every = q_update_every
        if (isinstance(natural_gradient_lr, bool)
                or not isinstance(natural_gradient_lr, (int, float))
                or not 0.0 <= natural_gradient_lr <= 1.0):
            raise ValueError(
                f"natural_gradient_lr must be a number in [0, 1], got {natural_gradient_lr!r}"
            )
        self.natural_gradient_lr = float(natural_gradient_lr)
        self._training_calls = 0
        M, D = self.num_inducing, self.data_dim
        by_gradient = self.natural_gradient_lr == 0.0
        self.q_mean = nn.Parameter(self.Y.new_zeros(M, D), requires_grad=by_gradient)
        self.q_sqrt = nn.Parameter(self.Y.new_zeros(M, M), requires_grad=by_gradient)
        self.optimal_q_()

    @torch.no_grad()
    def optimal_q_(self) -> None:
        """Set ``q(u)`` (in place) to the collapsed bound's optimum at the current state.

        Then ``nll()`` equals :class:`SparseGPLVM`'s ``nll()`` at the same latents, inducing
        inputs and hyperparameters. One pass over all ``N`` points (``O(N M^2)``).
        """
        posterior = SparseGPLVM._posterior(self)
        self.q_mean.copy_(posterior.mean)
        self.q_sqrt.copy_(torch.linalg.cholesky(posterior.covariance))

    @torch.no_grad()
    def natural_gradient_step_(self, index: torch.Tensor | None = None,
                               lr: float | None = None) -> None:
        r"""One natural-gradient step on ``q(u)`` from the points ``index`` (all if ``None``).

        In the natural parameters ``theta_1 = S^-1 m``, ``theta_2 = -S^-1 / 2`` of ``q(v)``,
        a step of size ``rho = lr`` (default :attr:`natural_gradient_lr`) is ``theta <- (1 -
        rho) theta + rho theta_hat``, with ``theta_hat`` the optimum of :meth:`minibatch_nll`
        on the batch: ``S_hat^-1 = I + s A A^T / b3``, ``S_hat^-1 m_hat = s A Y / b3``
        (``A = [a_n]`` of the batch, ``s = N / B``; Hensman et al. 2013). Latents, inducing
        inputs and hyperparameters stay fixed. With ``rho = 1`` and all points it lands on
        :meth:`optimal_q_`'s ``q(u)``; with all points and any ``rho`` in ``(0, 1]`` the
        bound does not get worse (``KL(q || q_hat)`` falls along the segment). ``O(B M^2 +
        M^3)``.
        """
        rho = self.natural_gradient_lr if lr is None else lr
        if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not 0.0 < rho <= 1.0:
            raise ValueError(f"lr (natural_gradient_lr if None) must be in (0, 1], got {rho!r}")
        if index is None:
            Y, a, scale = self.Y, self._projection(self.Z), 1.0
        else:
            Y, a, scale = self._batch(index)
        self._natural_step(Y, a, scale, float(rho))

    def _natural_step(self, Y: torch.Tensor, a: torch.Tensor, scale: float, rho: float) -> None:
        """:meth:`natural_gradient_step_` given ``Y (B, D)``, ``a (M, B)`` and ``N / B``."""
        a = a.detach()
        weight = scale / float(self.noise_variance)
        eye = torch.eye(self.num_inducing, dtype=a.dtype, device=a.device)
        precision = torch.addmm(eye, a, a.T, alpha=weight)  # S_hat^-1
        theta_1 = (a @ Y) * weight  # S_hat^-1 m_hat
        if rho < 1.0:  # the convex combination with the current q(v)
            old_precision = torch.cholesky_inverse(self._covariance_root())
            precision = torch.lerp(old_precision, precision, rho)
            theta_1 = torch.lerp(old_precision @ self.q_mean, theta_1, rho)
        L_P = torch.linalg.cholesky(precision)  # positive definite: a mean of two such
        self.q_mean.copy_(torch.cholesky_solve(theta_1, L_P))
        self.q_sqrt.copy_(torch.linalg.cholesky(torch.cholesky_inverse(L_P)))

    @property
    def sparse_options(self) -> dict[str, Any]:
        """:class:`SparseGPLVM`'s options (less ``approximation``, always VFE) plus
        ``batch_size``, ``q_update_every`` and ``natural_gradient_lr``."""
        options = super().sparse_options
        del options["approximation"]
        return {**options, "batch_size": self.batch_size, "q_update_every": self.q_update_every,
                "natural_gradient_lr": self.natural_gradient_lr}

    def _covariance_root(self) -> torch.Tensor:
        return torch.tril(self.q_sqrt)

    def _kl(self) -> torch.Tensor:
        """``KL(q(v) || N(0, I))`` summed over the ``D`` outputs."""
        L_S = self._covariance_root()
        M, D = self.q_mean.shape
        log_det = 2.0 * L_S.diagonal().abs().log().sum()
        return 0.5 * (D * (L_S.pow(2).sum() - M - log_det) + self.q_mean.pow(2).sum())

    def _projection(self, Z: torch.Tensor) -> torch.Tensor:
        """``a = L_uu^-1 k(Z_u, Z)``, ``(M, B)`` for latents ``Z (B, q)``."""
        b1, b2 = self.signal_variance, self.lengthscale
        L_uu = self._inducing_factor(b1, b2)
        return torch.linalg.solve_triangular(L_uu, rbf_kernel(self.inducing, Z, b1, b2),
                                             upper=False)

    def _batch(self, index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, float]:
        """``Y (B, D)``, ``a (M, B)`` and ``N / B`` of the points ``index (B,)``."""
        index = torch.as_tensor(index, device=self.Y.device)
        if index.ndim != 1 or index.numel() == 0:
            raise ValueError(f"index must be a non-empty 1-D tensor, got {tuple(index.shape)}")
        return self.Y[index], self._projection(self.Z[index]), self.num_data / index.numel()

    def _expected_log_likelihood(self, Y: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``sum_n E_q[log N(y_n | f_n, b3 I)]`` over the points of ``Y (B, D)``, ``a (M, B)``."""
        b1, b3 = self.signal_variance, self.noise_variance
        residual = (Y - a.T @ self.q_mean).pow(2).sum()
        La = self._covariance_root().T @ a
        B, D = Y.shape
        variance = B * b1 - a.pow(2).sum() + La.pow(2).sum()
        return -0.5 * (B * D * torch.log(2 * math.pi * b3) + (residual + D * variance) / b3)

    def data_nll(self) -> torch.Tensor:
        """``-F`` on all the data (no priors), nats."""
        return self._kl() - self._expected_log_likelihood(self.Y, self._projection(self.Z))

    def minibatch_nll(self, index: torch.Tensor, include_prior: bool = True) -> torch.Tensor:
        """Unbiased estimate of ``nll()`` from the points ``index (B,)``: ``N / B`` scaling.

        The priors (if any) are evaluated on all latents (``GaussianPrior`` is ``O(N q)``).
        """
        return self._minibatch_nll(*self._batch(index), include_prior)

    def _minibatch_nll(self, Y: torch.Tensor, a: torch.Tensor, scale: float,
                       include_prior: bool = True) -> torch.Tensor:
        value = self._kl() - scale * self._expected_log_likelihood(Y, a)
        if include_prior:
            Z = self.Z
            for prior in self.priors:
                value = value + prior.nll(Z, self.sequence_lengths)
        return value

    def training_nll(self) -> torch.Tensor:
        """:meth:`minibatch_nll` on ``batch_size`` points drawn without replacement
        (after :meth:`optimal_q_` on every ``q_update_every``-th call, if set, and then,
        with ``natural_gradient_lr``, a natural-gradient step on ``q(u)`` from the batch:
        the loss is at the stepped ``q(u)``)."""
        self._training_calls += 1
        if self.q_update_every and self._training_calls % self.q_update_every == 0:
            self.optimal_q_()
        if self.batch_size == self.num_data:
            batch = self.Y, self._projection(self.Z), 1.0
        else:
            index = torch.randperm(self.num_data, device=self.Y.device)[: self.batch_size]
            batch = self._batch(index)
        if self.natural_gradient_lr:
            with torch.no_grad():
                self._natural_step(*batch, self.natural_gradient_lr)
        return self._minibatch_nll(*batch)

    def _posterior(self) -> _SparsePosterior:
        """The learnt ``q(u)`` (whitened)."""
        b1, b2 = self.signal_variance, self.lengthscale
        L_S = self._covariance_root()
        return _SparsePosterior(
            self.Z, self.inducing, self._inducing_factor(b1, b2), self.q_mean, L_S @ L_S.T,
            b1, b2,
        )

