"""FLARE and feature stacking as Gymnasium observation wrappers (the paper's temporal baselines)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .history import FeatureHistory

DEFAULT_HISTORY = 3


class FeatureFusion(gym.Wrapper):
    """Replace ``pvr`` by the fusion of the last ``history`` PVR features.

    ``fusion="flare"``: latent differences plus the newest feature (FLARE); ``fusion="stack"``:
    plain concatenation. Either way ``pvr`` becomes ``history * D`` wide.

    Examples:
        >>> env = FeatureFusion(PVRFeatures(pixel_env, enc), history=3, fusion="flare")
        >>> obs, _ = env.reset(seed=0); obs["pvr"].shape
        (3840,)
    """

    def __init__(self, env: gym.Env, history: int = DEFAULT_HISTORY, fusion: str = "flare"):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or "pvr" not in space.spaces:
            raise TypeError("FeatureFusion needs a Dict observation with a 'pvr' key (wrap PVRFeatures first)")
        dim = space["pvr"].shape[0]
        self._history = FeatureHistory(1, history, dim, fusion)
        new = dict(space.spaces)
        new["pvr"] = spaces.Box(-np.inf, np.inf, (self._history.history * dim,), np.float32)
        self.observation_space = spaces.Dict(new)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._history.reset(obs["pvr"][None])
        return self._fuse(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._history.push(obs["pvr"][None])
        return self._fuse(obs), reward, terminated, truncated, info

    def _fuse(self, obs):
        obs = dict(obs)
        obs["pvr"] = self._history.fused()[0]
        return obs


def FLARE(env: gym.Env, history: int = DEFAULT_HISTORY) -> FeatureFusion:  # noqa: N802 (reads as a wrapper class)
    """FLARE fusion of the last ``history`` PVR features (see :class:`FeatureFusion`)."""
    return FeatureFusion(env, history, "flare")


def FeatureStack(env: gym.Env, history: int = DEFAULT_HISTORY) -> FeatureFusion:  # noqa: N802
    """Plain stacking of the last ``history`` PVR features (see :class:`FeatureFusion`)."""
    return FeatureFusion(env, history, "stack")
