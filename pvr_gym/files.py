"""pvr-gym's home folder and file hashes: a leaf (standard library and :mod:`pvr_gym.atomic` only), so the
data caches, the encoders' weights checks and the board hash files the same way without importing one
another.

Examples:
    >>> sha256_stream(path) == hashlib.sha256(path.read_bytes()).hexdigest()  # doctest: +SKIP
    True
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from .atomic import atomic_write_text

__all__ = ["pvr_gym_home", "sha256_file", "sha256_stream"]


def pvr_gym_home() -> Path:
    """``$PVR_GYM_HOME`` or ``~/.cache/pvr_gym``."""
    return Path(os.environ.get("PVR_GYM_HOME", Path.home() / ".cache" / "pvr_gym")).expanduser()


def sha256_stream(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in ``chunk``-byte blocks (constant memory, no memo)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, memoised in a sidecar (big checkpoints).

    The memo is keyed by device, inode, size, mtime **and ctime**: rewriting a file's contents and
    restoring its size and mtime (``os.utime``) still moves its ctime, which no unprivileged call can
    set back, so a swapped file is always hashed again."""
    path = Path(path)
    st = path.stat()
    key = f"{path.resolve()}:{st.st_dev}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}"
    memo_file = pvr_gym_home() / "sha256-memo.json"
    try:
        memo = json.loads(memo_file.read_text())
    except (OSError, ValueError):
        memo = {}
    if key in memo:
        return memo[key]
    digest = sha256_stream(path, chunk)
    memo[key] = digest
    try:
        atomic_write_text(memo_file, json.dumps(memo))
    except OSError:
        pass  # read-only home: hashing again next time is fine
    return digest
