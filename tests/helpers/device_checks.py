"""Device and host-synchronisation bookkeeping that runs on the CPU.

A machine without a GPU cannot run code on a second device, but it can see the two ways code
fails there:

- :class:`FactoryCalls`: a tensor made by a factory (``torch.zeros``, ``torch.tensor``,
  ``torch.arange``, ...) without ``device=`` lands on the default device (the CPU), whatever
  device the data are on; on a GPU run it is then a CPU tensor among CUDA ones. The mode
  records every such call made by ``motionlatent`` itself (file and line), so a test can demand
  that none happens: a tensor meant for the CPU says ``device="cpu"`` and one meant for the
  data's device says ``device=x.device``. ``torch.from_numpy`` (always CPU) is recorded too.
- :class:`HostSyncs`: ``.item()``, ``float(t)``, ``bool(t)``, ``int(t)`` and ``if t:`` all
  dispatch to ``aten._local_scalar_dense``, and ``nonzero``, ``equal``, ``masked_select``,
  ``unique`` and boolean-mask indexing must read the device to size their output; each waits
  for the device on a GPU. Counted on the CPU by a dispatch mode. ``.tolist()``, ``.cpu()``
  and ``.numpy()`` do not dispatch on the CPU: the CUDA tests (``set_sync_debug_mode``)
  cover those.
"""

from __future__ import annotations

import traceback
from collections import Counter
from collections.abc import Callable

import torch
from torch.overrides import TorchFunctionMode
from torch.utils._device import _device_constructors
from torch.utils._python_dispatch import TorchDispatchMode

_PACKAGE = "/motionlatent/"
_SYNCING = {"aten._local_scalar_dense", "aten.item", "aten.nonzero", "aten.equal",
            "aten.masked_select", "aten.unique", "aten._unique2", "aten.unique_consecutive",
            "aten.is_nonzero"}


def _caller(direct: bool = False) -> str | None:
    """``file:line`` of the innermost ``motionlatent`` frame on the stack (not tests); with
    ``direct``, only if the innermost frame outside torch is one (a factory that
    pytorch-kinematics calls inside is that library's business)."""
    for frame in reversed(traceback.extract_stack()[:-2]):
        if "/torch/" in frame.filename and direct:
            continue
        if _PACKAGE in frame.filename and "/tests/" not in frame.filename:
            return f"{frame.filename.rsplit(_PACKAGE, 1)[1]}:{frame.lineno}"
        if direct:
            return None
    return None


class FactoryCalls(TorchFunctionMode):
    """Records ``motionlatent`` call sites of tensor factories that name no device."""

    def __init__(self) -> None:
        super().__init__()
        self.sites: Counter[str] = Counter()
        self._constructors = _device_constructors() | {torch.from_numpy}

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in self._constructors and (func is torch.from_numpy
                                           or kwargs.get("device") is None):
            site = _caller(direct=True)
            if site is not None:
                self.sites[site] += 1
        return func(*args, **kwargs)


class HostSyncs(TorchDispatchMode):
    """Counts the ops that would wait for a GPU, with their ``motionlatent`` call sites.

    Args:
        ignore: ``tensor -> bool``, true for tensors whose reads are no syncs on a GPU
            either (e.g. Adam's step counters, which torch keeps on the CPU on every device).
    """

    def __init__(self, ignore: Callable[[torch.Tensor], bool] | None = None) -> None:
        super().__init__()
        self.ignore = ignore
        self.sites: Counter[str] = Counter()

    @property
    def count(self) -> int:
        return sum(self.sites.values())

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.name().split(".")[0] if hasattr(func, "name") else str(func)
        name = "aten." + name.removeprefix("aten::")
        syncing = name in _SYNCING or (
            name == "aten.index" and any(
                isinstance(i, torch.Tensor) and i.dtype == torch.bool
                for i in (args[1] if len(args) > 1 else ()) if i is not None))
        if syncing and not (self.ignore is not None and args
                            and isinstance(args[0], torch.Tensor) and self.ignore(args[0])):
            self.sites[f"{name} at {_caller()}"] += 1
        return func(*args, **(kwargs or {}))
