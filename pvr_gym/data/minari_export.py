"""Demo sets as Minari datasets, the format Gymnasium's ecosystem shares offline data in.

:func:`export_minari` writes a demo set as a `Minari <https://minari.farama.org>`_ dataset whose
observations are what an env gives a policy, in one of two forms:

* **pixels** (``pvr=None``): the pixel env's ``{"image", "proprio"}``, lossless (no JPEG), for
  learning from frames with your own encoder;
* **features** (``pvr="efficientnet-lite2"``, ``temporal="te"``, ...): the ``PVR-<Task>[-TE]-v0``
  env's observation (``proprio``, ``pvr``, ``te``, ...), built by the same
  :class:`~pvr_gym.pvr_env.observation.ObservationBuilder` the env and BC use, from the verified feature cache.

Rewards, terminations and truncations are the env's: each episode's actions are replayed from its
seed without rendering (:meth:`~pvr_gym.envs.pixel_env.MetaWorldPixelEnv.replay`), and the replayed
states must equal the stored ones bitwise, or the export stops (a demo set from another MetaWorld or
MuJoCo would otherwise get rewards of other physics). Each episode keeps its reset seed (Minari's
episode metadata: ``dataset.storage.get_episode_metadata([i])``), and the dataset records the env spec, so ``dataset.recover_environment()``
rebuilds the env the data came from (camera, size, render profile, PVR and temporal input).

A Minari dataset names its env by an entry point, and ``minari.load_dataset`` builds it, so a dataset
someone sends can run any importable function (``"entry_point": "os:system"``). :func:`load_minari` reads
the dataset's metadata first and opens only a dataset whose env is one this package registers.

Examples:
    >>> ds = export_minari(demos, "pvr-gym/BinPicking-TE-v0", pvr="efficientnet-lite2", temporal="te")
    >>> ds = load_minari("pvr-gym/BinPicking-TE-v0")     # elsewhere; MINARI_DATASETS_PATH
    >>> env = ds.recover_environment()
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from pvr_gym.pvr_env.config import PVREnvConfig

from .demos import DemoSet, package_versions

__all__ = ["env_spec_for", "export_minari", "load_minari"]

PIXEL_ENTRY_POINT = "pvr_gym.envs.pixel_env:MetaWorldPixelEnv"


class UntrustedDatasetError(ValueError):
    """A Minari dataset whose env is not one pvr-gym registers: opening it could run its entry point."""


def dataset_env_problems(metadata: dict[str, Any]) -> list[str]:
    """Why the env a dataset's metadata names is not one of pvr-gym's (empty: it is). Its id must be a
    registered ``PVR-*`` id with that id's own entry point (or the pixel env's id and entry point), and it
    may carry no wrappers and no vector entry point of its own."""
    import json

    from pvr_gym.pvr_env.registration import register_envs

    raw = metadata.get("env_spec")
    if raw is None:
        return []  # no env at all: nothing to build, Minari uses the stored spaces
    try:
        spec = json.loads(raw) if isinstance(raw, str) else None
    except ValueError:
        spec = None
    if not isinstance(spec, dict):
        return [f"env_spec is not a JSON object: {str(raw)[:80]!r}"]
    env_id, entry = spec.get("id"), spec.get("entry_point")
    problems = []
    register_envs()
    if isinstance(env_id, str) and env_id.startswith("pvr_gym/Pixels-"):
        if entry != PIXEL_ENTRY_POINT:
            problems.append(f"env {env_id!r} has entry point {entry!r}, not {PIXEL_ENTRY_POINT!r}")
    elif isinstance(env_id, str) and env_id.startswith("PVR-") and env_id in gym.registry:
        own = gym.registry[env_id].entry_point
        if entry != own:
            problems.append(f"env {env_id!r} has entry point {entry!r}, but pvr-gym registers it as {own!r}")
    else:
        problems.append(
            f"env {env_id!r} is not an env pvr-gym registers (PVR-<Task>...-v0 or pvr_gym/Pixels-<Task>-v0)"
        )
    if spec.get("additional_wrappers"):
        problems.append(f"env {env_id!r} adds wrappers {[w.get('entry_point') for w in spec['additional_wrappers']]}")
    if spec.get("vector_entry_point") not in (
        None,
        "",
        getattr(gym.registry.get(str(env_id)), "vector_entry_point", None),
    ):
        problems.append(f"env {env_id!r} names its own vector entry point {spec['vector_entry_point']!r}")
    return problems


def load_minari(dataset_id: str):
    """``minari.load_dataset(dataset_id)``, only after checking that the env its metadata names is one of
    pvr-gym's (:func:`dataset_env_problems`); raises :class:`UntrustedDatasetError` naming what it found,
    before anything of the dataset is imported or built."""
    from pathlib import Path

    import minari
    from minari.dataset.minari_storage import MinariStorage
    from minari.storage.local import get_dataset_path

    data = Path(get_dataset_path(dataset_id)) / "data"
    metadata = MinariStorage.read_raw_metadata(data)
    problems = dataset_env_problems(metadata)
    if problems:
        raise UntrustedDatasetError(
            f"{dataset_id}: not opened, since opening builds its env: "
            + "; ".join(problems)
            + ". Open it with minari.load_dataset only if you trust whoever made it"
        )
    return minari.load_dataset(dataset_id)


def _pixel_kwargs(demos: DemoSet) -> dict[str, Any]:
    c = demos.config
    return {
        "task": c["task"],
        "camera": c["camera"],
        "image_size": c["image_size"],
        "horizon": c["horizon"],
        "render_profile": c["render_profile"],
    }


def env_spec_for(
    demos: DemoSet, pvr: str | None = None, temporal: str = "none", **options: Any
) -> gym.envs.registration.EnvSpec:
    """The env the dataset's observations are from: the pixel env (``pvr=None``) or the registered
    ``PVR-<Task>[...]-v0`` env with the demos' camera, size, horizon and render profile."""
    from pvr_gym.pvr_env.registration import env_id, register_envs

    task = demos.config["task"]
    if pvr is None:
        return gym.envs.registration.EnvSpec(
            id=f"pvr_gym/Pixels-{task}-v0",
            entry_point="pvr_gym.envs.pixel_env:MetaWorldPixelEnv",
            kwargs=_pixel_kwargs(demos),
            max_episode_steps=None,
        )
    register_envs()
    spec = gym.spec(env_id(task, temporal))
    kwargs = {**spec.kwargs, **_pixel_kwargs(demos), "pvr": pvr, **options}
    PVREnvConfig.from_kwargs(**kwargs)  # an unknown option or value fails here, naming the valid ones
    return dataclasses.replace(spec, kwargs=kwargs)


