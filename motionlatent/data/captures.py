"""Where motion captures come from: the shipped CMU excerpt, a folder, or the CMU database.

- :func:`shipped_mocap` / :data:`SHIPPED`: captures inside the package (gzip-compressed),
  today the CMU boxing excerpt ``cmu_14_03_excerpt.bvh`` (CMU's licence allows shipping it;
  provenance in ``motionlatent/data/mocap/README.md``).
- :func:`mocap_file`: a capture by name: the folder given, else ``$MOTIONLATENT_MOCAP_DIR``,
  else the shipped ones (``name`` or ``name.gz`` in each).
- :func:`fetch_cmu`: a public CMU trial by subject and trial number, downloaded once into a
  cache folder and checked by SHA-256.
"""

from __future__ import annotations

import hashlib
import logging
import os
import urllib.error
import urllib.request
from pathlib import Path

from motionlatent._io import write_bytes, write_text

__all__ = [
    "CACHE_DIR_ENV",
    "CMU_BASE_URL",
    "MOCAP_DIR_ENV",
    "SHIPPED",
    "cache_dir",
    "fetch_cmu",
    "mocap_dir",
    "mocap_file",
    "shipped_mocap",
]

log = logging.getLogger(__name__)

#: Environment variable naming a folder of captures (``mocap_file`` looks there first).
MOCAP_DIR_ENV = "MOTIONLATENT_MOCAP_DIR"
#: Environment variable naming the download cache (default ``~/.cache/motionlatent``).
CACHE_DIR_ENV = "MOTIONLATENT_CACHE_DIR"
#: Shipped captures: name -> SHA-256 of the uncompressed file.
SHIPPED = {
    "cmu_14_03_excerpt.bvh": "8d97d9125b4a0e8b090120e7ddbeb538e0e8ba422537e8ee03db2fb2ef1fc1c6",
}
#: Hahne's BVH conversion of the CMU database, at the commit the shipped excerpt comes
#: from; ``{subject}`` and ``{trial}`` are zero-padded to two digits (``14/14_03.bvh``).
CMU_BASE_URL = ("https://raw.githubusercontent.com/una-dinosauria/cmu-mocap/"
                "e0cd4c298d3288de769bd4859787edc444a2ec31/{subject:02d}/"
                "{subject:02d}_{trial:02d}.bvh")

_SHIPPED_DIR = Path(__file__).resolve().parent / "mocap"


def shipped_mocap(name: str = "cmu_14_03_excerpt.bvh") -> Path:
    """Path of a capture shipped with the package (``<name>.gz``; ``read_bvh`` reads it).

    Raises:
        FileNotFoundError: if ``name`` is not shipped (the message lists what is).
    """
    path = _SHIPPED_DIR / f"{name}.gz"
    if name not in SHIPPED or not path.is_file():
        raise FileNotFoundError(f"{name} is not shipped with motionlatent (shipped: "
                                f"{sorted(SHIPPED)}; in {_SHIPPED_DIR})")
    return path


def mocap_dir() -> Path:
    """Folder of the user's captures: ``$MOTIONLATENT_MOCAP_DIR``, else the shipped ones."""
    env = os.environ.get(MOCAP_DIR_ENV)
    return Path(env) if env else _SHIPPED_DIR


def mocap_file(name: str, directory: str | os.PathLike | None = None) -> Path:
    """Path of the capture ``name``: in ``directory`` if given, else in
    ``$MOTIONLATENT_MOCAP_DIR`` if set, else among the shipped captures; ``name`` or
    ``name.gz`` in each.

    Raises:
        FileNotFoundError: naming every place looked in and the environment variable.
    """
    folders = [Path(directory)] if directory is not None else []
    if directory is None and os.environ.get(MOCAP_DIR_ENV):
        folders.append(Path(os.environ[MOCAP_DIR_ENV]))
    tried = []
    for folder in folders:
        for candidate in (folder / name, folder / f"{name}.gz"):
            if candidate.is_file():
                return candidate
            tried.append(str(candidate))
    if directory is None and name in SHIPPED:
        return shipped_mocap(name)
    raise FileNotFoundError(
        f"motion capture {name} not found (looked for {', '.join(tried) or 'nothing'}; "
        f"shipped: {sorted(SHIPPED)}): give its folder, or set {MOCAP_DIR_ENV} to the folder "
        f"holding {name}"
    )


def cache_dir() -> Path:
    """The download cache: ``$MOTIONLATENT_CACHE_DIR``, else ``~/.cache/motionlatent``."""
    env = os.environ.get(CACHE_DIR_ENV)
    return Path(env) if env else Path.home() / ".cache" / "motionlatent"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fetch_cmu(
    subject: int,
    trial: int,
    *,
    sha256: str | None = None,
    cache: str | os.PathLike | None = None,
    url: str = CMU_BASE_URL,
    timeout: float = 60.0,
) -> Path:
    """A public CMU motion-capture trial as a local BVH file, downloaded once.

    The file lands in ``<cache>/cmu/<subject>_<trial>.bvh`` with its SHA-256 beside it
    (``.sha256``); later calls verify the cached file against that digest and do not touch
    the network. CMU's licence: free for research and commercial use; acknowledge
    mocap.cs.cmu.edu (NSF EIA-0196217).

    Args:
        subject: CMU subject number (e.g. 14, boxing).
        trial: trial number within the subject (e.g. 3).
        sha256: expected SHA-256 of the file; a download that differs is discarded.
        cache: cache folder (default :func:`cache_dir`).
        url: template with ``{subject}`` and ``{trial}`` (default :data:`CMU_BASE_URL`).
        timeout: seconds to wait for the server.

    Raises:
        ValueError: on bad numbers, or a file whose digest does not match.
        ConnectionError: when the file is not cached and cannot be downloaded (offline, or
            no such trial), saying where to put a copy by hand.
    """
    for label, value in (("subject", subject), ("trial", trial)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label} must be a positive int, got {value!r}")
    folder = Path(cache) if cache is not None else cache_dir()
    path = folder / "cmu" / f"{subject:02d}_{trial:02d}.bvh"
    digest_path = path.with_name(path.name + ".sha256")
    if path.is_file():
        data = path.read_bytes()
        recorded = digest_path.read_text().strip() if digest_path.is_file() else None
        expected = sha256 or recorded
        if expected is not None and _sha256(data) != expected:
            raise ValueError(f"cached {path} has SHA-256 {_sha256(data)}, expected {expected}: "
                             "the file is corrupt or another trial; delete it to download again")
        return path
    source = url.format(subject=subject, trial=trial)
    try:
        with urllib.request.urlopen(source, timeout=timeout) as response:
            data = response.read()
    except (urllib.error.URLError, OSError) as err:
        raise ConnectionError(
            f"could not download CMU trial {subject:02d}_{trial:02d} from {source} ({err}); "
            f"offline? Put a copy at {path} (it is used as it is), or read your own file "
            "with read_bvh"
        ) from err
    digest = _sha256(data)
    if sha256 is not None and digest != sha256:
        raise ValueError(f"downloaded {source} has SHA-256 {digest}, expected {sha256}; "
                         "nothing was cached")
    write_bytes(path, data)
    write_text(digest_path, digest + "\n")
    log.info("downloaded CMU trial %02d_%02d (%d bytes, sha256 %s) to %s", subject, trial,
             len(data), digest, path)
    return path
