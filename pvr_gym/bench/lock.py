"""One writer per results log: an advisory ``flock`` on ``<log>.lock`` for as long as a run writes.

Two ``pvr-gym bench`` commands on the same ``--out`` would each train and evaluate everything and
append duplicate (or, across machines, contradictory) records. The second one is refused at once,
naming the holder. The operating system drops a ``flock`` when its process ends, however it ends
(SIGKILL included), so a lock never outlives its run and a resume after a crash is never blocked.
Readers (``report``, ``bench --check``, ``leaderboard verify``) take no lock.

Examples:
    >>> with writer_lock(Path("results/quick-efficientnet-lite2/results.jsonl")):
    ...     pass  # append records
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..atomic import LinkedFileError, open_unlinked

_held: dict[str, tuple[IO[str], int]] = {}  # resolved log path -> (open lock file, nesting depth)


class FolderInUseError(RuntimeError):
    """Another live process is writing this results log."""


def _holder(f: IO[str]) -> str:
    f.seek(0)
    try:
        info = json.loads(f.read() or "{}")
    except ValueError:
        info = {}
    if not info:
        return "a process that has not written its name yet"
    return f"pid {info.get('pid', '?')} on host {info.get('host', '?')}, since {info.get('since', '?')}"


@contextlib.contextmanager
def writer_lock(log: str | Path) -> Iterator[None]:
    """Hold the writer lock of ``log`` (re-entrant within a process); raises :class:`FolderInUseError`
    if another process holds it."""
    log = Path(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    key = str(log.resolve())
    if key in _held:
        f, depth = _held[key]
        _held[key] = (f, depth + 1)
    else:
        lock_path = log.with_name(log.name + ".lock")
        try:
            # No link of either kind: a planted lock file must not make us truncate the file it points to.
            fd = open_unlinked(lock_path, os.O_RDWR | os.O_CREAT)
        except LinkedFileError as exc:
            raise FolderInUseError(str(exc)) from None
        f = os.fdopen(fd, "r+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _holder(f)
            f.close()
            raise FolderInUseError(
                f"{log.parent} is being written by another run ({holder}): two writers would duplicate the work and "
                "the records. Wait for it to finish, stop it, or use another --out. (A run that was killed holds "
                "nothing: the lock ends with its process, so resuming after a crash just works.)"
            ) from None
        f.seek(0)
        f.truncate()
        since = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        f.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": since}))
        f.flush()
        _held[key] = (f, 1)
    try:
        yield
    finally:
        f, depth = _held[key]
        if depth > 1:
            _held[key] = (f, depth - 1)
        else:
            del _held[key]
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
