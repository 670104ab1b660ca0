"""Batched PVR vector envs: sub-envs render in worker processes, one encoder forward per step.

:class:`PVRVectorEnv` is a Gymnasium ``VectorEnv`` (what ``gym.make_vec("PVR-...")`` returns);
:class:`PVRSB3VecEnv` is the same pipeline as a stable-baselines3 ``VecEnv``. In both, each
sub-env is a :class:`~pvr_gym.envs.MetaWorldPixelEnv` in its own process (its own GL context),
the encoder lives once in the main process, and the observation equals the single env's
(``gym.make`` with the same id, options and seeds).

Seeds follow Gymnasium: ``reset(seed=s)`` gives sub-env i the seed ``s + i``; autoresets continue
each sub-env's seeded sequence of starts.

Examples:
    >>> vec = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=4)
    >>> obs, info = vec.reset(seed=0)
    >>> obs["pvr"].shape, obs["te"].shape
    ((4, 1280), (4, 8))
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import sys
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode
from gymnasium.vector.utils import batch_space

from pvr_gym.envs.pixel_env import make_pixel_env
from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.frames import FrameEncoder
from pvr_gym.pvr_env.observation import ObservationBuilder


class FeaturePipeline(FrameEncoder):
    """Batched encoding for the vector envs: frames -> features (:class:`~pvr_gym.pvr_env.frames.FrameEncoder`),
    then the shared :class:`~pvr_gym.pvr_env.observation.ObservationBuilder` (the single env's, with
    ``num_envs`` streams)."""

    def __init__(self, cfg: PVREnvConfig, encoder, num_envs: int, pixel_space: spaces.Dict):
        super().__init__(encoder, cfg.tokens, num_envs, pixel_space["image"].shape, cfg.token_layout)
        self.cfg = cfg
        self.builder = ObservationBuilder.for_encoder(cfg, encoder, pixel_space.spaces)
        self.stream = self.builder.stream(num_envs)
        self.single_observation_space = self.builder.observation_space

    @property
    def t(self) -> np.ndarray:
        return self.stream.t

    def observe(self, feats: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return self.stream.observe(feats)

    def reset(self, feats: dict[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        self.stream.reset(feats, mask)

    def advance(self, feats: dict[str, np.ndarray], mask: np.ndarray) -> None:
        self.stream.advance(feats, mask)


def render_devices_for(spec: str | list[int] | tuple[int, ...] | None, num_envs: int) -> list[int | None]:
    """The EGL device of each render worker (None: MuJoCo's default choice).

    ``spec``: ``None`` or ``"auto"`` spreads the workers round-robin over the visible CUDA GPUs when
    there are several, ``MUJOCO_GL=egl`` and ``MUJOCO_EGL_DEVICE_ID`` is unset (CUDA ordinal i taken
    as EGL device i, which holds where ``CUDA_VISIBLE_DEVICES`` is unset; pass ids otherwise);
    ``"none"`` leaves every worker to MuJoCo; ``"0,1"`` or ``[0, 1]`` names EGL devices.

    >>> render_devices_for("0,1", 3)
    [0, 1, 0]
    """
    if spec is None or spec == "auto":
        if os.environ.get("MUJOCO_GL") != "egl" or os.environ.get("MUJOCO_EGL_DEVICE_ID") is not None:
            return [None] * num_envs
        import torch

        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        return [i % count for i in range(num_envs)] if count > 1 else [None] * num_envs
    if spec == "none":
        return [None] * num_envs
    try:
        ids = [int(x) for x in (spec.split(",") if isinstance(spec, str) else spec)]
    except (TypeError, ValueError):
        raise ValueError(f"render_devices must be 'auto', 'none' or EGL device ids like '0,1', got {spec!r}") from None
    if not ids or min(ids) < 0:
        raise ValueError(f"render_devices needs non-negative EGL device ids, got {spec!r}")
    if os.environ.get("MUJOCO_GL") != "egl":
        raise ValueError(
            f"render_devices={spec!r} picks EGL devices, but MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r}; "
            "set MUJOCO_GL=egl before importing pvr_gym"
        )
    return [ids[i % len(ids)] for i in range(num_envs)]


WORKER_PRELOAD = ["pvr_gym.envs.pixel_env"]  # all a render worker needs: MuJoCo, MetaWorld, no torch


def default_context() -> str:
    """``forkserver`` on Linux (workers never inherit the parent's GL or torch threads), else ``spawn``.

    The forkserver preloads the pixel-env module only (not the user's ``__main__``), so every worker
    forks from a process that has MuJoCo and MetaWorld imported and torch not.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        multiprocessing.get_context("forkserver").set_forkserver_preload(WORKER_PRELOAD)
        return "forkserver"
    return "spawn"


@contextlib.contextmanager
def workers_without_main() -> Iterator[None]:
    """Start worker processes that do not re-run the caller's ``__main__``.

    ``spawn`` and ``forkserver`` children normally import the parent's main script again, which breaks
    an unguarded script (it re-creates the vector env in every worker), a script piped to ``python -``
    (``<stdin>`` cannot be re-read) and notebooks, and loads torch into every render worker. Render
    workers only unpickle a pixel-env factory, so the main module is hidden while they start.
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in main.__dict__}
    main.__dict__.pop("__file__", None)
    main.__spec__ = None
    try:
        yield
    finally:
        main.__dict__.pop("__spec__", None)
        main.__dict__.update(saved)  # type: ignore[arg-type]


class PVRVectorEnv(gym.vector.VectorEnv):
    """Gymnasium vector env of PVR observations with batched encoding (see module docstring).

    Args:
        cfg: the env options (as for ``gym.make``).
        num_envs: number of sub-envs (worker processes).
        autoreset_mode: ``NextStep`` (Gymnasium's default) or ``SameStep`` (final obs in info).
        context: multiprocessing start method for the workers.
        max_concurrency: at most this many workers step at once (defaults to the CPU count).
        encoder: reuse an already loaded encoder.
        render_devices: which EGL device each render worker uses (see :func:`render_devices_for`).
    """

    def __init__(
        self,
        cfg: PVREnvConfig,
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        context: str | None = None,
        max_concurrency: int | None = None,
        encoder=None,
        render_devices: str | list[int] | None = None,
    ):
        from pvr_gym.pvr_env.encoder_cache import encoder_for

        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode 'Disabled' is not supported; use 'NextStep' or 'SameStep'")
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.encoder = encoder if encoder is not None else encoder_for(cfg)
        concurrency = max_concurrency or min(self.num_envs, os.cpu_count() or 1)
        self.render_devices = render_devices_for(render_devices, self.num_envs)
        env_fns = [functools.partial(make_pixel_env, d, **cfg.pixel_kwargs()) for d in self.render_devices]
        context = context or default_context()
        with workers_without_main():
            self.pixel_envs = AsyncVectorEnv(
                env_fns,
                shared_memory=True,
                copy=False,
                context=context,
                autoreset_mode=mode,
                max_concurrency=concurrency if concurrency < self.num_envs else None,
            )
        self.pipeline = FeaturePipeline(cfg, self.encoder, self.num_envs, self.pixel_envs.single_observation_space)
        self.single_observation_space = self.pipeline.single_observation_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = self.pixel_envs.single_action_space
        self.action_space = self.pixel_envs.action_space
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"]}
        self.render_mode = cfg.render_mode
        self._autoreset = np.zeros(self.num_envs, bool)
        self._parked = np.zeros(self.num_envs, bool)
        self._feats: dict[str, np.ndarray] | None = None  # this step's features (partial resets reuse them)

    def park(self, mask) -> None:
        """Stop the sub-envs in ``mask`` until they are reset: their workers answer with their last
        frame without simulating or rendering, and their rows are not encoded (an evaluator's sub-envs
        with no start left to run). Their step results are stale until a reset of their rows.

        >>> vec.park([False, True, True, False])  # sub-envs 1 and 2 idle; 0 and 3 run on
        """
        mask = np.asarray(mask, bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"park mask must have shape ({self.num_envs},), got {mask.shape}")
        if self.metadata["autoreset_mode"] != AutoresetMode.NEXT_STEP:
            raise ValueError("park needs the NextStep autoreset mode")
        self._set_parked(self._parked | mask)

    def _set_parked(self, parked: np.ndarray) -> None:
        if not np.array_equal(parked, self._parked):
            self.pixel_envs.set_attr("parked", [bool(p) for p in parked])
            self._parked = parked.copy()

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all sub-envs, or only those in ``options["reset_mask"]`` (the others keep their episode)."""
        mask = None
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool)
            options = {**options, "reset_mask": mask}
        self._set_parked(self._parked & ~mask if mask is not None else np.zeros(self.num_envs, bool))
        pixel_obs, info = self.pixel_envs.reset(seed=seed, options=options)
        if mask is not None and self._feats is not None:
            feats = self.pipeline.features_rows(pixel_obs, mask, self._feats)  # encode the new starts only
        else:
            feats = self.pipeline.features(pixel_obs, reset_mask=mask)
        self.pipeline.reset(feats, mask)
        self._autoreset[mask if mask is not None else slice(None)] = False
        self._feats = feats
        return self.pipeline.observe(feats), info

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def step_async(self, actions) -> None:
        """Send the actions to the render workers and return at once (they step and render while the
        caller does something else, e.g. encodes another group: see :mod:`pvr_gym.pvr_env.overlap`)."""
        self.pixel_envs.step_async(actions)

    def step_wait(self):
        """Wait for the workers' frames, encode them, and return what :meth:`step` returns."""
        pixel_obs, reward, terminated, truncated, info = self.pixel_envs.step_wait()
        done = np.logical_or(terminated, truncated)
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            running = ~self._parked  # parked sub-envs keep their features, counters and windows
            if self._parked.any():
                feats = self.pipeline.features_active(pixel_obs, running, self._autoreset, self._feats)
            else:
                feats = self.pipeline.features(pixel_obs, reset_mask=self._autoreset)
            # Sub-envs that finished last step were reset by this call, ignoring their action.
            self.pipeline.advance(feats, running & ~self._autoreset)
            self.pipeline.reset(feats, running & self._autoreset)
            self._autoreset = done & running
        elif done.any():  # SameStep: the returned obs is the reset obs; the final obs goes into info
            feats, info = self._same_step_reset(pixel_obs, info, done)
        else:
            feats = self.pipeline.features(pixel_obs, reset_mask=np.zeros(self.num_envs, bool))
            self.pipeline.advance(feats, np.ones(self.num_envs, bool))
        self._feats = feats
        obs = self.pipeline.observe(feats)
        return obs, reward, terminated, truncated, info

    def _same_step_reset(self, pixel_obs: dict, info: dict, done: np.ndarray) -> tuple[dict[str, np.ndarray], dict]:
        idx = np.flatnonzero(done)
        final_pixels = {
            key: np.stack([info["final_obs"][i][key] for i in idx]) for key in info["final_obs"][idx[0]].keys()
        }
        step_feats, feats = self.pipeline.features_same_step(pixel_obs, final_pixels, done)
        # Advance every env with its real next feature (terminal features for done envs), then restart the done.
        self.pipeline.advance(step_feats, np.ones(self.num_envs, bool))
        final_obs = self.pipeline.observe(step_feats)
        info = dict(info)
        info["final_obs"] = np.array([None] * self.num_envs, dtype=object)
        for i in idx:
            info["final_obs"][i] = {k: v[i] for k, v in final_obs.items()}
        self.pipeline.reset(feats, done)
        return feats, info

    def render(self):
        return self.pixel_envs.call("render")

    def call(self, name: str, *args, **kwargs):
        return self.pixel_envs.call(name, *args, **kwargs)

    def close_extras(self, **kwargs):
        self.pixel_envs.close()


def make_pvr_vector_env(num_envs: int = 1, **kwargs: Any) -> PVRVectorEnv:
    """Vector entry point of every ``PVR-*`` id (``gym.make_vec``).

    Extra keyword arguments besides the env options: ``autoreset_mode``, ``context``,
    ``max_concurrency``, ``render_devices``.
    """
    vector_opts = {
        k: kwargs.pop(k) for k in ("autoreset_mode", "context", "max_concurrency", "render_devices") if k in kwargs
    }
    cfg = PVREnvConfig.from_kwargs(**kwargs)
    return PVRVectorEnv(cfg, num_envs, **vector_opts)
