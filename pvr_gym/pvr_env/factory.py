"""Building PVR environments: the entry points behind ``gym.make`` and ``gym.make_vec``.

Examples:
    >>> import gymnasium as gym, pvr_gym
    >>> env = gym.make("PVR-BinPicking-TE-v0", tokens=True, render_profile="fast")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs)
    ['proprio', 'pvr', 'te', 'tokens']
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.encoder_cache import encoder_for

__all__ = ["encoder_for", "make_pvr_env", "wrap_features"]


def wrap_features(env: gym.Env, cfg: PVREnvConfig, encoder=None) -> gym.Env:
    """Turn a pixel env into the PVR env ``cfg`` describes (one :class:`~pvr_gym.pvr_env.observation.PVRObservation`)."""
    from pvr_gym.pvr_env.observation import PVRObservation

    return PVRObservation(env, cfg, encoder)


def make_pvr_env(**kwargs: Any) -> gym.Env:
    """Entry point of every ``PVR-*`` id: a pixel MetaWorld env whose observations are PVR features.

    Keyword arguments are :class:`~pvr_gym.pvr_env.config.PVREnvConfig` fields (``render_mode`` included).
    """
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    cfg = PVREnvConfig.from_kwargs(**kwargs)
    return wrap_features(MetaWorldPixelEnv(**cfg.pixel_kwargs()), cfg, encoder_for(cfg))
