"""Scripted-expert demonstrations: collected once, stored losslessly, resumable, verifiable.

Layout of a demo set (one folder per task, camera, resolution and render profile)::

    <root>/<Task>/<camera>-<size>px-<profile>/
        manifest.json            config, package versions, every attempted seed, kept episodes + sha256
        episode-00000.npz        frames uint8 [T+1, H, W, 3], actions [T, 4], proprio [T+1, 4],
                                 states [T+1, 39], success [T] (a compressed .npz: lossless)

Demo episodes use reset seeds ``DEMO_SEED_BASE + i``; evaluation uses seeds below
``DEMO_SEED_BASE``, so evaluation starts never coincide with demonstration starts. Failed expert
episodes are dropped, counted and replaced. Re-running continues where it stopped: finished episodes
are verified by hash and kept, a missing or corrupt file is collected again, nothing is duplicated.

Examples:
    >>> demos = collect_demos("BinPicking", n=25)           # or `pvr-gym demos collect --task BinPicking --n 25`
    >>> len(demos), demos.episode(0)["frames"].shape
    (25, (110, 224, 224, 3))
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import json
import os
import platform
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, atomic_write_text
from ..defaults import DEFAULT_RENDER_PROFILE
from ..hashing import content_key
from ..seeds import DEMO_SEED_BASE

MANIFEST_VERSION = 1
STOP_MODES = ("success", "horizon")


RECORDED_PACKAGES = (
    "pvr-gym", "metaworld", "mujoco", "gymnasium", "numpy", "torch", "timm", "stable-baselines3",
    "onnxruntime", "opencv-python-headless",
)  # fmt: skip


def package_versions() -> dict[str, str]:
    """The versions a record names: Python, the packages that decide its outcomes, and ``lock``, the lock
    this environment was installed from (``cpu:<sha256>``; ``none`` outside it: :mod:`pvr_gym.lockfile`).
    Comparisons use the keys a record has, so records made before a key was added still compare."""
    from importlib import metadata

    from ..lockfile import lock_status

    out = {"python": platform.python_version()}
    for name in RECORDED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    out["lock"] = lock_status().label
    return out


def _sha256(path: Path) -> str:
    # The weights' hasher, memoised by path, size and mtime: every benchmark job verifies its demo set,
    # and re-reading every episode file each time would dominate short jobs.
    from ..files import sha256_file

    return sha256_file(path)


def _atomic_write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=1))


def default_root() -> Path:
    from ..files import pvr_gym_home

    return pvr_gym_home() / "demos"


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """What makes a demo set: everything that changes its frames or its length."""

    task: str
    camera: str
    image_size: int
    render_profile: str
    horizon: int
    stop: str = "success"

    def folder(self, root: Path) -> Path:
        return root / self.task / f"{self.camera}-{self.image_size}px-{self.render_profile}-{self.stop}"


class DemoSet:
    """A folder of demo episodes with its manifest (see module docstring)."""

    def __init__(self, folder: Path, manifest: dict):
        self.folder = Path(folder)
        self.manifest = manifest

    def __len__(self) -> int:
        return len(self.manifest["episodes"])

    @property
    def config(self) -> dict:
        return self.manifest["config"]

    @property
    def content_hash(self) -> str:
        """A hash of the config and every episode file: the feature cache is keyed by it."""
        return content_key([self.config, [e["sha256"] for e in self.manifest["episodes"]]])

    def episode(self, i: int, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Episode ``i``'s arrays; ``keys`` reads only those (training needs no frames, and
        decompressing them is most of the read)."""
        entry = self.manifest["episodes"][i]
        with np.load(self.folder / entry["file"]) as data:
            return {k: data[k] for k in (data.files if keys is None else keys)}

    def episodes(self, keys: tuple[str, ...] | None = None):
        for i in range(len(self)):
            yield self.episode(i, keys)

    def to_trajectories(self) -> list:
        """The demos as ``imitation`` trajectories (Dict observations: image + proprio)."""
        from imitation.data.types import DictObs, Trajectory

        return [
            Trajectory(
                obs=DictObs({"image": ep["frames"], "proprio": ep["proprio"]}),
                acts=ep["actions"],
                infos=None,
                terminal=True,
            )
            for ep in self.episodes()
        ]


def _verify(folder: Path, entry: dict) -> bool:
    path = folder / entry["file"]
    return path.is_file() and _sha256(path) == entry["sha256"]


