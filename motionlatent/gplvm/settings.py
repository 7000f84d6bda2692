"""The one settings recorder of the GPLVM family: what rebuilds an object, as plain data.

Priors and back-constraints call ``super().__init__(**their_arguments)``; the base classes
hand them to :meth:`RecordsSettings.record_settings`, and ``config`` is then
``{"_target_": "motionlatent.gplvm.<Class>", **arguments}``: what a latent-space file stores
and ``motionlatent.export`` rebuilds (looking the class up among ``motionlatent.gplvm``'s
public names only). ``GPLVM.config`` spells its ``_target_`` with :func:`gplvm_target` too.
"""

from __future__ import annotations

from typing import Any

__all__ = ["RecordsSettings", "gplvm_target"]


def gplvm_target(obj: object) -> str:
    """``"motionlatent.gplvm.<Class>"`` of ``obj`` (its public import path)."""
    return f"motionlatent.gplvm.{type(obj).__name__}"


class RecordsSettings:
    """Mixin: records the constructor arguments that :attr:`config` reports."""

    _settings: dict[str, Any]

    def record_settings(self, **arguments: Any) -> None:
        """Remember ``arguments`` (plain data: numbers, strings, lists, dicts)."""
        self._settings = dict(arguments)

    @property
    def config(self) -> dict[str, Any]:
        """``{"_target_": "motionlatent.gplvm.<Class>", **constructor arguments}`` (plain)."""
        return {"_target_": gplvm_target(self), **self._settings}
