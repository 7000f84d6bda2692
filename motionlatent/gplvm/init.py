"""Initial latent points ``Z (N, q)`` for a GPLVM, and re-orienting latents by sequence order.

The GPLVM optimisation is very sensitive to where it starts (METHOD.md). Each ``init_*``
function takes the (normalised) data and the latent dimension first, ``(Y, latent_dim,
...)``, so it can be handed to ``GPLVM(..., Z_init=...)`` directly or as a Hydra
``_partial_: true`` target that receives ``(Y, latent_dim)`` at run time.

Scale convention: PCA and eigenmap latents are rescaled so that latent axis 0 has unit
variance (PCA keeps its aspect ratio), which matches the unit-scale defaults of the priors.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import torch

from motionlatent._checks import as_matrix, check_latent_dim
from motionlatent.gplvm.kernels import squared_distances
from motionlatent.gplvm.pca import principal_components
from motionlatent.gplvm.priors import sequence_slices

if TYPE_CHECKING:
    from motionlatent.gplvm.model import GPLVM

log = logging.getLogger(__name__)

__all__ = [
    "init_from_array",
    "init_from_model",
    "check_laplacian_options",
    "init_laplacian",
    "init_pca",
    "init_random",
    "order_sequences",
]


def _data(Y: Any, latent_dim: int) -> torch.Tensor:
    Y = as_matrix(Y, "Y")
    check_latent_dim(latent_dim, Y.shape[0])
    return Y


def _fix_signs(Z: torch.Tensor) -> torch.Tensor:
    """Flip each column so that its largest-magnitude entry is positive (deterministic)."""
    pivot = Z.abs().argmax(dim=0)
    return Z * torch.sign(Z.gather(0, pivot[None]))


def init_pca(Y: Any, latent_dim: int) -> torch.Tensor:
    """Leading principal-component scores ``(N, q)`` of ``Y (N, D)``, axis 0 at unit variance.

    Raises:
        ValueError: on bad data (see ``GPLVM``) or ``latent_dim > D``.
    """
    Y = _data(Y, latent_dim)
    if latent_dim > Y.shape[1]:
        raise ValueError(f"init_pca: latent_dim = {latent_dim} exceeds D = {Y.shape[1]}")
    _, _, scores = principal_components(Y, latent_dim)
    return scores / scores[:, 0].std()


def check_laplacian_options(num_data: int, data_dim: int, latent_dim: int,
                            num_neighbours: int | str = "auto",
                            dims: Sequence[int] | None = None) -> None:
    """Raise ``ValueError`` if :func:`init_laplacian` cannot work on ``N = num_data`` points
    of ``data_dim`` dimensions with these options; cheap, so a pipeline can call it before
    its IK runs."""
    if num_neighbours != "auto" and (
        isinstance(num_neighbours, bool)
        or not isinstance(num_neighbours, int)
        or not (1 <= num_neighbours < num_data)
    ):
        raise ValueError(
            f"num_neighbours must be 'auto' or an int in [1, {num_data}), got {num_neighbours!r}"
        )
    if latent_dim >= num_data - 1:
        raise ValueError(f"init_laplacian needs N > latent_dim + 1, got N = {num_data}")
    if dims is not None:
        dims = list(dims)
        if not dims or any(
            not isinstance(d, int) or not -data_dim <= d < data_dim for d in dims
        ):
            raise ValueError(
                f"dims must be a non-empty list of column indices < {data_dim}, got {dims}"
            )


#: Smallest neighbourhood ``init_laplacian(num_neighbours="auto")`` tries.
AUTO_MIN_NEIGHBOURS = 10


def _connected(neighbours: torch.Tensor) -> bool:
    """Whether the symmetrised graph ``i ~ neighbours[i, :]`` is connected."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    num_data, k = neighbours.shape
    rows = torch.arange(num_data).repeat_interleave(k).numpy()
    graph = coo_matrix(([True] * rows.size, (rows, neighbours.reshape(-1).cpu().numpy())),
                       shape=(num_data, num_data))
    return connected_components(graph, directed=True, connection="weak")[0] == 1


def _auto_neighbours(order: torch.Tensor) -> int:
    """The smallest ``k >= AUTO_MIN_NEIGHBOURS`` (capped at ``N - 1``) whose k-NN graph is
    connected, from ``order (N, N - 1)``: each point's other points, nearest first.

    The graphs are nested in ``k`` (a larger ``k`` only adds edges), so connectedness is
    monotone and a bisection between the last disconnected and the first connected power
    of two finds the smallest ``k``.
    """
    num_data = order.shape[0]
    low, high = 0, min(AUTO_MIN_NEIGHBOURS, num_data - 1)
    while not _connected(order[:, :high]):
        low, high = high, min(2 * high, num_data - 1)
    while high - low > 1 and low >= AUTO_MIN_NEIGHBOURS:
        middle = (low + high) // 2
        low, high = (low, middle) if _connected(order[:, :middle]) else (middle, high)
    return high