def load_demo_set(folder: str | Path, verify: bool = True) -> DemoSet:
    """Open a demo set; with ``verify`` every episode file is checked against its recorded sha256."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no demo set at {folder} (collect it with `pvr-gym demos collect`)") from None
    except ValueError as exc:
        raise ValueError(f"{folder / 'manifest.json'} is not valid JSON ({exc}); delete it and collect again") from None
    if verify:
        bad = [e["file"] for e in manifest["episodes"] if not _verify(folder, e)]
        if bad:
            raise ValueError(f"demo files missing or corrupt in {folder}: {bad}; rerun collection to repair them")
    return DemoSet(folder, manifest)


def _record_episode(env, policy, seed: int, stop: str) -> dict[str, np.ndarray] | None:
    obs, info = env.reset(seed=seed)
    frames, proprio, states = [obs["image"]], [obs["proprio"]], [info["state"]]
    actions, successes = [], []
    success_step = None
    for _ in range(env.horizon):
        action = np.clip(policy.get_action(info["state"]), -1, 1).astype(np.float32)
        obs, _, _, truncated, info = env.step(action)
        actions.append(action)
        successes.append(info["success"] > 0)
        frames.append(obs["image"])
        proprio.append(obs["proprio"])
        states.append(info["state"])
        if info["success"] and success_step is None:
            success_step = len(actions)
            if stop == "success":
                break
        if truncated:
            break
    if success_step is None:
        return None
    return {
        "frames": np.stack(frames),
        "actions": np.stack(actions),
        "proprio": np.stack(proprio),
        "states": np.stack(states),
        "success": np.array(successes),
        "seed": np.array(seed),
        "success_step": np.array(success_step),
    }


def write_episode(path: str | Path, episode: dict[str, np.ndarray]) -> None:
    """Write an episode as ``np.savez_compressed`` does (``np.load`` reads it), at zlib level 1:
    2.5x faster than its level 6 for ~8% more bytes (compression was a fifth of collection time)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for key, value in episode.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


def _episode_file(seed: int) -> str:
    return f"episode-{seed - DEMO_SEED_BASE:05d}.npz"


