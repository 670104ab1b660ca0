"""Finding and verifying PVR weight files, offline first.

Resolution order for a PVR's weights file (the first hit wins):

1. an explicit ``weights=`` path given to :func:`pvr_gym.encoders.load`;
2. ``$PVR_GYM_HOME/weights/<pvr>/<filename>`` (``PVR_GYM_HOME`` defaults to ``~/.cache/pvr_gym``),
   where ``pvr-gym pvr download`` and ``pvr-gym pvr import`` put files;
3. the Hugging Face hub cache (``$HF_HOME/hub`` or ``~/.cache/huggingface/hub``) and the torch hub
   cache (``$TORCH_HOME/hub/checkpoints`` or ``~/.cache/torch/hub/checkpoints``);
4. a file shipped inside an installed Python package (the offline default).

Every file is checked before it is loaded: its size where the registry knows it (a cheap early
error for a truncated download), then its sha256 against the registry where we know it, against the
hash prefix an upstream release publishes (mmcv style ``...-d7ce3ad0.pth``, or an md5 prefix), and
otherwise against the hash pinned locally when the file was first imported or downloaded (trust on
first use; import and download first check that the file is a checkpoint of the expected layout).
Only a verified file may be fully unpickled (see :func:`~.checkpoints.read_file`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from ..atomic import atomic_copy, atomic_write_text
from ..files import pvr_gym_home, sha256_file, sha256_stream  # noqa: F401  (re-exported: the old home of both)


class WeightsNotFoundError(FileNotFoundError):
    """The PVR's weights file is on none of the searched paths."""


class WeightsChecksumError(ValueError):
    """A weights file does not have the registry's sha256 (or size, or hash prefix)."""


class WeightsLayoutError(ValueError):
    """A file offered for import / download is not a checkpoint of the PVR's layout."""


VERIFIED_STATUSES = ("registered", "prefix", "pinned")  # integrity checked (what listings show)
# Only a full-file sha256 vouches for a file enough to unpickle it in full (pickles run code): the
# registry's, or the user's own pin made at import after a layout check. A 32-bit prefix does not
# (forging one takes ~2^32 hashes), so ``prefix`` files load with ``weights_only=True`` or not at all.
FULL_HASH_STATUSES = ("registered", "pinned")


@dataclasses.dataclass(frozen=True)
class WeightsSource:
    """Where a PVR's weights come from.

    Attributes:
        filename: the upstream file name (``original_r3m.pt``, ``dino_vitbase16_pretrain.pth``).
        sha256: hash of that file; None only for random-weight PVRs.
        urls: direct download URLs.
        hf_repo: ``owner/name`` on the Hugging Face hub that holds ``filename``.
        package_file: a callable returning the path of a copy shipped in an installed package.
        package: the pip package that ships it (named in errors).
        pip_options: options for installing ``package`` (``--no-deps`` where its pins clash).
        torch_hub: the torch hub entry (``repo:entry``) that downloads the same file, for reference.
        sha256_prefix: the leading hex digits of the sha256 that the upstream file name carries.
        md5_prefix: the leading hex digits of the md5 the upstream README publishes (MoCo).
        size: the file's size in bytes, where published.
        where: where to get the file by hand when there is no direct URL (named in errors).
        notes: known differences from upstream or caveats about the source (shown in the zoo table).
        hash_source: where the registered sha256 (or prefix) comes from, so a user can check it
            (``pvr-gym pvr sources``); required wherever a hash or prefix is registered.
    """

    filename: str
    sha256: str | None
    urls: tuple[str, ...] = ()
    hf_repo: str | None = None
    package_file: Callable[[], str] | None = None
    package: str | None = None
    pip_options: str = ""
    torch_hub: str | None = None
    sha256_prefix: str | None = None
    md5_prefix: str | None = None
    size: int | None = None
    where: str | None = None
    notes: str | None = None
    hash_source: str | None = None

    @property
    def hash_status(self) -> str:
        """How a file is verified: ``registered``, ``prefix`` or ``trust on first use``."""
        if self.sha256:
            return "registered"
        if self.sha256_prefix or self.md5_prefix:
            return "prefix"
        return "trust on first use"


def cache_path(pvr: str, filename: str) -> Path:
    """Where pvr-gym keeps a PVR's weights file."""
    return pvr_gym_home() / "weights" / pvr / filename


def _hub_candidates(source: WeightsSource) -> list[Path]:
    out = []
    torch_home = Path(os.environ.get("TORCH_HOME", Path.home() / ".cache" / "torch")).expanduser()
    out.append(torch_home / "hub" / "checkpoints" / source.filename)
    if source.hf_repo:
        hf_home = Path(os.environ.get("HF_HOME", Path.home() / ".cache" / "huggingface")).expanduser()
        repo_dir = hf_home / "hub" / ("models--" + source.hf_repo.replace("/", "--")) / "snapshots"
        if repo_dir.is_dir():
            out.extend(sorted(repo_dir.glob(f"*/{source.filename}")))
    return out


