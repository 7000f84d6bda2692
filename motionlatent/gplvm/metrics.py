"""Old home of the measures, kept so that existing imports keep working.

``nmse``, ``nmse_normaliser`` (:mod:`motionlatent.evaluation.errors`) and
``neighbour_preservation`` (:mod:`motionlatent.evaluation.topology`) live in
:mod:`motionlatent.evaluation`, which owns every measure. ``gplvm`` is the math layer and
never needs them itself, so they are resolved only when one of these old names is asked
for (PEP 562): importing ``motionlatent.gplvm`` never imports the evaluation package.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["neighbour_preservation", "nmse", "nmse_normaliser"]

#: Old name -> the module that now defines it.
ALIASES = {
    "nmse": "motionlatent.evaluation.errors",
    "nmse_normaliser": "motionlatent.evaluation.errors",
    "neighbour_preservation": "motionlatent.evaluation.topology",
}


def __getattr__(name: str) -> Any:
    if name in ALIASES:
        return getattr(importlib.import_module(ALIASES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