def _attempt(env, policy, folder: Path, seed: int, stop: str) -> dict[str, Any] | None:
    """One expert episode from ``seed``: written to its file when it succeeds (its manifest entry is
    returned), None when the expert failed."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Constant.*may be too high")
        episode = _record_episode(env, policy, seed, stop)
    if episode is None:
        return None
    name = _episode_file(seed)
    with atomic_path(folder / name, suffix=".npz") as tmp:
        write_episode(tmp, episode)
    return {
        "file": name,
        "seed": seed,
        "steps": int(len(episode["actions"])),
        "success_step": int(episode["success_step"]),
        "sha256": _sha256(folder / name),
    }


def _collection_workers(workers: int | None, missing: int) -> int:
    if workers is None:
        workers = min(os.cpu_count() or 1, 4)
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    return max(1, min(int(workers), missing))


class _SerialAttempts:
    """Expert episodes in this process, one at a time (run when its result is asked for)."""

    def __init__(self, env, policy, folder: Path, stop: str):
        self.env, self.policy, self.folder, self.stop = env, policy, folder, stop
        self.seed: int | None = None

    def room(self) -> bool:
        return self.seed is None

    def in_flight(self) -> int:
        return int(self.seed is not None)

    def submit(self, seed: int) -> None:
        self.seed = seed

    def next_result(self) -> tuple[int, dict | None]:
        seed, self.seed = self.seed, None
        if seed is None:
            raise RuntimeError("next_result() without a submitted attempt")
        return seed, _attempt(self.env, self.policy, self.folder, seed, self.stop)

    def close(self) -> None:
        self.env.close()  # a submitted seed was never run: nothing to undo


_WORKER: dict[str, Any] = {}  # a collection worker's env and expert


def _init_worker(task: str, pixel_kwargs: dict[str, Any]) -> None:
    from metaworld.policies import ENV_POLICY_MAP

    from ..envs.pixel_env import MetaWorldPixelEnv
    from ..envs.tasks import get_task

    spec = get_task(task)
    _WORKER["env"] = MetaWorldPixelEnv(spec, **pixel_kwargs)
    _WORKER["policy"] = ENV_POLICY_MAP[spec.env_name]()


def _worker_attempt(folder: str, seed: int, stop: str) -> tuple[int, dict | None]:
    return seed, _attempt(_WORKER["env"], _WORKER["policy"], Path(folder), seed, stop)


class _ParallelAttempts:
    """Expert episodes in ``workers`` processes (each its own env and GL context), at most one per
    worker in flight, their results taken in submission (seed) order."""

    def __init__(self, workers: int, task: str, pixel_kwargs: dict[str, Any], folder: Path, stop: str):
        import multiprocessing

        from pvr_gym.pvr_env.vector import default_context, workers_without_main

        self.workers, self.folder, self.stop = workers, folder, stop
        self.pending: collections.deque = collections.deque()  # (seed, result), in seed order
        with workers_without_main():
            ctx = multiprocessing.get_context(default_context())
            self.pool = ctx.Pool(workers, initializer=_init_worker, initargs=(task, pixel_kwargs))

    def room(self) -> bool:
        return len(self.pending) < self.workers

    def in_flight(self) -> int:
        return len(self.pending)

    def submit(self, seed: int) -> None:
        self.pending.append((seed, self.pool.apply_async(_worker_attempt, (str(self.folder), seed, self.stop))))

    def next_result(self) -> tuple[int, dict | None]:
        return self.pending.popleft()[1].get()

    def close(self) -> None:
        """Stop the workers. Attempts still in flight (past the n-th success, or cut by an error or
        Ctrl-C) are not waited for: they are killed and their files, whole or partial, removed."""
        if not self.pending:
            self.pool.close()
            self.pool.join()
            return
        self.pool.terminate()
        self.pool.join()
        for seed, _ in self.pending:
            for path in self.folder.glob(f"{_episode_file(seed)}*"):  # the file and any .partial
                path.unlink(missing_ok=True)
        self.pending.clear()


def collect_demos(
    task: str,
    n: int = 25,
    camera: str | None = None,
    image_size: int | None = None,
    render_profile: str = DEFAULT_RENDER_PROFILE,
    horizon: int | None = None,
    stop: str = "success",
    root: str | Path | None = None,
    max_attempts: int | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
) -> DemoSet:
    """Collect (or complete) ``n`` successful scripted-expert demos; returns the verified set.

    Args:
        task: display or MetaWorld name.
        n: successful episodes wanted (failures are dropped, counted and replaced).
        stop: ``success`` (end at the first success) or ``horizon`` (record the full horizon).
        root: demo root folder (default ``$PVR_GYM_HOME/demos``).
        max_attempts: give up after this many expert episodes (default ``4 * n``).
        workers: render processes (default: one per CPU core, at most 4). The kept set is the
            first ``n`` successful seeds whatever the number: attempts are consumed in seed order.
    """
    from metaworld.policies import ENV_POLICY_MAP

    from ..envs.pixel_env import MetaWorldPixelEnv
    from ..envs.tasks import get_task

    if stop not in STOP_MODES:
        raise ValueError(f"unknown stop mode {stop!r}; valid: {', '.join(STOP_MODES)}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    spec = get_task(task)
    env = MetaWorldPixelEnv(spec, camera=camera, image_size=image_size, horizon=horizon, render_profile=render_profile)
    cfg = DemoConfig(spec.display_name, env.camera, env.height, env.render_profile.name, env.horizon, stop)
    folder = cfg.folder(Path(root) if root else default_root())
    folder.mkdir(parents=True, exist_ok=True)
    manifest_path = folder / "manifest.json"
    config = dataclasses.asdict(cfg) | {"seed_base": DEMO_SEED_BASE, "manifest_version": MANIFEST_VERSION}
    manifest: dict[str, Any] = {"config": config, "versions": package_versions(), "episodes": [], "attempted": {}}
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except ValueError:
            old = None
            warnings.warn(f"{manifest_path} was corrupt; verifying episode files again", stacklevel=2)
        if old is not None:
            if old.get("config") != config:
                raise ValueError(
                    f"{folder} holds demos made with {old.get('config')}, not {config}; use another --root"
                )
            manifest["attempted"] = old.get("attempted", {})
            for entry in old.get("episodes", []):
                if _verify(folder, entry):
                    manifest["episodes"].append(entry)
                else:  # collect that seed again
                    manifest["attempted"].pop(str(entry["seed"]), None)
    say = progress or (lambda _m: None)
    max_attempts = max_attempts or 4 * n
    kept = {e["seed"] for e in manifest["episodes"]}
    candidates = (
        seed
        for seed in itertools.count(DEMO_SEED_BASE)
        if seed not in kept and manifest["attempted"].get(str(seed)) != "failed"
    )  # skipped: done before (kept and verified, or a known expert failure)
    workers = _collection_workers(workers, n - len(kept))
    pixel_kwargs = dict(camera=env.camera, image_size=env.height, horizon=env.horizon, render_profile=render_profile)
    attempts: _ParallelAttempts | _SerialAttempts
    if workers > 1:
        env.close()
        attempts = _ParallelAttempts(workers, spec.display_name, pixel_kwargs, folder, stop)
    else:
        attempts = _SerialAttempts(env, ENV_POLICY_MAP[spec.env_name](), folder, stop)
    try:
        while len(manifest["episodes"]) < n:
            while attempts.room() and len(manifest["attempted"]) + attempts.in_flight() < max_attempts:
                attempts.submit(next(candidates))
            if not attempts.in_flight():
                raise RuntimeError(
                    f"only {len(manifest['episodes'])} of {n} expert episodes succeeded after {max_attempts} attempts"
                )
            seed, entry = attempts.next_result()  # in seed order, whatever finishes first
            if entry is None:
                manifest["attempted"][str(seed)] = "failed"
                say(f"seed {seed}: expert failed, dropped")
            else:
                manifest["episodes"].append(entry)
                manifest["attempted"][str(seed)] = "kept"
                kept.add(seed)
                say(f"seed {seed}: kept ({entry['steps']} steps, success at {entry['success_step']})")
            manifest["dropped"] = sum(v == "failed" for v in manifest["attempted"].values())
            _atomic_write_json(manifest_path, manifest)
    finally:
        attempts.close()  # drops attempts still in flight: a serial collection would not have made them
    manifest["episodes"].sort(key=lambda e: e["seed"])
    manifest["dropped"] = sum(v == "failed" for v in manifest["attempted"].values())
    _atomic_write_json(manifest_path, manifest)
    return DemoSet(folder, {**manifest, "episodes": manifest["episodes"][:n]})
