"""Fault injection for every writer: a write that fails half-way, a full disk, a SIGKILL.

Each writer of ``tests/helpers/writer_cases.py`` first writes an "old" file into a run folder,
then tries to replace it while the fault strikes. Afterwards the old file must be
byte-identical, the run folder must hold nothing else (no fragment, no temporary file;
after a SIGKILL see below) and nothing may appear outside it.

What a kill leaves: no handler runs on SIGKILL, so the temporary file of the interrupted
write stays, hidden (``.<name>.<random>.tmp``) beside its target; the target itself is
untouched. motionlatent never reads such files, and it does not delete them on later
writes either: another process may be writing that file at the same moment.
"""

from __future__ import annotations

import errno
import os
import re
import signal
from pathlib import Path

import pytest

from helpers.writer_cases import WRITERS, HandleProxy, _pause_mid_write

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


class _Faulty(HandleProxy):
    """A binary handle that writes the first ``limit`` bytes, then raises ``error``."""

    def __init__(self, handle, limit: int, error: BaseException) -> None:
        super().__init__(handle)
        self._limit, self._error, self.written = limit, error, 0

    def write(self, data) -> int:
        room = self._limit - self.written
        if len(data) > room:
            self._handle.write(bytes(data[:max(room, 0)]))
            self.written = self._limit
            raise self._error
        self.written += len(data)
        return self._handle.write(data)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(params=sorted(WRITERS))
def writer_case(request, tmp_path):
    """(name, old file, prepare, size of the new file), the old file written into
    ``tmp_path / "run"``."""
    filename, prepare = WRITERS[request.param]
    run = tmp_path / "run"
    target = run / filename
    prepare(0)(target)
    # The new content's size, measured in a scratch folder outside the one under test.
    scratch = tmp_path / "scratch"
    prepare(1)(scratch / filename)
    new_size = (scratch / filename).stat().st_size
    for leftover in scratch.iterdir():
        leftover.unlink()
    scratch.rmdir()
    return request.param, target, prepare, new_size


def _assert_intact(tmp_path: Path, target: Path, before: dict[str, bytes]) -> None:
    run = target.parent
    assert _snapshot(run) == before, "the run folder changed: old file lost or fragment left"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"], "wrote outside the run folder"


@pytest.mark.parametrize("fault", ["half-way", "disk full"])
def test_a_failed_write_keeps_the_old_file(writer_case, fault, tmp_path, monkeypatch) -> None:
    name, target, prepare, new_size = writer_case
    write = prepare(1)
    before = _snapshot(target.parent)
    assert set(before) >= {target.name}
    error: BaseException = (RuntimeError("injected failure half-way through the write")
                            if fault == "half-way"
                            else OSError(errno.ENOSPC, "No space left on device"))
    real_fdopen = os.fdopen
    monkeypatch.setattr(os, "fdopen", lambda fd, *args, **kwargs: _Faulty(
        real_fdopen(fd, *args, **kwargs), new_size // 2, error))
    if fault == "half-way":
        with pytest.raises(RuntimeError):
            write(target)
    else:
        # A full disk is an OSError naming the file (torch's zip writer would say
        # "enforce fail at inline_container.cc" instead).
        with pytest.raises(OSError, match=re.escape(str(target.parent))) as info:
            write(target)
        assert info.value.errno == errno.ENOSPC, name
        assert "no space left" in str(info.value).lower()
    monkeypatch.undo()
    _assert_intact(tmp_path, target, before)
    prepare(1)(target)  # and the next write goes through
    assert _snapshot(target.parent) != before


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork (POSIX)")
def test_a_killed_write_keeps_the_old_file(writer_case, tmp_path) -> None:
    """A forked child starts the write, stops half-way and is killed with SIGKILL. The
    content is computed before the fork: the child only writes."""
    name, target, prepare, _ = writer_case
    write = prepare(1)
    before = _snapshot(target.parent)
    read_end, write_end = os.pipe()
    child = os.fork()
    if child == 0:  # the child: never returns into pytest
        try:
            os.close(read_end)
            _pause_mid_write(write_end)
            write(target)
        finally:
            os._exit(1)
    os.close(write_end)
    try:
        with os.fdopen(read_end) as pipe:
            assert pipe.readline().strip() == "paused"
        os.kill(child, signal.SIGKILL)
    finally:
        _, status = os.waitpid(child, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
    after = _snapshot(target.parent)
    assert after[target.name] == before[target.name]
    # The interrupted write's temporary file stays (module docstring): hidden, beside its
    # target, named after it.
    leftovers = sorted(set(after) - set(before))
    assert len(leftovers) == 1, leftovers
    assert re.fullmatch(rf"\.{re.escape(target.name)}\.[^/]+\.tmp", leftovers[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


#: Calls that write files without the atomic writer. ``_io.py`` is the one place allowed.
_RAW_WRITES = re.compile(
    r"open\([^)]*[\"'][wax]b?\+?[\"']|(?<!_io)\.write_(text|bytes)\(|\.savefig\(|"
    r"torch\.save\(|np\.save[z]?\(|OmegaConf\.save\(|json\.dump\(|\.to_csv\(|FileHandler\(|"
    r"shutil\.(copy|move)")


def test_no_write_bypasses_the_atomic_writer() -> None:
    offenders = []
    for folder in ("motionlatent", "scripts"):
        for path in sorted((REPO / folder).rglob("*.py")):
            if path.name == "_io.py":
                continue
            for number, line in enumerate(path.read_text().splitlines(), start=1):
                if _RAW_WRITES.search(line):
                    offenders.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert offenders == []
