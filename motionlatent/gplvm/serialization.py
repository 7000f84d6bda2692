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

__all__ = ["MAX_METADATA_DEPTH", "checksum", "latent_space_payload"]

_PLAIN = (str, int, float, bool, type(None))


def checksum(settings: dict[str, Any], state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 of the model settings and every state tensor (name, dtype, shape, bytes)."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)};".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


#: Deepest nesting of lists and dicts in ``metadata``. A resolved Hydra config is about 5
#: deep; pickle (``torch.save``/``torch.load``) recurses once per level and fails near the
#: interpreter's recursion limit (1000), so the limit is checked before writing.
MAX_METADATA_DEPTH = 100


def _check_plain(value: Any, where: str) -> None:
    """Raise unless ``value`` is plain data nested at most :data:`MAX_METADATA_DEPTH` deep.

    Walks with an explicit stack (no recursion on the user's nesting).
    """
    stack = [(value, where, 0)]
    while stack:
        item, path, depth = stack.pop()
        if isinstance(item, _PLAIN):
            continue
        if not isinstance(item, (list, tuple, dict)):
            raise TypeError(
                f"{path} is a {type(item).__name__}; metadata must be plain data (str, int, "
                "float, bool, None, lists and dicts), e.g. OmegaConf.to_container(cfg, "
                "resolve=True)"
            )
        if depth >= MAX_METADATA_DEPTH:
            shown = path if len(path) <= 80 else f"{path[:60]}...{path[-15:]}"
            raise ValueError(f"{shown} is nested more than {MAX_METADATA_DEPTH} levels deep; "
                             "metadata must be flatter (it is pickled, which recurses per level)")
        if isinstance(item, dict):
            for key, child in item.items():
                if not isinstance(key, str):
                    raise TypeError(f"{path} has a non-string key {key!r}")
                stack.append((child, f"{path}[{key!r}]", depth + 1))
        else:
            stack.extend((child, f"{path}[{i}]", depth + 1) for i, child in enumerate(item))


def latent_space_payload(model: GPLVM, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """The dict that ``export_latent_space`` writes: format, versions, ``model.config``,
    state dict, its checksum and ``metadata`` (``None``: ``model.metadata``).

    Raises:
        TypeError: if ``model`` is not a GPLVM or ``metadata`` is not plain data.
        ValueError: if ``metadata`` is nested deeper than :data:`MAX_METADATA_DEPTH`.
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
