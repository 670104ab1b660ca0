"""Pixels -> PVR features, as a Gymnasium observation wrapper (and the batched function behind it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..encoders import PVREncoder
from .history import FeatureHistory


def feature_spaces(encoder: PVREncoder, tokens: bool) -> dict[str, spaces.Box]:
    """The spaces of ``pvr`` (and ``tokens``) for ``encoder``."""
    out = {"pvr": spaces.Box(-np.inf, np.inf, (encoder.global_dim,), np.float32)}
    if tokens:
        out["tokens"] = spaces.Box(-np.inf, np.inf, (encoder.num_tokens, encoder.token_dim), np.float32)
    return out


def encode_images(encoder: PVREncoder, images: np.ndarray, tokens: bool) -> dict[str, np.ndarray]:
    """Encode ``[B, H, W, 3]`` uint8 frames (clips ``[B, T, H, W, 3]`` for video PVRs) in one batched
    forward; float32 numpy outputs."""
    out = encoder(images, tokens=tokens)
    feats = {"pvr": out.global_.cpu().numpy()}
    if tokens:
        feats["tokens"] = out.tokens.cpu().numpy()
    return feats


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
        frame_shape = env.observation_space["image"].shape
        self._frames = FeatureHistory(1, encoder.frames, frame_shape, "stack", np.uint8) if encoder.is_video else None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self._frames is not None:
            self._frames.reset(obs["image"][None])
        return self.observation(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._frames is not None:
            self._frames.push(obs["image"][None])
        return self.observation(obs), reward, terminated, truncated, info

    def observation(self, observation):
        batch = self._frames.window() if self._frames is not None else observation["image"][None]
        feats = encode_images(self.encoder, batch, self.tokens)
        obs = {k: v for k, v in observation.items() if self.keep_image or k != "image"}
        obs.update({k: v[0] for k, v in feats.items()})
        return obs
