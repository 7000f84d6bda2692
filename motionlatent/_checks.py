"""The validators of motionlatent's public entry points (ground floor, internal).

One set, one argument order: the value first, then the name the error message uses, then
any bound (``check_positive(dt, "dt")``, ``check_count(rows, "rows", 2)``). Each returns the
validated value and raises ``ValueError`` (or ``TypeError`` for the wrong kind of value)
naming the argument, what was expected and what came. :func:`recursion_headroom` lets a
dependency that recurses once per joint (pytorch-kinematics) walk a deep chain.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

__all__ = [
    "as_float_tensor",
    "as_matrix",
    "check_broadcastable",
    "check_count",
    "check_finite",
    "check_latent_dim",
    "check_positive",
    "recursion_headroom",
]


def as_matrix(
    value: Any,
    name: str,
    *,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
    num_cols: int | None = None,
    num_rows: int | None = None,
) -> torch.Tensor:
    """``value`` as a finite 2-D tensor; raises naming ``name`` and the expected shape.

    Args:
        value: a tensor, numpy array or nested list.
        name: the argument's name, for error messages.
        dtype: target dtype (floating); ``None`` keeps a floating input's dtype and turns
            integer input into float64.
        device: target device; ``None`` keeps the input's.
        num_cols: required number of columns, if any.
        num_rows: required number of rows, if any.

    Raises:
        TypeError: if ``value`` is not array-like.
        ValueError: if it is not 2-D, has the wrong number of rows/columns, or holds NaN/inf.
    """
    if isinstance(value, np.ndarray):
        value = torch.from_numpy(value)
    elif not isinstance(value, torch.Tensor):
        try:
            value = torch.as_tensor(value)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TypeError(
                f"{name} must be a tensor or array, got {type(value).__name__}"
            ) from err
    if not (value.is_floating_point() or value.dtype in (torch.int32, torch.int64, torch.bool)):
        raise TypeError(f"{name} must hold real numbers, got dtype {value.dtype}")
    if dtype is None and not value.is_floating_point():
        dtype = torch.float64
    value = value.to(dtype=dtype or value.dtype, device=device)
    cols = "D" if num_cols is None else str(num_cols)
    rows = "N" if num_rows is None else str(num_rows)
    if value.ndim != 2:
        raise ValueError(f"{name} must have shape ({rows}, {cols}), got {tuple(value.shape)}")
    if num_cols is not None and value.shape[1] != num_cols:
        raise ValueError(f"{name} must have shape ({rows}, {cols}), got {tuple(value.shape)}")
    if num_rows is not None and value.shape[0] != num_rows:
        raise ValueError(f"{name} must have shape ({rows}, {cols}), got {tuple(value.shape)}")
    check_finite(value, name)
    return value


def check_finite(value: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` if ``value`` holds NaN or inf."""
    if not bool(torch.isfinite(value).all()):
        bad = int((~torch.isfinite(value)).sum())
        raise ValueError(f"{name} holds {bad} NaN/inf value(s); clean or drop them first")


def check_latent_dim(latent_dim: int, num_data: int) -> None:
    """``latent_dim`` must be a positive int below the number of data points."""
    if isinstance(latent_dim, bool) or not isinstance(latent_dim, int) or latent_dim < 1:
        raise ValueError(f"latent_dim must be a positive int, got {latent_dim!r}")
    if num_data <= latent_dim:
        raise ValueError(
            f"need more data points than latent dimensions: N = {num_data} <= "
            f"latent_dim = {latent_dim}"
        )


def check_positive(value: Any, name: str) -> float:
    """``value`` as a float, which must be finite and > 0.

    Raises:
        TypeError: if ``value`` is not a real number.
        ValueError: if it is not finite and positive.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return number


def check_count(value: Any, name: str, minimum: int) -> int:
    """``value`` as an int, which must be a whole number ``>= minimum``."""
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def as_float_tensor(value: object, name: str, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``value`` as a finite floating tensor (array-likes become ``dtype``; tensors keep theirs).

    Raises:
        TypeError: if a tensor is not floating point.
        ValueError: if it holds NaN or inf.
    """
    try:
        tensor = value if isinstance(value, torch.Tensor) else torch.as_tensor(value, dtype=dtype)
    except (TypeError, ValueError, RuntimeError) as err:
        raise TypeError(f"{name} must be a number or an array of numbers, got "
                        f"{type(value).__name__}") from err
    if not tensor.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {tensor.dtype}")
    if not torch.isfinite(tensor).all():
        raise ValueError(f"{name} contains NaN or inf")
    return tensor


def check_broadcastable(value: torch.Tensor, shape: tuple[int, ...] | torch.Size, name: str,
                        meaning: str = "") -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` broadcasts to exactly ``shape``.

    Args:
        value: the tensor.
        shape: the shape it is added to.
        name: the argument's name.
        meaning: what the dimensions of ``shape`` are, for the message (``"(B, D)"``).
    """
    try:
        result = torch.broadcast_shapes(tuple(value.shape), tuple(shape))
    except RuntimeError:
        result = None
    if result != tuple(shape):
        what = f" {meaning}" if meaning else ""
        raise ValueError(f"{name} has shape {tuple(value.shape)}, which does not broadcast to "
                         f"{tuple(shape)}{what}")


#: Python frames a dependency may use per level of a joint tree (pytorch-kinematics' tree
#: walks take one; ``copy.deepcopy`` of a frame tree about five), with room to spare.
_FRAMES_PER_LEVEL = 8
#: Deepest tree :func:`recursion_headroom` allows: beyond it the error says so, instead of
#: risking the interpreter's own stack.
MAX_TREE_DEPTH = 20_000


@contextlib.contextmanager
def recursion_headroom(depth: int, what: str) -> Iterator[None]:
    """Raise Python's recursion limit for a dependency that recurses once per tree level.

    pytorch-kinematics walks its frame tree recursively (``find_frame``, joint lists,
    ``to``, ``deepcopy``), so a chain deeper than about 150 joints exceeds the default limit
    of 1000. Python-to-Python calls do not grow the C stack (CPython 3.11+), so a higher
    limit is safe; it is restored on exit.

    Args:
        depth: depth of the tree about to be walked.
        what: the tree, for the message (``"URDF robot.urdf"``).

    Raises:
        ValueError: if ``depth`` exceeds :data:`MAX_TREE_DEPTH`.
    """
    if depth > MAX_TREE_DEPTH:
        raise ValueError(f"{what} is {depth} levels deep; motionlatent supports at most "
                         f"{MAX_TREE_DEPTH}")
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(old + _FRAMES_PER_LEVEL * depth)
    try:
        yield
    finally:
        sys.setrecursionlimit(old)
