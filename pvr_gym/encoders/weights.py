"""Finding and verifying PVR weight files, offline first.

Resolution order for a PVR's weights file (the first hit wins):

1. an explicit ``weights=`` path given to :func:`pvr_gym.encoders.load`;
2. ``$PVR_GYM_HOME/weights/<pvr>/<filename>`` (``PVR_GYM_HOME`` defaults to ``~/.cache/pvr_gym``),
   where ``pvr-gym pvr download`` and ``pvr-gym pvr import`` put files;
3. the Hugging Face hub cache (``$HF_HOME/hub`` or ``~/.cache/huggingface/hub``) and the torch hub
   cache (``$TORCH_HOME/hub/checkpoints`` or ``~/.cache/torch/hub/checkpoints``);
4. a file shipped inside an installed Python package (the offline default).

Every file is checked against the registry's sha256 before it is loaded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path


class WeightsNotFoundError(FileNotFoundError):
    """The PVR's weights file is on none of the searched paths."""


class WeightsChecksumError(ValueError):
    """A weights file does not have the registry's sha256."""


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
    """

    filename: str
    sha256: str | None
    urls: tuple[str, ...] = ()
    hf_repo: str | None = None
    package_file: Callable[[], str] | None = None
    package: str | None = None


def pvr_gym_home() -> Path:
    """``$PVR_GYM_HOME`` or ``~/.cache/pvr_gym``."""
    return Path(os.environ.get("PVR_GYM_HOME", Path.home() / ".cache" / "pvr_gym")).expanduser()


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


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, memoised in a sidecar keyed by size and mtime (big checkpoints)."""
    path = Path(path)
    st = path.stat()
    key = f"{path.resolve()}:{st.st_size}:{st.st_mtime_ns}"
    memo_file = pvr_gym_home() / "sha256-memo.json"
    try:
        memo = json.loads(memo_file.read_text())
    except (OSError, ValueError):
        memo = {}
    if key in memo:
        return memo[key]
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    digest = h.hexdigest()
    memo[key] = digest
    try:
        memo_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo_file.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(memo))
        os.replace(tmp, memo_file)
    except OSError:
        pass  # read-only home: hashing again next time is fine
    return digest


def verify(path: str | Path, expected: str | None, pvr: str, allow_mismatch: bool = False) -> str:
    """Return the file's sha256; raise :class:`WeightsChecksumError` if it differs from ``expected``.

    ``allow_mismatch=True`` accepts deliberate custom weights (the real hash is returned and
    recorded in results so nobody mistakes them for the registered ones).
    """
    actual = sha256_file(path)
    if expected is not None and actual != expected and not allow_mismatch:
        raise WeightsChecksumError(
            f"weights for {pvr!r} at {path} have sha256 {actual}, but the registry expects {expected}. "
            "The file is corrupt, truncated or a different checkpoint. Delete it and download again "
            f"(`pvr-gym pvr download {pvr}`), or pass allow_custom_weights=True (CLI: --allow-custom-weights) "
            "to use it deliberately; results then record its hash as custom."
        )
    return actual


def missing_weights_message(pvr: str, source: WeightsSource, searched: list[Path]) -> str:
    lines = [f"no weights found for PVR {pvr!r} (file {source.filename!r}). Searched:"]
    lines += [f"  {p}" for p in searched]
    lines.append("Get the file on a machine with internet access:")
    if source.package:
        lines.append(f"  pip install {source.package}")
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
