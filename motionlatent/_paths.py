"""Where the shipped configuration tree and robot descriptions live.

In a wheel, ``conf/`` and ``urdf/`` are installed inside the package
(``motionlatent/conf``, ``motionlatent/urdf``); in a source checkout or an editable
install they sit at the repository root, next to the package.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _shipped_dir(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"motionlatent's {name}/ directory is missing: looked in {_PACKAGE_DIR / name} and "
        f"{_PACKAGE_DIR.parent / name}; reinstall the package"
    )


def conf_dir() -> Path:
    """Directory of the Hydra configuration tree (``conf/``)."""
    return _shipped_dir("conf")


def urdf_dir() -> Path:
    """Directory of the shipped robot descriptions (``urdf/``)."""
    return _shipped_dir("urdf")
