"""Topology of latent spaces: do neighbours stay neighbours, is each movement one curve?

Three families of measures, all invariant to rotating, translating and scaling the latents:

- ``grid_topology``: a latent grid (the paper's Fig. 2): folds, flips and tears of its cells
  and the rank correlation of grid and latent distances.
- ``neighbour_preservation``: per point, the share of its data-space neighbours that stay
  among its latent-space neighbours.
- ``sequence_topology``: latent sequences (punches). The paper's plain GPLVM "breaks up" a
  punch: consecutive frames land far apart in latent space although the body barely moved
  between them. Its measures:

  ================================  ===========================================================
  ``max_stretch``                   max over sequences and frames of the latent step
                                    ``|z_{t+1} - z_t|`` per data step ``|y_{t+1} - y_t|``
                                    (data standardised per dimension), over its median in that
                                    sequence: ~1-3 when the latents move at the data's pace, a
                                    tear gives tens
  ``tears``                         steps ``t -> t+1`` whose next frame is not among the
                                    ``num_neighbours`` nearest latent points of ``z_t`` (all
                                    sequences pooled); 0 for a continuous curve
  ``temporal_neighbours``           fraction of each point's ``num_neighbours`` nearest latent
                                    points that are frames of the same sequence at most
                                    ``num_neighbours`` frames away
  ``order``                         ``|Spearman|`` between the sequences' mean latents projected
                                    on their principal axis and the given ``heights``: 1 when
                                    the sequences lie in the order of their heights (for three:
                                    the middle one between the others)
  ``axis0_order``                   signed Spearman between the means along latent axis 0 and
                                    the heights (the axis ``order_sequences`` orders along)
  ================================  ===========================================================

``spearman`` is the one rank correlation all of them use.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["grid_topology", "neighbour_preservation", "sequence_topology", "spearman"]


def spearman(a: torch.Tensor, b: torch.Tensor) -> float:
    """Spearman rank correlation of two ``(M,)`` vectors (``M >= 2``).

    The Pearson correlation of the ordinal ranks: tied values get distinct consecutive ranks
    (in ``argsort``'s order), which is exact without ties and, with many ties (the distances
    of a grid), a close approximation of the tie-averaged coefficient.

    Raises:
        ValueError: unless ``a`` and ``b`` are ``(M,)`` with ``M >= 2``.
    """
    if a.shape != b.shape or a.ndim != 1 or a.numel() < 2:
        raise ValueError(f"need two (M,) vectors with M >= 2, got {tuple(a.shape)} and "
                         f"{tuple(b.shape)}")
    ranks = [v.argsort().argsort().double() for v in (a, b)]
    ra, rb = (r - r.mean() for r in ranks)
    return float((ra * rb).sum() / (ra.norm() * rb.norm()))


def sequence_topology(
    Z_list: Sequence[torch.Tensor],
    Y_list: Sequence[torch.Tensor],
    heights: Sequence[float] | torch.Tensor,
    num_neighbours: int = 10,
) -> dict[str, float]:
    """Continuity and order of latent sequences (see the module docstring).

    Args:
        Z_list: ``M >= 2`` latent sequences ``(T_m, q)``.
        Y_list: the data they were learnt from, ``(T_m, D)``, any units (standardised here
            per dimension over all sequences; constant dimensions are ignored).
        heights: ``(M,)`` the quantity the sequences should be ordered by, distinct.
        num_neighbours: ``k`` of the neighbourhood measures.

    Returns:
        ``{"max_stretch", "tears", "temporal_neighbours", "order", "axis0_order"}``.

    Raises:
        ValueError: on mismatched lists or lengths, sequences shorter than 2 frames, or a
            ``num_neighbours`` outside ``[1, N)``.
    """
    heights = torch.as_tensor(heights, dtype=torch.float64).reshape(-1)
    if not len(Z_list) == len(Y_list) == heights.numel() >= 2:
        raise ValueError(
            f"need >= 2 sequences and one data sequence and height each, got {len(Z_list)} "
            f"latent, {len(Y_list)} data sequences and {heights.numel()} heights"
        )
    for m, (Z, Y) in enumerate(zip(Z_list, Y_list)):
        if Z.ndim != 2 or Y.ndim != 2 or Z.shape[0] != Y.shape[0] or Z.shape[0] < 2:
            raise ValueError(f"sequence {m}: Z {tuple(Z.shape)} and Y {tuple(Y.shape)} must be "
                             "(T, q) and (T, D) with the same T >= 2")
    Z = torch.cat([z.detach().double() for z in Z_list])
    Y = torch.cat([y.detach().double() for y in Y_list])
    num_data = Z.shape[0]
    if not 1 <= num_neighbours < num_data:
        raise ValueError(f"num_neighbours must be in [1, {num_data}), got {num_neighbours}")
    lengths = [len(z) for z in Z_list]
    sequence = torch.repeat_interleave(torch.arange(len(lengths)), torch.tensor(lengths))
    frame = torch.cat([torch.arange(n) for n in lengths])

    std = Y.std(dim=0)
    moving = std > 1e-12 * std.max()
    Y = (Y[:, moving] - Y[:, moving].mean(dim=0)) / std[moving]
    stretch = []
    for z, y in zip(Z.split(lengths), Y.split(lengths)):
        data_step = (y[1:] - y[:-1]).norm(dim=1)
        ratio = (z[1:] - z[:-1]).norm(dim=1) / data_step.clamp(min=1e-12 * float(data_step.max()))
        stretch.append(float(ratio.max() / ratio.median()))

    distance = torch.cdist(Z, Z)
    distance.fill_diagonal_(float("inf"))
    nearest = distance.topk(num_neighbours, dim=1, largest=False).indices  # (N, k)
    steps = torch.ones(num_data, dtype=torch.bool)
    steps[torch.tensor(lengths).cumsum(0) - 1] = False  # last frames have no next frame
    current = torch.nonzero(steps).squeeze(1)
    tears = int((nearest[current] != (current + 1)[:, None]).all(dim=1).sum())
    same = sequence[nearest] == sequence[:, None]
    close = (frame[nearest] - frame[:, None]).abs() <= num_neighbours
    temporal = float((same & close).double().mean())

    means = torch.stack([z.mean(dim=0) for z in Z.split(lengths)])
    centred = means - means.mean(dim=0)
    axis = torch.linalg.svd(centred, full_matrices=False).Vh[0]
    return {
        "max_stretch": max(stretch),
        "tears": tears,
        "temporal_neighbours": temporal,
        "order": abs(spearman(centred @ axis, heights)),
        "axis0_order": spearman(means[:, 0], heights),
    }


def grid_topology(Z: torch.Tensor, shape: tuple[int, int]) -> dict[str, float]:
    """How well latents ``Z (rows * cols, 2)`` keep a grid's topology.

    Returns:
        ``fold_free``: fraction of grid cells whose latent quadrilateral is simple
        (non-self-intersecting) with the orientation of the majority: 1.0 means no folds
        and no flipped cells, i.e. neighbours stay neighbours in the same arrangement;
        ``distance_rank_correlation``: Spearman correlation between grid distances and
        latent distances over all pairs of points (1.0 for any monotone distortion; smooth
        anisotropic stretching, as in the paper's Fig. 2, keeps it high, tearing lowers it).

    Raises:
        ValueError: if ``Z`` is not ``(rows * cols, 2)``.
    """
    rows, cols = shape
    if Z.shape != (rows * cols, 2):
        raise ValueError(f"Z must have shape ({rows * cols}, 2), got {tuple(Z.shape)}")
    index = torch.arange(rows * cols).reshape(rows, cols)
    corners = torch.stack([Z[index[:-1, :-1]], Z[index[:-1, 1:]], Z[index[1:, 1:]],
                           Z[index[1:, :-1]]], dim=0)  # (4, rows-1, cols-1, 2), cyclic order
    edges = corners.roll(-1, dims=0) - corners
    # Cross products of consecutive edges: all of one sign <=> a convex cell with that
    # orientation; the shoelace area gives the cell's orientation otherwise.
    turns = edges[..., 0] * edges.roll(-1, dims=0)[..., 1] - edges[..., 1] * edges.roll(
        -1, dims=0)[..., 0]
    nxt = corners.roll(-1, dims=0)
    area = 0.5 * (corners[..., 0] * nxt[..., 1] - nxt[..., 0] * corners[..., 1]).sum(dim=0)
    majority = torch.sign(area.sum())
    oriented = (torch.sign(area) == majority) & ((torch.sign(turns) == majority).sum(0) >= 3)
    grid_points = torch.stack(torch.meshgrid(torch.arange(rows), torch.arange(cols),
                                             indexing="ij"), dim=-1).reshape(-1, 2)
    upper = torch.triu_indices(rows * cols, rows * cols, offset=1)
    grid_dist = torch.cdist(grid_points.double(), grid_points.double())[upper[0], upper[1]]
    latent_dist = torch.cdist(Z, Z)[upper[0], upper[1]]
    return {
        "fold_free": float(oriented.double().mean()),
        "distance_rank_correlation": spearman(grid_dist, latent_dist),
    }


def neighbour_preservation(
    Y: torch.Tensor, Z: torch.Tensor, num_data_neighbours: int = 5, num_latent_neighbours: int = 10
) -> torch.Tensor:
    """Fraction of each point's nearest data neighbours kept among its nearest latent ones.

    For every point ``n``: of its ``num_data_neighbours`` nearest neighbours in data space
    ``Y (N, D)``, the fraction that is among its ``num_latent_neighbours`` nearest in latent
    space ``Z (N, q)`` (the point itself excluded).

    Returns:
        ``(N,)`` fractions in ``[0, 1]``.

    Raises:
        ValueError: if ``Y`` and ``Z`` have different ``N`` or the counts are not in ``[1, N)``.
    """
    num_data = Y.shape[0]
    if Z.shape[0] != num_data:
        raise ValueError(f"Y and Z must have the same N, got {Y.shape[0]} and {Z.shape[0]}")
    for name, k in (
        ("num_data_neighbours", num_data_neighbours),
        ("num_latent_neighbours", num_latent_neighbours),
    ):
        if not 1 <= k < num_data:
            raise ValueError(f"{name} must be in [1, {num_data}), got {k}")

    def nearest(X: torch.Tensor, k: int) -> torch.Tensor:
        dist = torch.cdist(X, X)
        dist.fill_diagonal_(float("inf"))
        return dist.topk(k, dim=1, largest=False).indices

    in_latent = torch.zeros(num_data, num_data, dtype=torch.bool, device=Z.device)
    in_latent.scatter_(1, nearest(Z, num_latent_neighbours), True)
    data_neighbours = nearest(Y, num_data_neighbours).to(Z.device)
    return in_latent.gather(1, data_neighbours).to(Z.dtype).mean(dim=1)
