"""One thread count for torch's intra-op pool and the BLAS under numpy and scipy.

The GPLVM's Cholesky factorisations run in scipy's LAPACK (see
:mod:`motionlatent.gplvm.likelihood`), whose OpenBLAS keeps its own thread pool; setting
only ``torch.set_num_threads`` would leave it on every core.

Why one thread is the default everywhere (the app's ``threads`` key, ``run_punch``'s
``num_threads``, the test suite, the benchmarks): the GP linear algebra here is small and
dense (a few hundred points), too small to share between threads, and on a loaded machine
threads that wait for each other stall it (the Cholesky ran 6x slower with two threads on a
busy 2-core machine, and small LAPACK calls 10-100x slower under oversubscription). Sweeps
parallelise over jobs instead (the joblib launcher, one job per core). This is the one place
that says so; the others refer here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from threadpoolctl import threadpool_limits

__all__ = ["num_threads", "set_num_threads"]


def set_num_threads(count: int) -> threadpool_limits:
    """Use ``count`` threads in torch and in the BLAS libraries of numpy and scipy.

    Returns the BLAS limits object (``.restore_original_limits()`` undoes them).
    """
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ValueError(f"thread count must be a positive int, got {count!r}")
    torch.set_num_threads(count)
    return threadpool_limits(count, user_api="blas")


@contextlib.contextmanager
def num_threads(count: int | None) -> Iterator[None]:
    """Run a block with ``count`` threads (``None``: unchanged), then restore torch and BLAS."""
    if count is None:
        yield
        return
    previous = torch.get_num_threads()
    limits = set_num_threads(count)
    try:
        yield
    finally:
        # BLAS first: an OpenMP-threaded OpenBLAS resets the OpenMP pool torch shares.
        limits.restore_original_limits()
        torch.set_num_threads(previous)
