"""Priors on the latent points, composable with any GPLVM.

A prior is an ``nn.Module`` with ``nll(Z, sequence_lengths)``: the negative log density of
the latents ``Z (N, q)`` (nats), which the GPLVM adds to its data term. Priors with
hyperparameters (the GPDM) hold them as ``raw_*`` parameters, learnt with the latents.
Several priors can be passed as a list; their terms add up.

Each prior records its constructor arguments in ``config`` (with ``_target_``), so a
latent-space export can rebuild it (``motionlatent.export``) and Hydra can build it from
``conf/`` (``_target_: motionlatent.gplvm.GaussianPrior``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from motionlatent._checks import check_positive
from motionlatent.gplvm.constraints import positive_parameter, softplus
from motionlatent.gplvm.kernels import rbf_kernel
from motionlatent.gplvm.likelihood import gaussian_nll
from motionlatent.gplvm.settings import RecordsSettings

__all__ = ["DynamicsPrior", "GaussianPrior", "LatentPrior", "sequence_slices"]


def sequence_slices(num_data: int, sequence_lengths: Sequence[int] | None) -> list[slice]:
    """Row slices of each sequence in ``Z (N, q)``; the whole data is one sequence if ``None``.

    Raises:
        ValueError: if the lengths are not positive ints summing to ``num_data``.
    """
    if sequence_lengths is None:
        return [slice(0, num_data)]
    lengths = list(sequence_lengths)
    if any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in lengths):
        raise ValueError(f"sequence_lengths must be positive ints, got {lengths}")
    if sum(lengths) != num_data:
        raise ValueError(
            f"sequence_lengths must sum to the number of data points N = {num_data}, "
            f"got sum({lengths}) = {sum(lengths)}"
        )
    starts = [0, *torch.tensor(lengths).cumsum(0).tolist()]
    return [slice(a, b) for a, b in zip(starts[:-1], starts[1:], strict=True)]


class LatentPrior(nn.Module, RecordsSettings):
    """Base of the latent priors: ``nll(Z, sequence_lengths) -> ()``.

    Subclasses call ``super().__init__(**their_arguments)`` so that ``config`` can rebuild them
    (:class:`~motionlatent.gplvm.settings.RecordsSettings`).
    """

    def __init__(self, **arguments: Any) -> None:
        super().__init__()
        self.record_settings(**arguments)

    def nll(self, Z: torch.Tensor, sequence_lengths: Sequence[int] | None = None) -> torch.Tensor:
        """Negative log prior density of ``Z (N, q)`` (scalar, nats)."""
        raise NotImplementedError


class GaussianPrior(LatentPrior):
    r"""Isotropic Gaussian prior ``z_n ~ N(0, variance * I)`` on every latent point.

    ``nll = 1/(2 variance) * sum ||z_n||^2 + N q / 2 * log(2 pi variance)``. It fixes the
    scale and the centre of the latent space, which the GPLVM likelihood leaves free (a
    rescaled ``Z`` with a rescaled length-scale fits equally well).

    Args:
        variance: prior variance per latent coordinate (> 0).
    """

    def __init__(self, variance: float = 1.0) -> None:
        super().__init__(variance=check_positive(variance, "variance"))
        self.variance = float(variance)

    def nll(self, Z: torch.Tensor, sequence_lengths: Sequence[int] | None = None) -> torch.Tensor:
        """Negative log density of ``Z (N, q)``; ``sequence_lengths`` is ignored."""
        return 0.5 * Z.pow(2).sum() / self.variance + 0.5 * Z.numel() * math.log(
            2 * math.pi * self.variance
        )


class DynamicsPrior(LatentPrior):
    r"""Gaussian-process dynamics prior of the GPDM: ``z_{t+1} = f(z_t) + noise``, ``f ~ GP``.

    Within each sequence, the outputs ``Z_out = [z_2, ..., z_T]`` are ``q`` independent GPs of
    the inputs ``Z_in = [z_1, ..., z_{T-1}]``, with the RBF + linear kernel of Wang et al.

        k_dyn(z, z') = a1 * exp(-||z - z'||^2 / (2 * a2^2)) + a3 * z^T z' + delta * a4

    All sequences share one GP: their transitions are stacked, and no transition crosses a
    sequence boundary. The first point of each sequence gets ``N(0, start_variance * I)``:

        nll = weight * ( q/2 log|K_dyn| + 1/2 tr(K_dyn^-1 Z_out Z_out^T) + const )
              + sum_starts ||z_1||^2 / (2 start_variance) + const

    ``weight = 1`` is the GPDM; the balanced GPDM of Urtasun et al. (2006) uses ``D / q`` so
    that the dynamics are not swamped by the ``D``-dimensional data term. The hyperparameters
    ``a1..a4`` are learnt with the latents (stored as ``raw_*``, softplus-positive).

    Without ``sequence_lengths`` the GPLVM's data is treated as one sequence.

    Args:
        signal_variance: initial ``a1``.
        lengthscale: initial ``a2``, in latent units.
        linear_variance: initial ``a3``.
        noise_variance: initial ``a4``, the transition noise.
        weight: factor on the dynamics term (> 0).
        start_variance: prior variance of each sequence's first point.

    References:
        Wang, J. M., Fleet, D. J., Hertzmann, A. (2008). Gaussian process dynamical models for
        human motion. IEEE TPAMI 30(2), 283-298. doi:10.1109/TPAMI.2007.1167
    """

    def __init__(
        self,
        signal_variance: float = 1.0,
        lengthscale: float = 1.0,
        linear_variance: float = 0.1,
        noise_variance: float = 0.01,
        weight: float = 1.0,
        start_variance: float = 1.0,
    ) -> None:
        values = {
            "signal_variance": check_positive(signal_variance, "signal_variance"),
            "lengthscale": check_positive(lengthscale, "lengthscale"),
            "linear_variance": check_positive(linear_variance, "linear_variance"),
            "noise_variance": check_positive(noise_variance, "noise_variance"),
        }
        super().__init__(
            **values,
            weight=check_positive(weight, "weight"),
            start_variance=check_positive(start_variance, "start_variance"),
        )
        self.weight = float(weight)
        self.start_variance = float(start_variance)
        for name, value in values.items():
            self.register_parameter(f"raw_{name}", positive_parameter(value))

    @property
    def signal_variance(self) -> torch.Tensor:
        """``a1``, the RBF part's variance."""
        return softplus(self.raw_signal_variance)

    @property
    def lengthscale(self) -> torch.Tensor:
        """``a2``, the RBF part's length-scale."""
        return softplus(self.raw_lengthscale)

    @property
    def linear_variance(self) -> torch.Tensor:
        """``a3``, the linear part's variance."""
        return softplus(self.raw_linear_variance)

    @property
    def noise_variance(self) -> torch.Tensor:
        """``a4``, the transition noise variance."""
        return softplus(self.raw_noise_variance)

    def transitions(
        self, Z: torch.Tensor, sequence_lengths: Sequence[int] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Stacked transitions ``(Z_in, Z_out)``, each ``(N - S, q)`` for ``S`` sequences.

        Raises:
            ValueError: if a sequence has fewer than 2 points (no transition to model).
        """
        slices = sequence_slices(Z.shape[0], sequence_lengths)
        if any(s.stop - s.start < 2 for s in slices):
            raise ValueError(
                f"the dynamics prior needs sequences of >= 2 points, got lengths "
                f"{[s.stop - s.start for s in slices]}"
            )
        index = torch.cat([torch.arange(s.start, s.stop - 1) for s in slices]).to(Z.device)
        return Z[index], Z[index + 1]

    def kernel(self, Z1: torch.Tensor, Z2: torch.Tensor) -> torch.Tensor:
        """``(M, P)`` RBF + linear part of ``k_dyn`` (without the noise)."""
        return rbf_kernel(Z1, Z2, self.signal_variance, self.lengthscale) + (
            self.linear_variance * (Z1 @ Z2.T)
        )

    def nll(self, Z: torch.Tensor, sequence_lengths: Sequence[int] | None = None) -> torch.Tensor:
        """Negative log GPDM density of ``Z (N, q)``, transitions within each sequence only."""
        Z_in, Z_out = self.transitions(Z, sequence_lengths)
        K = self.kernel(Z_in, Z_in)
        K = K + self.noise_variance * torch.eye(K.shape[0], dtype=K.dtype, device=K.device)
        starts = [s.start for s in sequence_slices(Z.shape[0], sequence_lengths)]
        Z_start = Z[starts]
        start_term = 0.5 * Z_start.pow(2).sum() / self.start_variance + 0.5 * Z_start.numel() * (
            math.log(2 * math.pi * self.start_variance)
        )
        return self.weight * gaussian_nll(K, Z_out) + start_term
