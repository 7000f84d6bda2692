"""nMSE normaliser and summaries; grid topology figures."""

from __future__ import annotations

import math

import pytest
import torch

from motionlatent.evaluation import nmse, nmse_normaliser, summarise


def test_nmse_matches_direct_formula():
    gen = torch.Generator().manual_seed(0)
    data = torch.randn(4, 20, 3, generator=gen, dtype=torch.float64) * torch.tensor([1., 2., 3.])
    pred = data + 0.1 * torch.randn(data.shape, generator=gen, dtype=torch.float64)
    norm = nmse_normaliser(data)
    flat = data.reshape(-1, 3)
    expected_var = ((flat - flat.mean(0)) ** 2).mean(0)
    torch.testing.assert_close(norm, expected_var)
    expected = torch.stack([
        sum(((pred[m, :, d] - data[m, :, d]) ** 2).mean() / expected_var[d] for d in range(3)) / 3
        for m in range(4)
    ])
    torch.testing.assert_close(nmse(pred, data, norm), expected)


def test_constant_dimension_uses_mean_variance():
    data = torch.zeros(2, 10, 3, dtype=torch.float64)
    data[..., 0] = torch.linspace(0, 1, 10)
    data[..., 1] = 2 * torch.linspace(0, 1, 10)
    norm = nmse_normaliser(data)
    assert norm[2] == pytest.approx(float(norm[:2].mean()))
    with pytest.raises(ValueError, match="zero variance"):
        nmse_normaliser(torch.ones(5, 3))


def test_summarise_scales_to_milli_units():
    s = summarise(torch.tensor([1e-3, 3e-3]))
    assert s["mean"] == pytest.approx(2.0) and s["std"] == pytest.approx(1.0)
    assert summarise(None) == {"mean": None, "std": None}
    assert math.isclose(summarise(torch.tensor([5e-3]))["std"], 0.0)
