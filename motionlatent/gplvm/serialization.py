"""A GPLVM as plain data: the payload of latent-space files and training checkpoints.

``latent_space_payload(model, metadata)`` is the dict ``motionlatent.export`` writes (its
module docstring describes the entries) and that a checkpoint of a GPLVM fit embeds; it is
built from ``GPLVM.config`` and the state dict, so the training and export layers share it
without importing each other.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import torch

from motionlatent._io import LATENT_SPACE_FORMAT, LATENT_SPACE_VERSION
from motionlatent._version import __version__
from motionlatent.gplvm.model import GPLVM

__all__ = ["checksum", "latent_space_payload"]

_PLAIN = (str, int, float, bool, type(None))


def checksum(settings: dict[str, Any], state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 of the model settings and every state tensor (name, dtype, shape, bytes)."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)};".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def _check_plain(value: Any, where: str) -> None:
    if isinstance(value, _PLAIN):
        return
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_plain(item, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"{where} has a non-string key {key!r}")
            _check_plain(item, f"{where}[{key!r}]")
        return
    raise TypeError(
        f"{where} is a {type(value).__name__}; metadata must be plain data (str, int, float, "
        "bool, None, lists and dicts), e.g. OmegaConf.to_container(cfg, resolve=True)"
    )


def latent_space_payload(model: GPLVM, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """The dict that ``export_latent_space`` writes: format, versions, ``model.config``,
    state dict, its checksum and ``metadata`` (``None``: ``model.metadata``).

    Raises:
        TypeError: if ``model`` is not a GPLVM or ``metadata`` is not plain data.
    """
    if not isinstance(model, GPLVM):
        raise TypeError(f"model must be a GPLVM, got {type(model).__name__}")
    metadata = dict(model.metadata) if metadata is None else metadata
    if not isinstance(metadata, dict):
        raise TypeError(f"metadata must be a dict, got {type(metadata).__name__}")
    _check_plain(metadata, "metadata")
    state_dict = {k: v.detach().clone() for k, v in model.state_dict().items()}
    settings = model.config
    return {
        "format": LATENT_SPACE_FORMAT,
        "format_version": LATENT_SPACE_VERSION,
        "motionlatent_version": __version__,
        "model": settings,
        "state_dict": state_dict,
        "checksum": checksum(settings, state_dict),
        "metadata": metadata,
    }
