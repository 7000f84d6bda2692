"""Topology of latent sequences: is each movement one continuous curve in time order, and are
the movements ordered (e.g. punches by hand height)?

The paper's plain GPLVM "breaks up" a punch: consecutive frames land far apart in latent
space although the body barely moved between them. The measures below detect that and are
invariant to rotating, translating and scaling the latent space:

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
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["sequence_topology", "spearman"]


def spearman(a: torch.Tensor, b: torch.Tensor) -> float:
    """Spearman rank correlation of two ``(M,)`` vectors without ties (``M >= 2``)."""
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
