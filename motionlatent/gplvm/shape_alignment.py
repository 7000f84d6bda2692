"""Shape alignment: latent trajectories of one class of movements made to share one shape.

The paper's future work: movements of one class should share their shape in latent space,
so that changing a control policy's start and goal turns one of them into another. Here a
sequence's *shape* is its latent trajectory resampled at common normalised times
``u = t / (T_m - 1)`` in ``[0, 1]``, its mean removed (a translation does not change a
shape). :class:`ShapeAlignmentPrior` penalises the differences between the sequences'
shapes; with the unscaled discrete DMP (``s = 1``) a sequence that is a translated copy of
the representative's is reproduced exactly by moving the policy's start and goal, because
its transformation system depends on ``g - z`` only.

Notation: ``M`` sequences of ``T_m`` points stacked in ``Z (N, q)``; ``K`` resampling
points; ``S (M, K, q)`` the resampled sequences; ``C = S - mean_k S`` their shapes;
``R = C - mean_m C`` the deviations from the mean shape.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from motionlatent.gplvm.priors import LatentPrior, sequence_slices

__all__ = ["ShapeAlignmentPrior", "align_shapes", "resample_sequence", "shape_deviation"]


def resample_sequence(Z: torch.Tensor, num_samples: int) -> torch.Tensor:
    """A sequence ``Z (..., T, q)`` at ``num_samples`` evenly spaced normalised times.

    Linear interpolation between neighbouring samples (differentiable), so the first and
    last samples are kept exactly.

    Returns:
        ``(..., num_samples, q)`` in ``Z``'s dtype and device.

    Raises:
        ValueError: if ``T < 2`` or ``num_samples < 2``.
    """
    num_points = Z.shape[-2]
    if num_points < 2 or num_samples < 2:
        raise ValueError(
            f"resampling needs >= 2 points and >= 2 samples, got T = {num_points} and "
            f"num_samples = {num_samples}"
        )
    position = torch.linspace(0, num_points - 1, num_samples, dtype=Z.dtype, device=Z.device)
    lower = position.floor().long().clamp(max=num_points - 2)
    weight = (position - lower)[:, None]
    return torch.lerp(Z[..., lower, :], Z[..., lower + 1, :], weight)


def _shapes(
    Z: torch.Tensor, sequence_lengths: Sequence[int] | None, num_samples: int | None
) -> torch.Tensor:
    slices = sequence_slices(Z.shape[0], sequence_lengths)
    if len(slices) < 2:
        raise ValueError(
            f"shape alignment needs >= 2 sequences, got sequence_lengths = {sequence_lengths}"
        )
    num = max(s.stop - s.start for s in slices) if num_samples is None else num_samples
    S = torch.stack([resample_sequence(Z[s], num) for s in slices])
    return S - S.mean(dim=1, keepdim=True)


def shape_deviation(
    Z: torch.Tensor, sequence_lengths: Sequence[int] | None, num_samples: int | None = None
) -> torch.Tensor:
    """How far the sequences in ``Z (N, q)`` are from sharing one shape, in ``[0, 1]``.

    ``mean ||R||^2 / mean ||C||^2``: the squared deviations from the mean shape relative to
    the shapes' own size, so it is invariant to a common scaling, rotation or translation of
    the latent space and to moving sequences apart. 0 means every sequence is a translated
    copy of the others (in normalised time).

    Args:
        Z: stacked latent sequences.
        sequence_lengths: their lengths (``>= 2`` sequences of ``>= 2`` points).
        num_samples: resampling points ``K``; ``None`` takes the longest sequence's length.

    Returns:
        A scalar tensor (differentiable in ``Z``).
    """
    C = _shapes(Z, sequence_lengths, num_samples)
    R = C - C.mean(dim=0, keepdim=True)
    return R.pow(2).sum(dim=-1).mean() / C.pow(2).sum(dim=-1).mean()


class ShapeAlignmentPrior(LatentPrior):
    r"""Latent prior that makes stacked sequences share one shape (up to translation).

    ``nll = weight / 2 * N * shape_deviation(Z)``: a Gaussian penalty on the deviations from
    the mean shape, measured relative to the shapes' size (:func:`shape_deviation`). The
    relative measure matters: the GPLVM likelihood is unchanged when ``Z`` and the
    length-scale are scaled together, so an absolute penalty would only shrink the latent
    space. Scaled by ``N`` like the data term; ``weight = 1e5`` keeps the deviation around
    1e-4 on the CMU punches (74-D) at no cost in reconstruction.

    Needs the GPLVM's ``sequence_lengths`` (two or more sequences); no hyperparameters are
    learnt.

    Args:
        weight: strength of the penalty (> 0).
        num_samples: resampling points ``K``; ``None`` takes the longest sequence's length.
    """

    def __init__(self, weight: float = 1e5, num_samples: int | None = None) -> None:
        if not (isinstance(weight, (int, float)) and weight > 0):
            raise ValueError(f"weight must be a positive number, got {weight!r}")
        if num_samples is not None and (
            isinstance(num_samples, bool) or not isinstance(num_samples, int) or num_samples < 2
        ):
            raise ValueError(f"num_samples must be an int >= 2 or None, got {num_samples!r}")
        super().__init__(weight=float(weight), num_samples=num_samples)
        self.weight = float(weight)
        self.num_samples = num_samples

    def nll(self, Z: torch.Tensor, sequence_lengths: Sequence[int] | None = None) -> torch.Tensor:
        """Penalty on ``Z (N, q)`` (scalar, nats)."""
        deviation = shape_deviation(Z, sequence_lengths, self.num_samples)
        return 0.5 * self.weight * Z.shape[0] * deviation


def align_shapes(
    Z: torch.Tensor,
    sequence_lengths: Sequence[int],
    *,
    reference: int | None = None,
    separation: float = 0.5,
    num_samples: int | None = None,
) -> torch.Tensor:
    """Latents in which every sequence is one shape placed at that sequence's mean.

    An initialisation for :class:`ShapeAlignmentPrior`: the shape is the mean shape of
    ``Z``'s sequences (or ``reference``'s), scaled down where needed so that its largest
    radius is at most ``separation`` times half the smallest distance between two sequence
    means (copies cannot touch for ``separation < 1``), and sampled at each sequence's own
    normalised times. Each copy is centred on its sequence's mean, so the arrangement of the
    sequences (e.g. ordered by height) is kept exactly.

    Args:
        Z: ``(N, q)`` stacked latent sequences (e.g. of the staged fit).
        sequence_lengths: their lengths (``>= 2`` sequences of ``>= 2`` points).
        reference: take this sequence's shape instead of the mean shape.
        separation: see above, in ``(0, 1]``.
        num_samples: resampling points of the shape; ``None``: the longest sequence's length.

    Returns:
        ``(N, q)`` new latents.

    Raises:
        ValueError: on a bad ``reference`` or ``separation``, or coinciding sequence means.
    """
    if not 0 < separation <= 1:
        raise ValueError(f"separation must be in (0, 1], got {separation!r}")
    slices = sequence_slices(Z.shape[0], sequence_lengths)
    if reference is not None and not 0 <= reference < len(slices):
        raise ValueError(f"reference must be in [0, {len(slices)}), got {reference!r}")
    Z = Z.detach()
    C = _shapes(Z, sequence_lengths, num_samples)
    shape = C.mean(dim=0) if reference is None else C[reference]
    means = torch.stack([Z[s].mean(dim=0) for s in slices])
    distance = torch.cdist(means, means)
    distance.fill_diagonal_(float("inf"))
    closest = distance.min()
    if not closest > 0:
        raise ValueError("two sequences have the same latent mean: cannot place their copies")
    radius = shape.norm(dim=-1).max()
    shape = shape * torch.clamp(separation * closest / (2 * radius), max=1.0)
    copies = [resample_sequence(shape, s.stop - s.start) for s in slices]
    return torch.cat([c - c.mean(dim=0) + mean for c, mean in zip(copies, means)]).contiguous()
