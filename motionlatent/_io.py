"""File IO at the bottom of the package: one atomic writer, safe names, versioned loads.

Every file motionlatent writes (checkpoints, exports, BVH, metrics, tables, figures, logs)
goes through :func:`atomic_write`: the bytes go to a temporary file in the destination's
own folder, are flushed and fsynced, and only then replace the destination with
``os.replace`` (atomic on POSIX and Windows). An interrupted write (an exception, a full
disk, a kill) therefore leaves either the old file or the new one, never a fragment; the
temporary file is removed on any exception, and a full disk is reported as an ``OSError``
(``ENOSPC``) naming the file, whichever library was writing (:func:`save_torch` turns
torch's zip-writer ``RuntimeError`` back into it). A SIGKILL runs no handler: the
interrupted write's temporary file stays, hidden beside its target as
``.<name>.<random>.tmp``; nothing here reads such files, and nothing deletes them later
either, since another process may be writing that very file (delete them by hand once no
run is active).

Names derived from data or config (punch labels, experiment names) become file names only
through :func:`safe_filename` (several at once: :func:`unique_filenames`, which refuses two
labels that give one name), and a file meant to stay inside a run folder is placed with
:func:`path_within`, which refuses any path that resolves outside it.

This module imports nothing from motionlatent, so every layer may import it.
"""

from __future__ import annotations

import errno
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "LATENT_SPACE_FORMAT",
    "LATENT_SPACE_VERSION",
    "atomic_write",
    "decode_text",
    "load_versioned",
    "path_within",
    "read_text",
    "safe_filename",
    "unique_filenames",
    "save_figure",
    "save_torch",
    "write_bytes",
    "write_json",
    "write_text",
]

#: The versioned files motionlatent writes, as ``load_versioned`` checks them: training
#: checkpoints (``motionlatent.training.Trainer``) and latent-space files
#: (``motionlatent.export``; a checkpoint of a GPLVM fit embeds one).
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "motionlatent.checkpoint", 1
LATENT_SPACE_FORMAT, LATENT_SPACE_VERSION = "motionlatent.latent_space", 1

#: Characters kept by :func:`safe_filename`; every other run of characters becomes ``_``.
_UNSAFE = re.compile(r"[^A-Za-z0-9._+=,-]+")
#: File-name length limit of common file systems (ext4, APFS, NTFS), in bytes.
_MAX_NAME_BYTES = 255


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], Any]) -> Path:
    """Write a file atomically: ``write(handle)`` into a temporary file, then rename.

    Args:
        path: the destination; its parent folder is created if needed.
        write: called once with a binary file handle open for writing.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        OSError: if the write fails (a full disk says so and names the file); the
            temporary file is removed and an existing ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:200]}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and err.errno == errno.ENOSPC:
            raise OSError(
                errno.ENOSPC, f"no space left on the device while writing {path}; "
                "the existing file (if any) is untouched", str(path),
            ) from err
        raise
    return path


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda handle: handle.write(data))


def write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, encoded as ``encoding`` (newlines as given)."""
    return write_bytes(path, text.encode(encoding))


def write_json(path: str | os.PathLike, data: Any, indent: int | None = 2) -> Path:
    """Write ``data`` as JSON to ``path`` atomically.

    Non-finite floats are written as JSON's ``NaN``/``Infinity`` extensions (Python's
    ``json`` default), so a diverged metric stays visible instead of failing the write.
    """
    return write_text(path, json.dumps(data, indent=indent) + "\n")


class _RememberWriteError:
    """A binary handle that remembers the ``OSError`` its ``write`` raised.

    ``torch.save`` reports a failed write (a full disk) as its zip writer's
    ``RuntimeError`` ("enforce fail at inline_container.cc"), which names neither the file
    nor the cause; :func:`save_torch` re-raises the remembered ``OSError`` instead.
    """

    def __init__(self, handle: IO[bytes]) -> None:
        self._handle = handle
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        try:
            return self._handle.write(data)
        except OSError as err:
            self.error = err
            raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self._handle, name)


def save_torch(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save(obj)`` to ``path`` atomically.

    Raises:
        OSError: if writing fails (a full disk names the file), not torch's ``RuntimeError``.
    """
    import torch  # the one writer that needs torch; imported here so this module stays light

    def write(handle: IO[bytes]) -> None:
        tracked = _RememberWriteError(handle)
        try:
            torch.save(obj, tracked)
        except RuntimeError as err:
            if tracked.error is None:
                raise
            raise tracked.error from err

    return atomic_write(path, write)


def save_figure(fig: Any, path: str | os.PathLike, *, dpi: int = 150, close: bool = True,
                **savefig_kwargs: Any) -> Path:
    """Save a Matplotlib figure atomically in the format its suffix names.

    ``.png``, ``.pdf``, ``.svg`` (and any other format Matplotlib knows) are written as
    that format; a path without a suffix is refused, since the format would be a guess.

    Args:
        fig: a ``matplotlib.figure.Figure``.
        path: destination; the suffix picks the format.
        dpi: resolution of raster formats.
        close: close the figure afterwards (frees its memory in long runs).
        **savefig_kwargs: passed to ``Figure.savefig`` (e.g. ``bbox_inches="tight"``).
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if not fmt:
        raise ValueError(f"figure path {path} has no suffix; name the format (.png, .pdf, .svg)")
    try:
        atomic_write(path, lambda handle: fig.savefig(handle, format=fmt, dpi=dpi,
                                                      **savefig_kwargs))
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)
    return path