def _observation_space_and_episodes(
    demos: DemoSet, spec, pvr: str | None, pixel_space: gym.spaces.Dict, say
) -> tuple[gym.spaces.Dict, Callable]:
    """The observation space and a function ``i -> observations of episode i`` (dict of ``[T+1, ...]``);
    ``pixel_space`` is the demos' pixel env's observation space."""
    if pvr is None:

        def pixels(i: int) -> dict[str, np.ndarray]:
            ep = demos.episode(i, ("frames", "proprio"))
            return {"image": ep["frames"], "proprio": np.asarray(ep["proprio"], np.float32)}

        return pixel_space, pixels
    from pvr_gym.pvr_env.observation import ObservationBuilder

    from .. import encoders
    from .features import extract_features

    cfg = PVREnvConfig.from_kwargs(**spec.kwargs)
    enc = encoders.load(cfg.pvr, device=cfg.device, dtype=cfg.dtype, runtime=cfg.runtime)
    cache = extract_features(demos, enc, tokens=cfg.tokens, progress=say)
    builder = ObservationBuilder.for_encoder(cfg, enc, base_spaces=pixel_space.spaces)

    def observations(i: int) -> dict[str, np.ndarray]:
        rows = cache.episode_slice(i)
        proprio = demos.episode(i, ("proprio",))["proprio"]
        tokens = None
        if cache.tokens is not None and cfg.tokens:
            tokens = encoders.arrange_tokens(np.asarray(cache.tokens[rows], np.float32), cfg.token_layout)
        return builder.episode(np.asarray(cache.global_[rows], np.float32), proprio, tokens)

    return builder.observation_space, observations


