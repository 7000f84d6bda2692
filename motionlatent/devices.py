"""Where a run computes: one ``device`` for the GPLVM, the DMPs, IK/FK and the trainer.

What runs where when a run is given a device (``run_pipeline(device=...)``, the app's
``device`` key, ...):

- **On the device**: the GPLVM (its data, latents, fit and predictions), the trainer and
  its optimizer state, IK and FK (the robot keeps one copy of its kinematic chain per
  dtype and device and follows its input), the DMPs' parameters, weight fits and the
  batched products of their rollouts, decoding and the nMSE evaluation.
- **On the CPU, on purpose**: what is sequential and tiny or host-side by nature: a DMP
  rollout's unit responses (a ``T``-step linear recurrence of 2x2 matrices in float64,
  a few kilobytes, copied to the device once per rollout: as ``T`` kernel launches it
  would be slower on a GPU), the integrator's stability check and the control flow of the
  L-BFGS line search (its Wolfe tests compare scalars: ``training.lbfgs``).
- **Back to the CPU at the boundary**: a pipeline's result (every tensor, the model and
  the policy) before it is returned, so that plots, JSON, BVH and the exported latent
  space see CPU tensors whatever the device.

A device is given explicitly (the ``device=`` argument of ``run_pipeline``,
``run_latent_pipeline``, ``run_grid``, ``fit_latent_space``, ``fit_gplvm``, ``generate``)
or for a block of code with :func:`using` (the app wraps its runner in it, so code that
takes no ``device`` argument, like ``run_punch``, fits and runs its pipeline there too).
:func:`resolve` rejects a bad device before any work.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator, Sequence

import torch

__all__ = ["current", "read_back", "requested", "resolve", "using"]

_RUN_DEVICE: contextvars.ContextVar[torch.device | None] = contextvars.ContextVar(
    "motionlatent_run_device", default=None)


def resolve(device: torch.device | str, name: str = "device") -> torch.device:
    """``device`` as a ``torch.device`` that this machine has.

    Raises:
        TypeError: ``device`` is neither a string nor a ``torch.device``.
        ValueError: not a device name torch knows (``"cdua"``), not a CPU or CUDA device
            (``"meta"``, ``"mps"``: the GPLVM needs float64), or a CUDA device this machine
            does not have (naming what it has).
    """
    if isinstance(device, bool) or not isinstance(device, (str, torch.device)):
        raise TypeError(f"{name} must be a string like 'cpu' or 'cuda:0' or a torch.device, "
                        f"got {type(device).__name__} {device!r}")
    try:
        resolved = torch.device(device)
    except RuntimeError as err:
        raise ValueError(f"{name}={device!r} is not a torch device (e.g. 'cpu', 'cuda', "
                         f"'cuda:1'): {err}") from None
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{name}={device} but torch sees no CUDA GPU (torch "
                             f"{torch.__version__}); use {name}=cpu")
        count = torch.cuda.device_count()
        if resolved.index is not None and resolved.index >= count:
            raise ValueError(f"{name}={device} but torch sees {count} CUDA GPU(s) "
                             f"(cuda:0 to cuda:{count - 1})")
    elif resolved.type != "cpu":
        # The GPLVM computes in float64, which MPS lacks; other backends are untested.
        raise ValueError(f"{name}={device!r}: motionlatent runs on 'cpu' or 'cuda' devices")
    return resolved


def current() -> torch.device | None:
    """The device set by the innermost :func:`using` block, or ``None`` outside any."""
    return _RUN_DEVICE.get()


def requested(device: torch.device | str | None, name: str = "device") -> torch.device | None:
    """The device a call should compute on: ``device`` if given (checked by
    :func:`resolve`), else the :func:`using` block's, else ``None`` (where the inputs are)."""
    return current() if device is None else resolve(device, name)


@contextlib.contextmanager
def using(device: torch.device | str | None) -> Iterator[torch.device | None]:
    """Within the block, calls without a ``device`` argument compute on ``device``
    (``None``: leave the current setting). Yields the resolved device.

    Unlike ``with torch.device(...)`` it creates no tensor anywhere by itself: only the
    functions that document a ``device`` argument read it, so code outside them (plots,
    exports, user code) keeps its tensors where they are.
    """
    if device is None:
        yield current()
        return
    token = _RUN_DEVICE.set(resolve(device))
    try:
        yield _RUN_DEVICE.get()
    finally:
        _RUN_DEVICE.reset(token)


def read_back(values: Sequence[torch.Tensor]) -> list[float]:
    """The host values of one-element tensors: one device-to-host copy (one host
    synchronisation) per device among them, however many values.

    The trainer's metric read-backs and the L-BFGS scalar tests go through it (tests count
    its calls: on the CPU ``.tolist()`` is invisible to a dispatch mode).
    """
    out: list[float] = [0.0] * len(values)
    groups: dict[torch.device, list[int]] = {}
    for i, value in enumerate(values):
        groups.setdefault(value.device, []).append(i)
    for indices in groups.values():
        stacked = torch.stack([values[i].detach().reshape(()).to(torch.float64)
                               for i in indices])
        for i, number in zip(indices, stacked.tolist()):
            out[i] = number
    return out
