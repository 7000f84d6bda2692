"""The PCA baseline and the error / topology measures."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motionlatent.gplvm import PCA, neighbour_preservation, nmse, nmse_normaliser


def test_pca_reconstruction_error_is_the_discarded_variance() -> None:
    g = torch.Generator().manual_seed(0)
    Y = (
        torch.randn(200, 4, generator=g, dtype=torch.float64)
        @ torch.diag(torch.tensor([2.0, 1.0, 0.5, 0.2], dtype=torch.float64))
        + 3.0
    )
    pca = PCA(2).fit(Y)
    centred = (Y - Y.mean(0)).numpy()
    eigenvalues = np.linalg.eigvalsh(centred.T @ centred / len(Y))[::-1]
    residual = ((pca.reconstruct() - Y) ** 2).sum(1).mean().item()
    assert residual == pytest.approx(eigenvalues[2:].sum(), rel=1e-10)
    torch.testing.assert_close(PCA(4).fit(Y).reconstruct(), Y)
    # predict(project(y)) is the orthogonal projection onto the principal plane.
    Y_new = torch.randn(5, 4, generator=g, dtype=torch.float64)
    once = pca.predict(pca.project(Y_new))
    torch.testing.assert_close(pca.predict(pca.project(once)), once)
    torch.testing.assert_close(pca.project(Y), pca.Z)


def test_pca_validation() -> None:
    with pytest.raises(RuntimeError, match="not fitted"):
        PCA(2).reconstruct()
    with pytest.raises(ValueError, match="exceeds the data dimension"):
        PCA(3).fit(torch.randn(10, 2))
    with pytest.raises(ValueError, match="NaN"):
        PCA(1).fit(torch.tensor([[0.0, 1.0], [float("nan"), 1.0], [2.0, 0.0]]))
    pca = PCA(1).fit(torch.randn(10, 2))
    with pytest.raises(ValueError, match=r"\(\.\.\., 1\)"):
        pca.predict(torch.zeros(3, 2))
    with pytest.raises(ValueError, match=r"Y_new must have shape \(N, 2\)"):
        pca.project(torch.zeros(3, 3))


def test_nmse_by_hand() -> None:
    target = torch.tensor([[0.0, 1.0], [2.0, 1.0], [4.0, 1.0]])
    pred = target + torch.tensor([[1.0, 0.0], [0.0, 0.0], [-1.0, 3.0]])
    # dim 0: MSE 2/3, var 8/3 -> 1/4; dim 1 is constant: normalised by the mean variance of
    # the others (8/3) -> MSE 3 / (8/3) = 9/8; average (1/4 + 9/8) / 2.
    assert nmse(pred, target).item() == pytest.approx((0.25 + 9 / 8) / 2)
    torch.testing.assert_close(nmse_normaliser(target), torch.tensor([8 / 3, 8 / 3]))
    # Per-movement: leading dims are kept, the normaliser given explicitly.
    batch = nmse(pred.expand(4, 3, 2), target.expand(4, 3, 2), torch.tensor([1.0, 2.0]))
    assert batch.shape == (4,)
    assert batch[0].item() == pytest.approx(((2 / 3) / 1.0 + 3.0 / 2.0) / 2)
    with pytest.raises(ValueError, match="shape"):
        nmse(pred, target[:2])
    with pytest.raises(ValueError, match="zero variance"):
        nmse_normaliser(torch.ones(3, 2))


def test_neighbour_preservation() -> None:
    Y = torch.arange(10, dtype=torch.float64)[:, None]
    assert bool((neighbour_preservation(Y, 2 * Y, 2, 2) == 1).all())
    permuted = Y[torch.randperm(10, generator=torch.Generator().manual_seed(0))]
    assert float(neighbour_preservation(Y, permuted, 2, 2).mean()) < 0.6
    with pytest.raises(ValueError, match="same N"):
        neighbour_preservation(Y, Y[:5])
