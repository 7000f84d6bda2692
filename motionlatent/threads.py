"""One thread count for torch's intra-op pool and the BLAS under numpy and scipy.

The GPLVM's Cholesky factorisations run in scipy's LAPACK (see
:mod:`motionlatent.gplvm.likelihood`), whose OpenBLAS keeps its own thread pool; setting
only ``torch.set_num_threads`` would leave it on every core.

Why one thread is the default everywhere (the app's ``threads`` key, ``run_punch``'s
``num_threads``, the test suite, the benchmarks): the GP linear algebra here is small and
dense (a few hundred points), too small to share between threads, and on a loaded machine
threads that wait for each other stall it (the Cholesky ran 6x slower with two threads on a
busy 2-core machine, and small LAPACK calls 10-100x slower under oversubscription). Sweeps
parallelise over jobs instead (the joblib launcher, one job per core). The Python API's
``num_threads="auto"`` (:func:`recommended_threads`) keeps one thread below 4096 points for
the same reason. This is the one place that says so; the others refer here.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import torch
from threadpoolctl import threadpool_limits

__all__ = ["num_threads", "recommended_threads", "set_num_threads"]


def set_num_threads(count: int) -> threadpool_limits:
    """Use ``count`` threads in torch and in the BLAS libraries of numpy and scipy.

    Returns the BLAS limits object (``.restore_original_limits()`` undoes them).
    """
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ValueError(f"thread count must be a positive int, got {count!r}")
    torch.set_num_threads(count)
    return threadpool_limits(count, user_api="blas")


#: Below this many data points a GP fit runs on one thread (see :func:`recommended_threads`).
SERIAL_BELOW = 4096


def recommended_threads(num_data: int) -> int:
    """Intra-op threads for GP linear algebra on ``num_data`` points: 1 below
    :data:`SERIAL_BELOW`, else every core this process may use.

    The factorisations of a few hundred to a few thousand points take milliseconds; a
    second thread gains little there and, on a busy machine, costs far more: on a loaded
    2-core machine the README's API example (500 points) took 52 s with torch's default
    of two threads and 20 s on one (``scripts/benchmarks/bench_api.py``; the pipeline's IK
    and DMP steps are small batched tensor work too). Measured per GPLVM evaluation on a
    2-core machine at load 5 (``bench_api.py --thread-scan``, ``scripts/benchmarks/NOTES.md``):
    two threads were slower at every size, 130x at N = 256 and still 5x at N = 4096, the
    gap halving with each doubling of N. So under load one thread wins for every exact
    GPLVM; the threshold is where a second thread can start to pay on an *idle* machine
    (a 4096-point factorisation is ~20 GFLOP), which that machine could not measure. On a
    shared machine pass ``num_threads=1``; pass ``num_threads`` to decide otherwise.
    """
    if num_data < SERIAL_BELOW:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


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
