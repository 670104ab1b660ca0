"""Frames -> features: the one place a frame window is kept, the encoder is called and the pixel env's
other keys are copied, for one env or ``num_envs`` of them (single env, vector env with either autoreset,
``PVRFeatures``). :func:`encode_images` is the one encoder call: the offline feature cache
(:mod:`pvr_gym.data.features`) makes it too, over :func:`~pvr_gym.data.features.step_clips` (the same clip
window over a recorded episode); ``tests/test_learning.py`` checks that training observations equal the
env's on a replayed demo.
"""

from __future__ import annotations

import numpy as np

from pvr_gym.encoders import PVREncoder, arrange_tokens
from pvr_gym.pvr_env.history import FeatureHistory


def encode_images(
    encoder: PVREncoder, images: np.ndarray, tokens: bool, token_layout: str = "cells"
) -> dict[str, np.ndarray]:
    """Encode ``[B, H, W, 3]`` uint8 frames (clips ``[B, T, H, W, 3]`` for video PVRs) in one batched
    forward; float32 numpy outputs, the tokens in ``token_layout`` (:func:`~pvr_gym.encoders.arrange_tokens`)."""
    out = encoder(images, tokens=tokens)
    feats = {"pvr": out.global_.cpu().numpy()}
    if tokens:
        feats["tokens"] = arrange_tokens(out.tokens.cpu().numpy(), token_layout)
    return feats


class FrameEncoder:
    """Encode the frames of ``num_envs`` sub-envs in one batched forward.

    Video PVRs keep each sub-env's last ``encoder.frames`` frames (the first frame repeated after a
    reset).

    Examples:
        >>> enc = FrameEncoder(encoders.load("efficientnet-lite2"), tokens=False, num_envs=2, frame_shape=(224, 224, 3))
        >>> feats = enc.features({"image": frames, "proprio": proprio})   # {'pvr': [2, 1280], 'proprio': [2, 4]}
    """

    def __init__(self, encoder, tokens: bool, num_envs: int, frame_shape: tuple[int, ...], token_layout: str = "cells"):
        self.encoder = encoder
        self.tokens = tokens
        self.token_layout = token_layout
        self.num_envs = num_envs
        self.frames = (
            FeatureHistory(num_envs, encoder.frames, frame_shape, "stack", np.uint8) if encoder.is_video else None
        )

    def encode(self, images: np.ndarray) -> dict[str, np.ndarray]:
        """:func:`encode_images` with this encoder's token options."""
        return encode_images(self.encoder, images, self.tokens, self.token_layout)

    def features(self, pixel_obs: dict[str, np.ndarray], reset_mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Encode a batch of frames. Video PVRs first update each env's frame window: refilled where
        ``reset_mask`` is set (all envs if None), the new frame appended elsewhere."""
        images = pixel_obs["image"]
        if self.frames is not None:
            reset = np.ones(self.num_envs, bool) if reset_mask is None else reset_mask
            self.frames.reset(images, reset)
            self.frames.push(images, ~reset)
            images = self.frames.window()
        return _with_pixel_keys(self.encode(images), pixel_obs)

    def features_rows(
        self, pixel_obs: dict[str, np.ndarray], rows: np.ndarray, previous: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        """Like :meth:`features`, but encode only ``rows`` (a partial reset: their windows are refilled
        for a video PVR); the other rows are ``previous`` (their frames and windows did not change)."""
        if self.frames is not None:
            self.frames.reset(pixel_obs["image"], rows)
        # A lone restarted row stays a batch of one, as the committed records were made.
        return self._encode_rows(pixel_obs, rows, previous, pair_lone_row=False)

    def features_active(
        self, pixel_obs: dict[str, np.ndarray], active: np.ndarray, reset: np.ndarray, previous: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        """Like :meth:`features`, but encode only the ``active`` rows (the others are parked: their
        frames did not change and their rows stay ``previous``); ``reset`` rows start a new window.

        A lone active row is encoded as a pair: the CPU convolutions pick another kernel for a batch
        of one, and a sub-env's features must not depend on how many others are still running (rows
        of batches of two or more are bitwise those of the full batch)."""
        if self.frames is not None:
            self.frames.reset(pixel_obs["image"], active & reset)
            self.frames.push(pixel_obs["image"], active & ~reset)
        return self._encode_rows(pixel_obs, active, previous, pair_lone_row=True)

    def features_same_step(
        self, pixel_obs: dict[str, np.ndarray], final_pixels: dict[str, np.ndarray], done: np.ndarray
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """SameStep autoreset, where ``done`` sub-envs return their reset frame and keep the final one
        aside: ``(step features, reset features)``. The step features are each env's real next
        observation (the final frame where done); the reset features start the done envs' new episode
        (a refilled window for a video PVR). ``final_pixels`` holds the done rows only."""
        idx = np.flatnonzero(done)
        if self.frames is None:
            feats = self.features(pixel_obs)
            step = _put_rows({k: v.copy() for k, v in feats.items()}, idx, self.encode(final_pixels["image"]))
        else:
            images = pixel_obs["image"].copy()
            images[idx] = final_pixels["image"]
            self.frames.push(images)  # the final frame ends the done envs' windows
            step = self.encode(self.frames.window())
            self.frames.reset(pixel_obs["image"], done)
            feats = _with_pixel_keys(
                _put_rows({k: v.copy() for k, v in step.items()}, idx, self.encode(self.frames.window()[idx])),
                pixel_obs,
            )
        step = _with_pixel_keys(step, pixel_obs)
        for key in pixel_obs:
            if key != "image":
                step[key][idx] = final_pixels[key]
        return step, feats

    def _encode_rows(
        self, pixel_obs: dict[str, np.ndarray], rows: np.ndarray, previous: dict[str, np.ndarray], pair_lone_row: bool
    ) -> dict[str, np.ndarray]:
        """``previous`` with ``rows`` re-encoded from this step's frames (or windows) and every
        non-image key taken from ``pixel_obs``."""
        feats = {k: v.copy() for k, v in previous.items()}
        images = pixel_obs["image"] if self.frames is None else self.frames.window()
        idx = np.flatnonzero(rows)
        if len(idx):
            pick = np.repeat(idx, 2) if pair_lone_row and len(idx) == 1 else idx
            _put_rows(feats, idx, self.encode(images[pick]))
        return _with_pixel_keys(feats, pixel_obs)


def _put_rows(feats: dict[str, np.ndarray], idx: np.ndarray, fresh: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``feats`` with rows ``idx`` set from ``fresh`` (its first ``len(idx)`` rows)."""
    for key, value in fresh.items():
        feats[key][idx] = value[: len(idx)]
    return feats


def _with_pixel_keys(feats: dict[str, np.ndarray], pixel_obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``feats`` plus a copy of every pixel-env key but the image (proprio, ...)."""
    for key, value in pixel_obs.items():
        if key != "image":
            feats[key] = np.array(value, copy=True)
    return feats
