"""Building PVR environments: the entry points behind ``gym.make`` and ``gym.make_vec``.

Example:
    >>> import gymnasium as gym, pvr_gym
    >>> env = gym.make("PVR-BinPicking-TE-v0", tokens=True, render_profile="fast")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs)
    ['proprio', 'pvr', 'te', 'tokens']
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym

from .config import PVREnvConfig


@functools.lru_cache(maxsize=4)
def _cached_encoder(name, device, dtype, weights, allow_custom):
    from . import encoders

    return encoders.load(name, device=device, dtype=dtype, weights=weights, allow_custom_weights=allow_custom)


def encoder_for(cfg: PVREnvConfig):
    """The encoder ``cfg`` asks for; one shared frozen copy per process and setting."""
    return _cached_encoder(cfg.pvr, cfg.device, cfg.dtype, cfg.pvr_weights, cfg.allow_custom_weights)


def wrap_features(env: gym.Env, cfg: PVREnvConfig, encoder) -> gym.Env:
    """Apply the feature, temporal and fusion wrappers ``cfg`` asks for to a pixel env."""
    from .wrappers import FeatureFusion, PVRFeatures, TemporalEncoding

    env = PVRFeatures(env, encoder, tokens=cfg.tokens)
    if cfg.temporal in ("flare", "stack"):
        env = FeatureFusion(env, cfg.history, cfg.temporal)
    if cfg.temporal == "te" or cfg.progress:
        env = TemporalEncoding(
            env,
            cfg.te_frequencies,
            cfg.te_scale,
            cfg.te_mode,
            include_progress=cfg.progress,
            horizon=cfg.resolved_horizon,
            include_te=cfg.temporal == "te",
        )
    return env


def make_pvr_env(**kwargs: Any) -> gym.Env:
    """Entry point of every ``PVR-*`` id: a pixel MetaWorld env whose observations are PVR features.

    Keyword arguments are :class:`~pvr_gym.config.PVREnvConfig` fields.
    """
    from .envs.pixel_env import MetaWorldPixelEnv

    cfg = PVREnvConfig.from_kwargs(**kwargs)
    encoder = encoder_for(cfg)
    return wrap_features(MetaWorldPixelEnv(**cfg.pixel_kwargs()), cfg, encoder)
