"""The feature cache: PVR features of a demo set, computed once, verified, memory-mapped.

Keyed by (encoder name, weights sha256, dtype, runtime, tokens or not, demo set content hash -- which covers
task, camera, resolution, render profile and every episode file). Stored as float16 ``.npy`` files
(opened with ``mmap_mode="r"``, so ViT-B tokens never have to fit in memory) with an index that records
their shapes and sha256. A truncated or corrupt file fails verification and the cache is rebuilt.

Tokens are stored as the encoder gives them, ``[frames, N, C]`` (one per cell or patch). The
``channels`` layout (``[C, N]``) is a transpose applied where they are read (BC's
:class:`~pvr_gym.baselines.bc.FeatureTransitions`), so one cache serves both layouts and the key does
not name one: a second copy would only double the largest file.

Video PVRs (``encoder.frames = T > 1``) get one feature per step too: the clip of step t is the
episode's frames ``t-T+1 .. t`` with the first frame repeated before the start (:func:`step_clips`),
exactly the window the envs' frame history feeds the encoder.

Examples:
    >>> cache = extract_features(demos, encoders.load("efficientnet-lite2"), tokens=True)
    >>> cache.global_.shape, cache.tokens.shape          # [frames, 1280], [frames, 49, 1280]
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..hashing import content_key
from ..pvr_env.frames import encode_images
from .demos import DemoSet

CACHE_VERSION = 1


def cache_key(demos: DemoSet, encoder, tokens: bool) -> str:
    return content_key({**_identity(encoder, tokens), "demos": demos.content_hash}, length=24)


def _identity(encoder, tokens: bool) -> dict[str, Any]:
    """What makes two encoders' features different: the cache key's fields and the index's first ones."""
    return {
        "version": CACHE_VERSION,
        "pvr": encoder.name,
        "weights_sha256": encoder.weights_sha256,
        "dtype": encoder.dtype_name,
        "runtime": getattr(encoder, "runtime", "torch"),
        "tokens": bool(tokens),
    }


def _file_sha256(path: Path) -> str:
    from ..files import sha256_file

    return sha256_file(path)


class FeatureCache:
    """Verified, memory-mapped features of one demo set for one encoder (see module docstring)."""

    def __init__(self, folder: Path, index: dict):
        self.folder = folder
        self.index = index
        self.global_ = np.load(folder / "global.npy", mmap_mode="r")
        self.tokens = np.load(folder / "tokens.npy", mmap_mode="r") if index["tokens"] else None
        self.offsets = np.array(index["offsets"])

    def episode_slice(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    @classmethod
    def open(cls, folder: Path) -> FeatureCache | None:
        """The cache in ``folder`` if it is complete and every file matches its recorded hash, else None."""
        try:
            index = json.loads((folder / "index.json").read_text())
            if not index.get("complete"):
                return None
            for name, meta in index["files"].items():
                path = folder / name
                if not path.is_file() or path.stat().st_size != meta["bytes"] or _file_sha256(path) != meta["sha256"]:
                    return None
            return cls(folder, index)
        except (OSError, ValueError, KeyError):
            return None


def default_cache_root() -> Path:
    from ..files import pvr_gym_home

    return pvr_gym_home() / "features"


def find_cache(demos: DemoSet, encoder, tokens: bool, root: str | Path | None = None) -> FeatureCache | None:
    """A complete, verified cache for this request, if there is one (a token cache serves global-only requests)."""
    base = Path(root or default_cache_root())
    for with_tokens in (True,) if tokens else (False, True):
        cache = FeatureCache.open(base / cache_key(demos, encoder, with_tokens))
        if cache is not None:
            return cache
    return None


def extract_features(
    demos: DemoSet,
    encoder,
    tokens: bool = False,
    root: str | Path | None = None,
    batch: int = 32,
    progress: Callable[[str], None] | None = None,
) -> FeatureCache:
    """Return the cached features of ``demos`` for ``encoder``, computing them if missing or corrupt.
    ``batch`` counts frames (for a video PVR, clips of ``T`` frames: ``max(1, batch * 8 // T)`` at a time)."""
    cached = find_cache(demos, encoder, tokens, root)
    if cached is not None:
        return cached
    folder = Path(root or default_cache_root()) / cache_key(demos, encoder, tokens)
    say = progress or (lambda _m: None)
    if folder.exists():
        say(f"rebuilding {folder} (incomplete or corrupt)")
        shutil.rmtree(folder)
    with atomic_path(folder) as tmp:
        tmp.mkdir(parents=True)
        index = _write_cache(tmp, demos, encoder, tokens, batch, say)
    return FeatureCache(folder, index)


def step_clips(frames: np.ndarray, clip_frames: int, steps: slice) -> np.ndarray:
    """The clips ``[n, T, ...]`` of ``steps`` of an episode's ``frames``: step t sees frames
    ``t-T+1 .. t``, the first frame repeated before the start (as the envs' frame history does)."""
    t = np.arange(len(frames))[steps]
    idx = np.maximum(t[:, None] + np.arange(1 - clip_frames, 1)[None, :], 0)
    return frames[idx]


def _write_cache(tmp: Path, demos, encoder, tokens: bool, batch: int, say) -> dict:
    lengths = [e["steps"] + 1 for e in demos.manifest["episodes"]]
    total = int(sum(lengths))
    g = np.lib.format.open_memmap(tmp / "global.npy", mode="w+", dtype=np.float16, shape=(total, encoder.global_dim))
    t = None
    if tokens:
        t = np.lib.format.open_memmap(
            tmp / "tokens.npy", mode="w+", dtype=np.float16, shape=(total, encoder.num_tokens, encoder.token_dim)
        )
    start, pos, encode_s = time.perf_counter(), 0, 0.0
    clip = int(encoder.frames) if encoder.is_video else 1
    if clip > 1:  # a batch of clips holds T frames each: keep its memory near the image batch's
        batch = max(1, batch * 8 // clip)
    for i, episode in enumerate(demos.episodes()):
        frames = episode["frames"]
        for b in range(0, len(frames), batch):
            t0 = time.perf_counter()
            inputs = step_clips(frames, clip, slice(b, b + batch)) if clip > 1 else frames[b : b + batch]
            feats = encode_images(encoder, inputs, tokens)  # the envs' own call; tokens stored as cells
            encode_s += time.perf_counter() - t0
            n = len(feats["pvr"])
            g[pos : pos + n] = feats["pvr"]
            if t is not None:
                t[pos : pos + n] = feats["tokens"]
            pos += n
        say(f"episode {i + 1}/{len(demos)}: {pos} frames")
    elapsed = time.perf_counter() - start
    g.flush()
    del g
    if t is not None:
        t.flush()
        del t
    files = {}
    for name in ["global.npy"] + (["tokens.npy"] if tokens else []):
        path = tmp / name
        files[name] = {"bytes": path.stat().st_size, "sha256": _file_sha256(path)}
    index = {
        **_identity(encoder, tokens),
        "clip_frames": clip,
        "demos": str(demos.folder),
        "demos_hash": demos.content_hash,
        "offsets": np.cumsum([0, *lengths]).tolist(),
        "files": files,
        "frames": total,
        "extract_seconds": elapsed,
        "extract_img_per_s": total / elapsed,
        "encoder_img_per_s_during_extract": total / max(encode_s, 1e-9),
        "complete": True,
    }
    (tmp / "index.json").write_text(json.dumps(index, indent=1))
    return index
