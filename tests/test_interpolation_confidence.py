"""The pipeline's check that the new movement lies where the latent space reaches.

A GP decoder returns its prior mean (the data mean) where no training latent is near, so a
new movement interpolated between two neighbours that the latent space does not connect
decodes to (nearly) a constant pose; ``run_latent_pipeline`` reports the mean mapping
confidence along the interpolated latents and warns below ``LOW_CONFIDENCE``.
"""

from __future__ import annotations

import math
import warnings

import pytest
import torch

from motionlatent.dmp import DiscreteDMP
from motionlatent.gplvm import GPLVM
from motionlatent.pipeline import LOW_CONFIDENCE, run_latent_pipeline


def _space(offsets, lengthscale, num_steps=30):
    """Movements whose latents (``Z_init``, unfitted) are one curved path translated by
    ``offsets``; data ``(z1, z2, z1 z2)``."""
    s = torch.linspace(0.0, 1.0, num_steps, dtype=torch.float64)
    base = torch.stack([s, 0.3 * torch.sin(math.pi * s) + 0.2 * s], dim=-1)
    Z = [base + torch.tensor(o, dtype=torch.float64) for o in offsets]
    q = [torch.cat([z, z[:, :1] * z[:, 1:]], dim=-1) for z in Z]
    model = GPLVM(torch.cat(q), 2, Z_init=torch.cat(Z), sequence_lengths=[num_steps] * len(Z),
                  signal_variance=1.0, lengthscale=lengthscale, noise_variance=1e-4)
    return q, model


def _confidence(model: GPLVM, Z_new: torch.Tensor) -> torch.Tensor:
    """1 - (b1 - k*^T (K + b3 I)^-1 k*) / b1 from the RBF formula, written out here."""
    Z = model.Z.detach()
    b1, b2, b3 = (float(v.detach()) for v in (model.signal_variance, model.lengthscale,
                                      model.noise_variance))

    def k(A, B):
        return b1 * torch.exp(-torch.cdist(A, B) ** 2 / (2 * b2**2))

    K = k(Z, Z) + b3 * torch.eye(len(Z), dtype=Z.dtype)
    ks = k(Z, Z_new)
    variance = b1 - (ks * torch.linalg.solve(K, ks)).sum(0)
    return 1 - variance / b1


def _run(q, model, neighbours):
    return run_latent_pipeline(q, q, dt=0.02, to_task=lambda v: v, model=model,
                               policy=DiscreteDMP(scale_forcing="similarity"), representative=0,
                               held_out=None, neighbours=neighbours, name="stub")


def test_unconnected_neighbours_warn_and_decode_to_the_data_mean():
    # Two paths 4 apart, length-scale 0.1: the blend runs midway, 20 length-scales from both.
    q, model = _space([(0.0, 0.0), (0.0, 4.0)], lengthscale=0.1)
    with pytest.warns(UserWarning, match=r"stub: .*mean mapping confidence .* < 0\.5"):
        result = _run(q, model, (0, 1))
    expected = float(_confidence(model, result.Z_interpolated).mean())
    assert result.interpolated_confidence == pytest.approx(expected, abs=1e-9)
    assert result.interpolated_confidence < 1e-6
    assert result.metrics()["interpolated_confidence"] == result.interpolated_confidence
    # The claim of the warning: the decoded movement is the data mean, a constant pose.
    data = torch.cat(q)
    spread = data.std(0).max()
    assert float((result.q_interpolated - data.mean(0)).abs().max()) < 1e-6 * float(spread)


def test_connected_neighbours_do_not_warn():
    q, model = _space([(0.0, 0.0), (0.0, 0.4), (0.1, 0.9), (0.2, 1.6)], lengthscale=0.5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = _run(q, model, (1, 3))
    assert not [w for w in caught if "mapping confidence" in str(w.message)]
    expected = float(_confidence(model, result.Z_interpolated).mean())
    assert result.interpolated_confidence == pytest.approx(expected, abs=1e-9)
    assert result.interpolated_confidence > max(LOW_CONFIDENCE, 0.9)