def export_minari(
    demos: DemoSet,
    dataset_id: str,
    pvr: str | None = None,
    temporal: str = "none",
    progress: Callable[[str], None] | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    **options: Any,
):
    """Write ``demos`` as the Minari dataset ``dataset_id`` (under ``$MINARI_DATASETS_PATH``, default
    ``~/.minari/datasets``) and return it (a ``minari.MinariDataset``). See the module docstring.

    ``author``, ``author_email`` and ``code_permalink`` go into the dataset's metadata (Minari warns
    when the last two are missing). ``options`` are further :class:`~pvr_gym.pvr_env.config.PVREnvConfig` fields
    of the features env (``tokens=True``, ``te_frequencies``, ...). An existing dataset of that id is not overwritten
    (Minari refuses; delete it with ``minari delete <id>``).
    """
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise ImportError(
            "the Minari export needs minari: pip install 'pvr-gym[minari]' (or 'minari[hdf5]>=0.5.4')"
        ) from None
    from ..envs.pixel_env import MetaWorldPixelEnv

    say = progress or (lambda _m: None)
    spec = env_spec_for(demos, pvr, temporal, **options)
    physics = MetaWorldPixelEnv(**_pixel_kwargs(demos), render_mode=None)  # replays; its space is the pixels'
    space, observations = _observation_space_and_episodes(demos, spec, pvr, physics.observation_space, say)
    buffers = []
    for i in range(len(demos)):
        ep = demos.episode(i, ("actions", "states", "seed"))
        seed = int(ep["seed"])
        replay = physics.replay(seed, ep["actions"])
        if not np.array_equal(replay["states"], ep["states"]):
            worst = float(np.abs(replay["states"] - ep["states"]).max())
            raise ValueError(
                f"episode {i} (seed {seed}) of {demos.folder} does not replay: its states differ by up to {worst:g} "
                f"from this install's physics (collected with {demos.manifest.get('versions', {})}); "
                "collect the demos again with this install"
            )
        obs = observations(i)
        # Demos stop at the first success (`stop="success"`), before the horizon and, in an env that does
        # not terminate on success, before the env would end the episode: a cut from outside the task,
        # which Gymnasium calls a truncation.
        truncated = replay["truncated"].copy()
        if not (replay["terminated"][-1] or truncated[-1]):
            truncated[-1] = True
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=seed,
                observations=obs,
                actions=np.asarray(ep["actions"], np.float32),
                rewards=replay["rewards"].tolist(),
                terminations=replay["terminated"].tolist(),
                truncations=truncated.tolist(),
                infos={"success": np.concatenate([[False], replay["success"]])},
            )
        )
        say(f"episode {i + 1}/{len(demos)}: {len(ep['actions'])} steps, return {replay['rewards'].sum():.1f}")
    physics.close()
    versions = package_versions()
    return minari.create_dataset_from_buffers(
        dataset_id=dataset_id,
        buffer=buffers,
        env=spec,
        eval_env=spec,
        algorithm_name="MetaWorld scripted expert (pvr-gym demos; successful episodes only)",
        author=author or "pvr-gym demos",
        author_email=author_email,
        code_permalink=code_permalink,
        observation_space=space,
        action_space=gym.spaces.Box(-1.0, 1.0, (4,), np.float32),
        description=(
            f"{len(demos)} scripted-expert demos of MetaWorld v3 {demos.config['task']} "
            f"({demos.config['camera']}, {demos.config['image_size']} px, {demos.config['render_profile']} profile), "
            + (f"observations: {pvr} features through {spec.id}" if pvr else "observations: frames and proprio")
            + f"; demo set {demos.content_hash[:12]}"
        ),
        requirements=[f"{k}=={v}" for k, v in versions.items() if k in ("metaworld", "mujoco", "pvr-gym")],
        jpeg_encoding=False,
    )