def safe_filename(name: object, what: str = "name") -> str:
    """A file name made from ``name`` (a label from data or config) that cannot escape.

    Letters, digits and ``. _ + = , -`` are kept, every other run of characters (path
    separators, spaces, control characters) becomes one ``_``, and leading dots are
    dropped, so ``"../../x"`` becomes ``"_.._x"`` and ``"left hook"`` ``"left_hook"``.

    Args:
        name: the label.
        what: what the label is, for the error message (``"punch label"``).

    Raises:
        ValueError: if nothing usable is left or the name is longer than 255 bytes.
    """
    text = str(name)
    safe = _UNSAFE.sub("_", text).lstrip(".")
    if not safe.strip("_"):
        raise ValueError(f"{what} {text!r} gives no usable file name (letters or digits needed)")
    if len(safe.encode()) > _MAX_NAME_BYTES:
        raise ValueError(f"{what} {text[:40]!r}... is longer than {_MAX_NAME_BYTES} bytes as a "
                         "file name")
    return safe


def unique_filenames(names: Iterable[object], what: str = "name") -> list[str]:
    """:func:`safe_filename` of every name, refusing two names that give the same file.

    ``"a/b"`` and ``"a_b"`` are different labels but one file name: writing both would
    silently replace the first file with the second.

    Raises:
        ValueError: naming the labels that collide (or the one that is unusable).
    """
    out: list[str] = []
    first: dict[str, object] = {}
    for name in names:
        safe = safe_filename(name, what)
        if safe in first:
            raise ValueError(f"{what}s {first[safe]!r} and {name!r} both become the file name "
                             f"{safe!r}; rename one")
        first[safe] = name
        out.append(safe)
    return out


def path_within(root: str | os.PathLike, *parts: str | os.PathLike) -> Path:
    """``root / parts...``, refused if it resolves (links included) outside ``root``.

    Raises:
        ValueError: naming the path and the folder it would leave.
    """
    base = Path(root).resolve()
    target = base.joinpath(*parts).resolve()
    if target != base and base not in target.parents:
        raise ValueError(f"{Path(root).joinpath(*parts)} lies outside its folder {base}")
    return target


def read_text(path: str | os.PathLike, what: str) -> str:
    """The UTF-8 text of ``path``; a byte that is not UTF-8 is named by line and column.

    Args:
        path: the file.
        what: the kind of file, for the message (``"BVH"``, ``"URDF"``).

    Raises:
        ValueError: naming the file, line, column and byte (instead of Python's
            ``UnicodeDecodeError``, which gives a byte offset only).
    """
    return decode_text(Path(path).read_bytes(), path, what)


def decode_text(data: bytes, source: str | os.PathLike, what: str) -> str:
    """``data`` decoded as UTF-8; see :func:`read_text` (``source`` names it in errors)."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        column = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise ValueError(
            f"{source}, line {line}, column {column}: byte 0x{data[err.start]:02x} is not "
            f"UTF-8 text ({what} files are ASCII or UTF-8; a Latin-1 name? re-save the file "
            "as UTF-8)"
        ) from None


def load_versioned(path: str | os.PathLike, file_format: str, version: int, what: str,
                   map_location: Any = None) -> dict[str, Any]:
    """Read a plain-dict file written by :func:`save_torch`; check its format and version.

    The file is read with ``torch.load(weights_only=True)``: no pickled code runs.

    Args:
        path: the file.
        file_format: expected ``"format"`` entry.
        version: the ``"format_version"`` this library reads.
        what: name of the kind of file, for messages (``"latent space"``).
        map_location: passed to ``torch.load``.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: if the file is truncated, corrupt, not a motionlatent file of this
            kind, or of another format version.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # zip, pickle and EOF errors all mean the same to the caller
        raise ValueError(
            f"{path} is not a readable motionlatent {what} file (truncated or corrupt?): "
            f"{type(err).__name__}: {err}"
        ) from err
    if not isinstance(data, dict) or "format" not in data:
        raise ValueError(f"{path} is not a motionlatent {what} file (no 'format' entry)")
    if data["format"] != file_format:
        raise ValueError(f"{path} holds a {data['format']!r}, expected a {file_format!r}")
    if data.get("format_version") != version:
        raise ValueError(
            f"{path} has {what} format version {data.get('format_version')!r}; this "
            f"motionlatent reads version {version} (written by motionlatent "
            f"{data.get('motionlatent_version')!r})"
        )
    return data
