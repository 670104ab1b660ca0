"""Atomic file writes: a file (or folder) is either the old one or the complete new one, never half.

Every write pvr-gym makes that a kill could tear (manifests, demo episodes, feature caches, weights,
pins, results metadata and summaries, leaderboard files) goes through here: write beside the target
under a name unique to this process, then ``os.replace`` it into place.

Examples:
    >>> atomic_write_text(Path("results/meta.json"), json.dumps(meta))
    >>> with atomic_path(Path("demos/ep0001.npz")) as tmp:
    ...     np.savez_compressed(tmp, **episode)
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
from collections.abc import Iterator
from pathlib import Path


def _temp_name(path: Path, suffix: str = "") -> Path:
    return path.with_name(f"{path.name}.{os.getpid()}.partial{suffix}")


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed.

    ``suffix`` is appended to the temporary name for writers that insist on an extension
    (``np.savez`` adds ``.npz`` otherwise). Works for files and for folders (an existing target
    folder is removed first; a folder swap is atomic per name, not across the two steps).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path, suffix)
    _remove(tmp)
    _remove_orphans(path, suffix)
    try:
        yield tmp
        if tmp.is_dir() and path.is_dir():
            _remove(path)
        os.replace(tmp, path)
    finally:
        _remove(tmp)


def _remove_orphans(path: Path, suffix: str) -> None:
    """Remove the temporary files of ``path`` left by killed processes (a killed ONNX export leaves a
    16 MB one); a live process's are left alone."""
    for tmp in path.parent.glob(f"{glob.escape(path.name)}.*.partial{glob.escape(suffix)}"):
        pid_text = tmp.name[len(path.name) + 1 : -len(f".partial{suffix}")]
        if not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        try:
            os.kill(int(pid_text), 0)
        except ProcessLookupError:
            _remove(tmp)
        except PermissionError:  # alive, another user's
            pass


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_copy(src: str | Path, dest: str | Path) -> None:
    """Copy ``src`` to ``dest`` atomically."""
    with atomic_path(dest) as tmp:
        shutil.copyfile(src, tmp)


class LinkedFileError(OSError):
    """A file pvr-gym appends to in place is a link: writing would change the file it points at."""


def open_unlinked(path: str | Path, flags: int, mode: int = 0o644) -> int:
    """``os.open`` for a file written in place (a results log, a lock), refusing links of both kinds: a
    symbolic link (``O_NOFOLLOW``) and a hard link (more than one name for the file). Either would let
    someone who can write the results folder point pvr-gym's writes at a file outside it.

    Example:
        >>> fd = open_unlinked(Path("results/quick/results.jsonl"), os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    """
    import stat

    path = Path(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW, mode)
    except OSError as exc:
        if path.is_symlink():
            raise LinkedFileError(
                f"{path} is a symbolic link (to {os.readlink(path)}); pvr-gym never writes through one. "
                "Remove it and run again"
            ) from None
        raise exc
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink > 1:
        os.close(fd)
        what = (
            "not a regular file" if not stat.S_ISREG(st.st_mode) else f"a hard link ({st.st_nlink} names for one file)"
        )
        raise LinkedFileError(
            f"{path} is {what}; pvr-gym writes it in place, which would change the linked file too. "
            "Remove it (a resumed run keeps its records in the other files) and run again"
        )
    return fd