def init_laplacian(
    Y: Any,
    latent_dim: int,
    num_neighbours: int | str = "auto",
    dims: Sequence[int] | None = None,
    heat_kernel_width: float | None = None,
) -> torch.Tensor:
    r"""Laplacian eigenmap of ``Y (N, D)`` (Belkin & Niyogi 2003) -> ``Z (N, q)``.

    1. Graph: ``i ~ j`` if either is among the other's ``num_neighbours`` nearest points (in
       the columns ``dims`` of ``Y`` only, if given: the paper's eigenmap on the punching arm).
    2. Heat-kernel weights ``W_ij = exp(-||y_i - y_j||^2 / t)`` on the edges.
    3. Generalised eigenproblem ``L f = lambda D f`` with ``D = diag(W 1)``, ``L = D - W``,
       solved as the symmetric ``D^-1/2 L D^-1/2 g = lambda g``, ``f = D^-1/2 g``; the
       ``q`` eigenvectors after the constant one are the embedding.

    Each latent column is centred and scaled to unit variance, signs fixed so that its
    largest-magnitude entry is positive. Dense (``O(N^3)``): fine up to a few thousand points.

    ``num_neighbours="auto"`` (the default) chooses the neighbourhood from the data: the
    smallest ``k >= 10`` whose graph is connected (10 where that is connected already).
    Movements sampled densely along time need it: every point's 10 or 30 nearest points lie
    on its own movement, so a fixed ``k`` leaves one graph component per movement.

    Args:
        Y: data.
        latent_dim: ``q``.
        num_neighbours: ``k`` of the k-NN graph, or ``"auto"``.
        dims: data columns to use (``None``: all).
        heat_kernel_width: ``t``; ``None`` uses the mean squared distance over the edges.

    Raises:
        ValueError: on bad data, ``num_neighbours`` outside ``[1, N)``, bad ``dims``, or a
            graph that is disconnected for the given ``k`` (use ``"auto"``).

    References:
        Belkin, M., Niyogi, P. (2003). Laplacian eigenmaps for dimensionality reduction and
        data representation. Neural Computation 15(6). doi:10.1162/089976603321780317
    """
    Y = _data(Y, latent_dim)
    num_data = Y.shape[0]
    check_laplacian_options(num_data, Y.shape[1], latent_dim, num_neighbours, dims)
    if dims is not None:
        Y = Y[:, list(dims)]
    dist = squared_distances(Y, Y)
    dist.fill_diagonal_(float("inf"))
    if num_neighbours == "auto":
        order = dist.argsort(dim=1)[:, : num_data - 1]
        num_neighbours = _auto_neighbours(order)
        neighbours = order[:, :num_neighbours]
        log.info("init_laplacian: %d nearest neighbours connect the graph of %d points",
                 num_neighbours, num_data)
    else:
        neighbours = dist.topk(num_neighbours, dim=1, largest=False).indices
    edges = torch.zeros(num_data, num_data, dtype=torch.bool, device=Y.device)
    edges.scatter_(1, neighbours, True)
    edges |= edges.T.clone()
    t = float(dist[edges].mean()) if heat_kernel_width is None else float(heat_kernel_width)
    if not t > 0:
        raise ValueError(f"heat_kernel_width must be positive, got {t} (duplicate points?)")
    W = torch.where(edges, torch.exp(-dist / t), torch.zeros((), dtype=Y.dtype, device=Y.device))
    inv_sqrt_degree = W.sum(dim=1).rsqrt()
    normalised = torch.eye(num_data, dtype=Y.dtype, device=Y.device) - (
        inv_sqrt_degree[:, None] * W * inv_sqrt_degree[None, :]
    )
    eigenvalues, eigenvectors = torch.linalg.eigh(normalised)
    # The normalised Laplacian's spectrum lies in [0, 2]; a second zero eigenvalue means a
    # second connected component, whose indicator would be returned as a "coordinate".
    if float(eigenvalues[1]) < 1e-9:
        raise ValueError(
            f"the {num_neighbours}-nearest-neighbour graph is disconnected; increase "
            "num_neighbours or use num_neighbours='auto'"
        )
    Z = inv_sqrt_degree[:, None] * eigenvectors[:, 1 : latent_dim + 1]
    Z = Z - Z.mean(dim=0)
    return _fix_signs(Z / Z.std(dim=0))


