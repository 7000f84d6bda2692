"""``motionlatent.threads``: one thread count for torch and the BLAS under scipy's LAPACK."""

from __future__ import annotations

import pytest
import torch
from threadpoolctl import threadpool_info

from motionlatent.threads import num_threads, set_num_threads


def _blas_threads() -> set[int]:
    return {pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"}


def test_num_threads_sets_and_restores_torch_and_blas() -> None:
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, as the GPLVM does)

    before_torch, before_blas = torch.get_num_threads(), _blas_threads()
    with num_threads(2):
        assert torch.get_num_threads() == 2
        assert _blas_threads() == {2}
        with num_threads(1):
            assert torch.get_num_threads() == 1 and _blas_threads() == {1}
        assert torch.get_num_threads() == 2 and _blas_threads() == {2}
    assert torch.get_num_threads() == before_torch and _blas_threads() == before_blas
    with num_threads(None):
        assert torch.get_num_threads() == before_torch


def test_set_num_threads_rejects_bad_counts() -> None:
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(ValueError, match="positive int"):
            set_num_threads(bad)


def test_auto_threads_follow_the_size_of_the_models_factorisations(monkeypatch) -> None:
    """``fit_gplvm(num_threads="auto")``: every core for an exact GPLVM above the threshold
    (its N x N factor), one for a sparse model of as many points (its M x M factor)."""
    import contextlib
    import os

    from motionlatent import threads
    from motionlatent.gplvm import GPLVM, SparseGPLVM
    from motionlatent.training import fit_gplvm

    monkeypatch.setattr(threads, "SERIAL_BELOW", 100)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    chosen = []

    @contextlib.contextmanager
    def record(count):
        chosen.append(count)
        yield

    monkeypatch.setattr(threads, "num_threads", record)
    t = torch.linspace(0.0, 6.0, 200, dtype=torch.float64)
    Y = torch.stack([t.sin(), t.cos(), 0.1 * t], dim=1)
    for model in (GPLVM(Y, 2), SparseGPLVM(Y, 2, num_inducing=20)):
        fit_gplvm(model, max_steps=1, num_threads="auto", enable_progress_bar=False)
    assert chosen == [4, 1]