def candidate_paths(pvr: str, source: WeightsSource) -> list[Path]:
    """All places searched for ``pvr``'s weights, in resolution order (explicit path excluded)."""
    paths = [cache_path(pvr, source.filename), *_hub_candidates(source)]
    if source.package_file is not None:
        try:
            paths.append(Path(source.package_file()))
        except ImportError:
            pass
    return paths


@contextlib.contextmanager
def verified_snapshot(path: str | Path, chunk: int = 1 << 20) -> Iterator[tuple[Path, str]]:
    """A private copy of ``path`` and the sha256 of exactly its bytes, read in one pass.

    Hash-then-load from two opens is a race: a file swapped between the hash and the load would be
    loaded (and, were its hash trusted, unpickled) while the check reported the original. Loading the
    copy closes it: the copy lives in a fresh ``0700`` folder only this process knows, and its hash is of
    the bytes that were copied. The copy keeps the file's name (loaders may read its suffix) and is
    removed on exit.

    >>> with verified_snapshot("weights.pth") as (copy, sha):
    ...     state = torch.load(copy, weights_only=True)
    """
    src = Path(path)
    folder = Path(tempfile.mkdtemp(prefix="pvr-gym-weights-"))
    try:
        dest = folder / src.name
        h = hashlib.sha256()
        with open(src, "rb") as f, open(dest, "wb") as out:
            while block := f.read(chunk):
                h.update(block)
                out.write(block)
        yield dest, h.hexdigest()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def md5_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex md5 of a file (only for upstream releases that publish md5 prefixes)."""
    h = hashlib.md5(usedforsecurity=False)
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _pin_file(pvr: str) -> Path:
    return pvr_gym_home() / "weights" / pvr / "sha256-pins.json"


def read_pin(pvr: str, filename: str) -> str | None:
    try:
        return json.loads(_pin_file(pvr).read_text()).get(filename)
    except (OSError, ValueError):
        return None


def write_pin(pvr: str, filename: str, digest: str) -> None:
    path = _pin_file(pvr)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        pins = json.loads(path.read_text())
    except (OSError, ValueError):
        pins = {}
    pins[filename] = digest
    atomic_write_text(path, json.dumps(pins, indent=1))


def _mismatch(pvr: str, path, actual: str, expected: str, what: str, hash_name: str = "sha256") -> WeightsChecksumError:
    return WeightsChecksumError(
        f"weights for {pvr!r} at {path} have {hash_name} {actual}, but {what} {expected}. "
        "The file is corrupt, truncated or a different checkpoint. Delete it and download again "
        f"(`pvr-gym pvr download {pvr}`), or pass allow_custom_weights=True (CLI: --allow-custom-weights) "
        "to use it deliberately; results then record its hash as custom."
    )


def check(
    path: str | Path,
    source: WeightsSource,
    pvr: str,
    allow_mismatch: bool = False,
    digest: str | None = None,
    shown: str | Path | None = None,
) -> tuple[str, str]:
    """Verify a weights file; returns ``(sha256, status)``. ``digest``: the sha256 of ``path``'s bytes
    when the caller already has it (:func:`verified_snapshot`); ``shown``: the path error messages name
    (the user's file, not the private copy).

    status: ``registered`` (matches the registry's sha256), ``prefix`` (matches the sha256 / md5
    prefix upstream publishes), ``pinned`` (matches the local pin), ``unpinned`` (nothing to compare
    with yet) or ``custom`` (a mismatch accepted with ``allow_mismatch``).
    """
    where = shown if shown is not None else path
    if source.size is not None and not allow_mismatch:
        size = Path(path).stat().st_size
        if size != source.size:
            raise WeightsChecksumError(
                f"weights for {pvr!r} at {where} are {size:,} bytes, but the upstream file is {source.size:,} bytes "
                f"(truncated or a different file). Delete it and download again (`pvr-gym pvr download {pvr}`), "
                "or pass allow_custom_weights=True (CLI: --allow-custom-weights) to use it deliberately."
            )
    actual = digest if digest is not None else sha256_file(path)
    if source.sha256 is not None:
        if actual == source.sha256:
            return actual, "registered"
        if not allow_mismatch:
            raise _mismatch(pvr, where, actual, source.sha256, "the registry expects")
        return actual, "custom"
    if source.sha256_prefix is not None or source.md5_prefix is not None:
        want: str
        if source.sha256_prefix is not None:
            have, want, hash_name = actual, source.sha256_prefix, "sha256"
        else:
            have, want, hash_name = md5_file(path), str(source.md5_prefix), "md5"
        if have.startswith(want):
            # Imported after a layout check: the user's pin of the full hash (the stronger statement).
            return actual, "pinned" if read_pin(pvr, source.filename) == actual else "prefix"
        if not allow_mismatch:
            raise _mismatch(pvr, where, have, f"{want}...", f"upstream publishes the {hash_name} prefix", hash_name)
        return actual, "custom"
    pin = read_pin(pvr, source.filename)
    if pin is None:
        return actual, "unpinned"
    if actual == pin:
        return actual, "pinned"
    if not allow_mismatch:
        raise _mismatch(pvr, where, actual, pin, "it was pinned locally at import/download as")
    return actual, "custom"


def import_file(
    pvr: str, source: WeightsSource, src: str | Path, verify: Callable[[Path], None] | None = None
) -> tuple[Path, str, str]:
    """Copy a file the user has into the cache, verified first; never a half-written file there.

    A file with a registered hash or prefix must match it. Unless its full sha256 is registered,
    ``verify(path)`` must accept the file (it raises :class:`WeightsLayoutError` for a file that is not
    a checkpoint of the PVR's layout) before the file is copied and its full hash pinned; a prefix match
    alone never skips that check.
    """

    src = Path(src).expanduser()
    if not src.is_file():
        raise WeightsNotFoundError(f"no such file: {src}")
    # One read: the hash, the layout check and the cached copy are all of the same bytes, so a file
    # swapped while it is imported cannot be pinned (or later loaded) in place of the one checked.
    dest = cache_path(pvr, source.filename)
    with verified_snapshot(src) as (snapshot, digest):
        digest, status = check(snapshot, source, pvr, digest=digest, shown=src)
        if status != "registered" and verify is not None:
            verify(snapshot)
        atomic_copy(snapshot, dest)
    if status in ("unpinned", "prefix"):
        write_pin(pvr, source.filename, digest)
        status = "pinned"
    return dest, digest, status


def download(
    pvr: str, source: WeightsSource, timeout: float = 60.0, verify: Callable[[Path], None] | None = None
) -> tuple[Path, str, str]:
    """Fetch the weights (URLs, then the Hugging Face repo), verify (see :func:`import_file`), then
    move into the cache."""
    import tempfile
    import urllib.request

    dest = cache_path(pvr, source.filename)
    dest.parent.mkdir(parents=True, exist_ok=True)
    errors = []
    for url in source.urls:
        fd, tmp_name = tempfile.mkstemp(dir=dest.parent, suffix=".partial")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "wb") as out, urllib.request.urlopen(url, timeout=timeout) as response:
                while block := response.read(1 << 20):
                    out.write(block)
            return import_file(pvr, source, tmp, verify)
        except Exception as exc:  # network errors, checksum errors: try the next source
            errors.append(f"{url}: {exc}")
        finally:
            tmp.unlink(missing_ok=True)
    if source.hf_repo:
        try:
            from huggingface_hub import hf_hub_download

            return import_file(pvr, source, hf_hub_download(source.hf_repo, source.filename), verify)
        except Exception as exc:
            errors.append(f"hf://{source.hf_repo}/{source.filename}: {exc}")
    if not errors:
        errors.append("no download source is known for this file")
    raise WeightsNotFoundError(
        f"could not download weights for {pvr!r}:\n  "
        + "\n  ".join(errors)
        + "\n"
        + missing_weights_message(pvr, source, [])
    )


def missing_weights_message(pvr: str, source: WeightsSource, searched: list[Path]) -> str:
    lines = [f"no weights found for PVR {pvr!r} (file {source.filename!r})." + (" Searched:" if searched else "")]
    lines += [f"  {p}" for p in searched]
    lines.append("Get the file on a machine with internet access:")
    if source.package:
        lines.append(f"  pip install {source.pip_options + ' ' if source.pip_options else ''}{source.package}")
    if source.where:
        lines.append(f"  download {source.filename!r} from {source.where}")
    if source.notes:
        lines.append(f"  note: {source.notes}")
    if source.torch_hub:
        lines.append(f"  (torch hub entry {source.torch_hub} downloads the same file)")
    if source.urls or source.hf_repo:
        lines.append(f"  pvr-gym pvr download {pvr}")
        for url in source.urls:
            lines.append(f"  (or fetch {url})")
        if source.hf_repo:
            lines.append(f"  (or from the Hugging Face repo {source.hf_repo}, file {source.filename})")
    lines.append(f"then, if you fetched it by hand: pvr-gym pvr import {pvr} /path/to/{source.filename}")
    lines.append(f"or pass weights='/path/to/{source.filename}' to encoders.load / gym.make(..., pvr_weights=...).")
    return "\n".join(lines)


def resolve(pvr: str, source: WeightsSource, explicit: str | Path | None = None) -> Path:
    """Find ``pvr``'s weights file (see module docstring for the order); raise with instructions if missing."""
    if explicit is not None:
        path = Path(explicit).expanduser()
        if not path.is_file():
            raise WeightsNotFoundError(f"weights file for {pvr!r} given explicitly does not exist: {path}")
        return path
    searched = candidate_paths(pvr, source)
    for path in searched:
        if path.is_file():
            return path
    raise WeightsNotFoundError(missing_weights_message(pvr, source, searched))
