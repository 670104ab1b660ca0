"""Pixels -> PVR features, as a Gymnasium observation wrapper (and the batched function behind it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..encoders import PVREncoder
from ..env.frames import FrameEncoder, encode_images  # noqa: F401  (encode_images: re-exported)


def feature_spaces(encoder: PVREncoder, tokens: bool) -> dict[str, spaces.Box]:
    """The spaces of ``pvr`` (and ``tokens``) for ``encoder``."""
    out = {"pvr": spaces.Box(-np.inf, np.inf, (encoder.global_dim,), np.float32)}
    if tokens:
        out["tokens"] = spaces.Box(-np.inf, np.inf, (encoder.num_tokens, encoder.token_dim), np.float32)
    return out


class PVRFeatures(gym.Wrapper):
    """Replace the ``image`` of a pixel env's Dict observation by frozen PVR features.

    Output keys: ``pvr`` (the global feature, always), ``tokens`` (``[N, C]`` local features, if
    ``tokens=True``), everything else the env had (``proprio``), and ``image`` if ``keep_image``.
    A video PVR sees the last ``encoder.frames`` frames (the first frame repeated after a reset).

    Examples:
        >>> env = PVRFeatures(MetaWorldPixelEnv("bin-picking"), encoders.load("efficientnet-lite2"), tokens=True)
        >>> obs, _ = env.reset(seed=0); obs["pvr"].shape, obs["tokens"].shape
        ((1280,), (49, 1280))
    """

    def __init__(self, env: gym.Env, encoder: PVREncoder, tokens: bool = False, keep_image: bool = False):
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Dict) or "image" not in env.observation_space.spaces:
            raise TypeError("PVRFeatures needs a Dict observation with an 'image' key (a pixel env)")
        self.encoder = encoder
        self.tokens = tokens
        self.keep_image = keep_image
        new = {k: v for k, v in env.observation_space.spaces.items() if keep_image or k != "image"}
        new.update(feature_spaces(encoder, tokens))
        self.observation_space = spaces.Dict(new)
        self._encode = FrameEncoder(encoder, tokens, 1, env.observation_space["image"].shape)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._observation(obs, new_episode=True), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observation(obs, new_episode=False), reward, terminated, truncated, info

    def _observation(self, observation, new_episode: bool):
        batch = {k: np.asarray(v)[None] for k, v in observation.items()}
        feats = self._encode.features(batch, reset_mask=np.array([new_episode]))
        if self.keep_image:
            feats["image"] = batch["image"]
        else:
            feats.pop("image", None)
        return {k: v[0] for k, v in feats.items()}