def init_random(
    Y: Any, latent_dim: int, seed: int | None = None, scale: float = 1.0
) -> torch.Tensor:
    """Independent ``N(0, scale^2)`` latents ``(N, q)`` in ``Y``'s dtype.

    Args:
        Y: data (only its size, dtype and device are used).
        latent_dim: ``q``.
        seed: seed of a private generator; ``None`` draws from torch's global generator
            (deterministic under ``Trainer(seed=...)`` / ``torch.manual_seed``).
        scale: standard deviation.
    """
    Y = _data(Y, latent_dim)
    generator = None
    if seed is not None:
        generator = torch.Generator(device=Y.device).manual_seed(int(seed))
    return scale * torch.randn(
        Y.shape[0], latent_dim, generator=generator, dtype=Y.dtype, device=Y.device
    )


def init_from_array(Y: Any, latent_dim: int, Z: Any) -> torch.Tensor:
    """Given latents ``Z (N, q)``, validated against ``Y (N, D)`` and cast to its dtype."""
    Y = _data(Y, latent_dim)
    return as_matrix(
        Z, "Z", dtype=Y.dtype, device=Y.device, num_rows=Y.shape[0], num_cols=latent_dim
    )


def init_from_model(Y: Any, latent_dim: int, model: GPLVM) -> torch.Tensor:
    """The latents of a fitted model (e.g. the subset GPLVM of the staged recipe).

    ``model`` can come from ``load_latent_space``, so a Hydra config can start from an
    exported latent space.
    """
    return init_from_array(Y, latent_dim, model.Z.detach())


def order_sequences(
    Z: torch.Tensor,
    sequence_lengths: Sequence[int],
    order: Sequence[int],
    axis: int = 0,
) -> torch.Tensor:
    """Re-orient latents so that the sequences' means increase along ``axis`` in ``order``.

    The staged recipe of the paper found the low and very-low punches swapped and biased
    the final fit towards the correct order. This does it in two steps:

    1. of the ``2 q`` signed choices of which latent axis becomes ``axis`` (the others keep
       their order), take the one whose sequence means best agree with ``order`` (rank
       correlation); a rigid flip/swap loses nothing the GPLVM cares about;
    2. if the order is still violated, translate each sequence rigidly along ``axis`` so
       that its mean takes the slot ``order`` asks for (the set of mean positions is kept,
       only their assignment to sequences changes).

    Args:
        Z: ``(N, q)`` latents, sequences stacked.
        sequence_lengths: lengths summing to ``N``.
        order: sequence indices from lowest to highest along ``axis`` (a permutation of
            ``range(len(sequence_lengths))``).
        axis: latent axis to order along.

    Returns:
        ``(N, q)`` re-oriented latents (a new tensor).

    Raises:
        ValueError: if ``order`` is not a permutation of the sequences or ``axis`` is invalid.
    """
    slices = sequence_slices(Z.shape[0], sequence_lengths)
    order = list(order)
    if sorted(order) != list(range(len(slices))):
        raise ValueError(f"order must be a permutation of 0..{len(slices) - 1}, got {order}")
    latent_dim = Z.shape[1]
    if not 0 <= axis < latent_dim:
        raise ValueError(f"axis must be in [0, {latent_dim}), got {axis}")
    # Rank bookkeeping of a few sequences: on the CPU, where the means are brought.
    target_rank = torch.empty(len(order), dtype=Z.dtype, device="cpu")
    target_rank[order] = torch.arange(len(order), dtype=Z.dtype, device="cpu")

    def agreement(candidate: torch.Tensor) -> float:
        means = torch.stack([candidate[s, axis].mean() for s in slices]).cpu()
        rank = means.argsort().argsort().to(Z.dtype)
        return float(((rank - rank.mean()) * (target_rank - target_rank.mean())).sum())

    best, best_score = Z, agreement(Z)
    for source in range(latent_dim):
        columns = list(range(latent_dim))
        columns[axis], columns[source] = columns[source], columns[axis]
        for sign in (1.0, -1.0):
            candidate = Z[:, columns].clone()
            candidate[:, axis] *= sign
            score = agreement(candidate)
            if score > best_score + 1e-12:
                best, best_score = candidate, score
    Z = best.clone()
    means = torch.stack([Z[s, axis].mean() for s in slices])
    slots = means.sort().values
    for slot, sequence in enumerate(order):
        Z[slices[sequence], axis] += slots[slot] - means[sequence]
    return Z
