"""Latent initialisations and the re-ordering of sequences."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch

from helpers.stats import spearman
from motionlatent.gplvm import (
    GPLVM,
    init_from_array,
    init_from_model,
    init_laplacian,
    init_pca,
    init_random,
    order_sequences,
)



def noisy_curve(num_points: int = 200, seed: int = 0) -> tuple[np.ndarray, torch.Tensor]:
    """A shuffled, noisy 1-D curve (a wavy helix) in 5-D and its true parameter."""
    g = torch.Generator().manual_seed(seed)
    t = torch.rand(num_points, generator=g, dtype=torch.float64)
    angle = 2.5 * math.pi * t
    Y = torch.stack(
        [
            torch.cos(angle),
            torch.sin(angle),
            2 * t,
            0.3 * torch.sin(3 * angle),
            0.2 * torch.cos(2 * angle),
        ],
        1,
    )
    return t.numpy(), Y + 0.01 * torch.randn(Y.shape, generator=g, dtype=torch.float64)


def test_init_pca_is_the_principal_subspace_scaled() -> None:
    g = torch.Generator().manual_seed(0)
    Y = torch.randn(50, 4, generator=g, dtype=torch.float64) @ torch.diag(
        torch.tensor([3.0, 2.0, 0.5, 0.1], dtype=torch.float64)
    )
    Z = init_pca(Y, 2)
    centred = (Y - Y.mean(0)).numpy()
    _, vectors = np.linalg.eigh(centred.T @ centred)
    scores = centred @ vectors[:, ::-1][:, :2]
    for k in range(2):
        assert abs(np.corrcoef(Z[:, k].numpy(), scores[:, k])[0, 1]) == pytest.approx(1, abs=1e-10)
    assert float(Z[:, 0].std()) == pytest.approx(1.0)
    # Aspect ratio kept: the second axis has the second component's relative spread.
    ratio = scores[:, 1].std() / scores[:, 0].std()
    assert float(Z[:, 1].std()) == pytest.approx(ratio, rel=1e-10)


def test_laplacian_eigenmap_recovers_the_order_of_a_noisy_curve() -> None:
    t, Y = noisy_curve()
    Z = init_laplacian(Y, 1, num_neighbours=10)
    assert abs(spearman(Z[:, 0].numpy(), t)) > 0.99


def test_laplacian_eigenmap_on_a_subset_of_dimensions() -> None:
    t, Y = noisy_curve()
    # Columns 3.. are large noise: the eigenmap on all columns loses the order, on the
    # curve's columns it keeps it.
    noise = torch.randn(len(t), 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    data = torch.cat([Y[:, :3], 3 * noise], dim=1)
    on_subset = init_laplacian(data, 1, num_neighbours=10, dims=[0, 1, 2])
    on_all = init_laplacian(data, 1, num_neighbours=10)
    assert abs(spearman(on_subset[:, 0].numpy(), t)) > 0.99
    assert abs(spearman(on_all[:, 0].numpy(), t)) < 0.9


def test_laplacian_eigenvectors_solve_the_generalised_problem() -> None:
    _, Y = noisy_curve(80)
    Z = init_laplacian(Y, 2, num_neighbours=8).numpy()
    # Rebuild the graph independently and check L f = lambda D f for each (re-centred) column.
    X = Y.numpy()
    d = ((X[:, None] - X[None]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    knn = np.argsort(d, axis=1)[:, :8]
    A = np.zeros_like(d, dtype=bool)
    A[np.arange(80)[:, None], knn] = True
    A |= A.T
    t = d[A].mean()
    W = np.where(A, np.exp(-d / t), 0.0)
    D = np.diag(W.sum(1))
    L = D - W
    for k in range(2):
        f = Z[:, k] - (Z[:, k] @ D.sum(1)) / D.sum()  # D-orthogonal to the constant vector
        lam = (f @ L @ f) / (f @ D @ f)
        residual = np.linalg.norm(L @ f - lam * D @ f) / np.linalg.norm(D @ f)
        assert residual < 1e-8
        assert lam > 1e-6  # not the trivial constant solution


def test_laplacian_eigenmap_rejects_a_disconnected_graph() -> None:
    cluster = torch.randn(10, 2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    Y = torch.cat([cluster, cluster + 100.0])
    with pytest.raises(ValueError, match="disconnected"):
        init_laplacian(Y, 1, num_neighbours=3)
    with pytest.raises(ValueError, match="num_neighbours"):
        init_laplacian(Y, 1, num_neighbours=20)
    with pytest.raises(ValueError, match="dims"):
        init_laplacian(Y, 1, dims=[5])


def test_init_random_is_seeded_and_typed() -> None:
    Y = torch.zeros(20, 3, dtype=torch.float32)
    a, b = init_random(Y, 2, seed=3), init_random(Y, 2, seed=3)
    assert a.shape == (20, 2) and a.dtype == torch.float32
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, init_random(Y, 2, seed=4))
    assert float(init_random(torch.zeros(4000, 1), 1, seed=0, scale=0.1).std()) == pytest.approx(
        0.1, rel=0.05
    )


def test_init_from_array_and_model() -> None:
    Y = torch.randn(15, 3, dtype=torch.float64)
    Z = torch.randn(15, 2, dtype=torch.float64)
    torch.testing.assert_close(init_from_array(Y, 2, Z.numpy()), Z)
    model = GPLVM(Y, 2, Z_init=functools.partial(init_from_array, Z=Z))
    torch.testing.assert_close(init_from_model(Y, 2, model), Z)
    with pytest.raises(ValueError, match=r"Z must have shape \(15, 2\)"):
        init_from_array(Y, 2, Z[:10])
    with pytest.raises(ValueError, match="exceeds D = 3"):
        init_pca(Y, 4)
    with pytest.raises(ValueError, match="N = 15 <= latent_dim = 15"):
        init_random(Y, 15)


def three_sequences(means_axis0: list[float]) -> torch.Tensor:
    """Three 4-point sequences whose axis-0 means are ``means_axis0``.

    Their axis-1 means (0, 0.2, 0.1) put them in the order 0 < 2 < 1, so no swap of axes
    orders them 0 < 1 < 2 either.
    """
    offsets = torch.tensor([-0.3, -0.1, 0.1, 0.3], dtype=torch.float64)
    parts = [
        torch.stack([m + offsets, torch.full((4,), h) + offsets / 10], 1)
        for m, h in zip(means_axis0, (0.0, 0.2, 0.1), strict=True)
    ]
    return torch.cat(parts)


def sequence_means(Z: torch.Tensor, axis: int = 0) -> list[float]:
    return Z[:, axis].reshape(3, 4).mean(1).tolist()


def test_order_sequences_uses_a_flip_when_one_suffices() -> None:
    Z = three_sequences([3.0, 2.0, 1.0])
    out = order_sequences(Z, [4, 4, 4], order=[0, 1, 2])
    # Reversed order: flipping axis 0 is a rigid change that orders them; nothing moves.
    torch.testing.assert_close(out[:, 0], -Z[:, 0])
    torch.testing.assert_close(out[:, 1], Z[:, 1])


def test_order_sequences_shifts_sequences_into_the_requested_slots() -> None:
    Z = three_sequences([1.0, 3.0, 2.0])  # wants 0 < 2 < 1 -> ask for 0 < 1 < 2
    out = order_sequences(Z, [4, 4, 4], order=[0, 1, 2])
    means = sequence_means(out)
    assert means[0] < means[1] < means[2]
    assert sorted(means) == pytest.approx([1.0, 2.0, 3.0])  # the same slots, reassigned
    # Each sequence moves rigidly: its shape is unchanged.
    torch.testing.assert_close(out.reshape(3, 4, 2).diff(dim=1), Z.reshape(3, 4, 2).diff(dim=1))


def test_order_sequences_can_take_another_axis() -> None:
    Z = three_sequences([1.0, 2.0, 3.0]).flip(-1)  # the order 0 < 1 < 2 lives on axis 1
    out = order_sequences(Z, [4, 4, 4], order=[2, 1, 0], axis=0)
    # Swapping the axes and flipping the new axis 0 orders them: a rigid change only.
    torch.testing.assert_close(out, torch.stack([-Z[:, 1], Z[:, 0]], 1))
    with pytest.raises(ValueError, match="permutation"):
        order_sequences(Z, [4, 4, 4], order=[0, 0, 1])
    with pytest.raises(ValueError, match="axis"):
        order_sequences(Z, [4, 4, 4], order=[0, 1, 2], axis=2)


def test_laplacian_eigenmap_chooses_the_smallest_connecting_neighbourhood(caplog) -> None:
    """Three densely sampled parallel lines (the shape of the parallel reaches): a point's
    nearest points lie on its own line up to k ~ 47 at the ends, so a fixed k = 10 or 30 leaves
    three components; "auto" finds the smallest k whose graph is connected."""
    import logging

    t = torch.linspace(0, 1, 60, dtype=torch.float64)
    Y = torch.cat([torch.stack([t, torch.full_like(t, 0.8 * m)], dim=1) for m in range(3)])
    for k in (10, 30):
        with pytest.raises(ValueError, match="disconnected"):
            init_laplacian(Y, 2, num_neighbours=k)
    with caplog.at_level(logging.INFO, logger="motionlatent.gplvm.init"):
        Z = init_laplacian(Y, 2)
    chosen = int(caplog.records[-1].getMessage().split()[1])
    with pytest.raises(ValueError, match="disconnected"):
        init_laplacian(Y, 2, num_neighbours=chosen - 1)
    torch.testing.assert_close(init_laplacian(Y, 2, num_neighbours=chosen), Z)
    # Lines 0.8 apart, steps 1/59: an end point reaches across after ~47 points of its own.
    assert 30 < chosen < 100
    # A connected 10-NN graph keeps k = 10 (the previous default).
    circle = torch.linspace(0, 6.0, 50, dtype=torch.float64)
    ring = torch.stack([circle.cos(), circle.sin()], dim=1)
    torch.testing.assert_close(init_laplacian(ring, 1), init_laplacian(ring, 1, num_neighbours=10))
