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
