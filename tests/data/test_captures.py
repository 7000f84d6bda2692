"""Shipped captures, gzip reading, and the CMU fetcher against a local HTTP server."""

from __future__ import annotations

import gzip
import hashlib
import http.server
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from motionlatent.data import fetch_cmu, parse_bvh, read_bvh, shipped_mocap
from motionlatent.data.captures import SHIPPED

CMU = "cmu_14_03_excerpt.bvh"


def test_shipped_excerpt_is_the_documented_file() -> None:
    raw = gzip.decompress(shipped_mocap(CMU).read_bytes())
    assert hashlib.sha256(raw).hexdigest() == SHIPPED[CMU]
    provenance = (shipped_mocap(CMU).parent / "README.md").read_text()
    assert SHIPPED[CMU] in provenance and "mocap.cs.cmu.edu" in provenance


def test_read_bvh_reads_gzip_like_plain_text(tmp_path) -> None:
    packed = shipped_mocap(CMU)
    plain = tmp_path / CMU
    plain.write_bytes(gzip.decompress(packed.read_bytes()))
    a, b = read_bvh(packed), read_bvh(plain)
    assert a == b and a.num_frames == 932
    broken = tmp_path / "broken.bvh.gz"
    broken.write_bytes(b"not gzip at all")
    with pytest.raises(ValueError, match="broken.bvh.gz"):
        read_bvh(broken)


class _Server:
    """A local HTTP server for one folder, on 127.0.0.1 in a thread; counts requests."""

    def __init__(self, folder: Path) -> None:
        server = self

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *args, **kwargs) -> None:
                server.requests += 1
                super().__init__(*args, directory=str(folder), **kwargs)

            def log_message(self, *args) -> None:  # keep the test output quiet
                pass

        self.requests = 0
        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/{{subject:02d}}_{{trial:02d}}.bvh"

    def __enter__(self) -> _Server:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def served(tmp_path):
    """The shipped excerpt served as trial 14_03; yields (server, its bytes)."""
    folder = tmp_path / "www"
    folder.mkdir()
    data = gzip.decompress(shipped_mocap(CMU).read_bytes())
    (folder / "14_03.bvh").write_bytes(data)
    with _Server(folder) as server:
        yield server, data


def test_fetch_downloads_once_verifies_and_caches(served, tmp_path) -> None:
    server, data = served
    cache = tmp_path / "cache"
    path = fetch_cmu(14, 3, cache=cache, url=server.url, sha256=SHIPPED[CMU])
    assert path == cache / "cmu" / "14_03.bvh" and path.read_bytes() == data
    assert path.with_name("14_03.bvh.sha256").read_text().strip() == SHIPPED[CMU]
    assert server.requests == 1
    again = fetch_cmu(14, 3, cache=cache, url=server.url)  # from the cache
    assert again == path and server.requests == 1
    np.testing.assert_array_equal(read_bvh(path).motion, parse_bvh(data.decode()).motion)
    path.write_bytes(data[:-10])  # corrupted in the cache: caught by the stored digest
    with pytest.raises(ValueError, match="corrupt"):
        fetch_cmu(14, 3, cache=cache, url=server.url)


def test_fetch_rejects_a_wrong_checksum_and_caches_nothing(served, tmp_path) -> None:
    server, _ = served
    with pytest.raises(ValueError, match="expected 0+"):
        fetch_cmu(14, 3, cache=tmp_path / "cache", url=server.url, sha256="0" * 64)
    assert not (tmp_path / "cache" / "cmu" / "14_03.bvh").exists()


def test_fetch_offline_says_where_to_put_the_file(served, tmp_path) -> None:
    server, _ = served
    with pytest.raises(ConnectionError, match=r"offline\? Put a copy at .*99_01.bvh"):
        fetch_cmu(99, 1, cache=tmp_path / "cache", url=server.url)  # 404 on the server
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        closed = f"http://127.0.0.1:{probe.getsockname()[1]}/{{subject}}_{{trial}}.bvh"
    with pytest.raises(ConnectionError, match="could not download CMU trial 14_03"):
        fetch_cmu(14, 3, cache=tmp_path / "cache", url=closed, timeout=5)
    with pytest.raises(ValueError, match="subject"):
        fetch_cmu(0, 3, cache=tmp_path / "cache", url=server.url)
