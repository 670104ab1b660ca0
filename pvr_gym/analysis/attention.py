"""``pvr-gym attention``: where an AFA policy looks, clean next to perturbed.

Rolls a saved ``afa`` policy out in one episode (the same start with and without a perturbation),
records each head's attention over the PVR's token grid at a few steps, and draws a strip: one row per
(condition, head), one column per step, the attention upsampled onto the frame in grey as a translucent tint.

Examples:
    >>> strip = attention_maps("results/.../policies/BinPicking/afa+te/seed0", "BinPicking", episode_seed=0,
    ...                        perturbation="texture")
    >>> plot_strip(strip, "attention.png")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


@dataclasses.dataclass
class AttentionRollout:
    condition: str
    steps: list[int]
    frames: list[np.ndarray]  # [H, W, 3] uint8, the frame the policy acted on
    attention: list[np.ndarray]  # [heads, grid, grid], each map sums to 1
    success: bool


def afa_extractor(policy):
    """The policy's :class:`~pvr_gym.baselines.heads.AFAExtractor`, or None."""
    from pvr_gym.baselines.heads import AFAExtractor

    for name in ("pi_features_extractor", "features_extractor"):
        ext = getattr(policy, name, None)
        if isinstance(ext, AFAExtractor):
            return ext
    return None


def attended_episode(
    policy, env_cfg, episode_seed: int, on_step: Callable[[int, Any, np.ndarray], None], need: str = "attention"
) -> bool:
    """Roll ``policy`` (an ``afa``-head policy) out for one deterministic episode of the env ``env_cfg``
    describes, calling ``on_step(t, pixel_env, attention)`` at every step before the action is taken
    (``attention``: ``[heads, N]``, the mean over queries; ``pixel_env`` still shows the frame the policy
    saw). Actions come from the evaluator's fixed-size batch (``predict_rows``), so the episode is the
    one evaluation scores. Returns whether it succeeded."""
    from pvr_gym.baselines.evaluate import predict_rows
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv
    from pvr_gym.pvr_env.factory import encoder_for, wrap_features

    extractor = afa_extractor(policy)
    if extractor is None:
        raise ValueError(f"{need} needs a policy with the 'afa' head")
    cfg = env_cfg.replace(terminate_on_success=True)
    pixel = MetaWorldPixelEnv(**cfg.pixel_kwargs())
    env = wrap_features(pixel, cfg, encoder_for(cfg))
    try:
        obs, _ = env.reset(seed=episode_seed)
        for t in range(cfg.resolved_horizon):
            action = predict_rows(
                lambda o: policy.predict(o, deterministic=True)[0], {k: v[None] for k, v in obs.items()}
            )
            on_step(t, pixel, extractor.last_attention[0].mean(1).cpu().numpy())
            obs, _, terminated, truncated, _ = env.step(np.clip(action[0], -1, 1))
            if terminated or truncated:
                return bool(terminated)
        return False
    finally:
        env.close()


def rollout_attention(policy, env_cfg, episode_seed: int, n_frames: int = 6) -> AttentionRollout:
    """One deterministic episode of ``policy`` in the env ``env_cfg`` describes; ``n_frames`` evenly spaced steps."""
    horizon = env_cfg.resolved_horizon
    wanted = set(np.linspace(0, horizon - 1, n_frames).round().astype(int).tolist())
    frames, maps, steps = [], [], []

    def keep(t: int, pixel, att: np.ndarray) -> None:
        if t in wanted:
            side = int(round(np.sqrt(att.shape[-1])))
            frames.append(pixel.render().copy())
            maps.append(att.reshape(att.shape[0], side, side))
            steps.append(t)

    success = attended_episode(policy, env_cfg, episode_seed, keep, need="attention maps")
    return AttentionRollout(env_cfg.perturbation or "clean", steps, frames, maps, success)


def attention_maps(
    policy_dir: str | Path,
    task: str,
    episode_seed: int = 0,
    perturbation: str | None = None,
    n_frames: int = 6,
    **env_options,
) -> list[AttentionRollout]:
    """Clean (and, if ``perturbation``, perturbed) rollouts of the saved policy in ``policy_dir``."""
    policy, cfg = policy_env(policy_dir, task, **env_options)
    out = [rollout_attention(policy, cfg, episode_seed, n_frames)]
    if perturbation:
        out.append(rollout_attention(policy, cfg.replace(perturbation=perturbation), episode_seed, n_frames))
    return out


def policy_env(policy_dir: str | Path, task: str, allow_unrecorded_scene: bool = False, **env_options):
    """The saved AFA policy in ``policy_dir`` and the env config it runs in on ``task``: its saved scene
    (PVR, dtype, runtime, camera, size, render profile) unless ``env_options`` override it (with a warning
    when that is another scene than it was trained in). A policy that recorded no scene is refused unless
    ``allow_unrecorded_scene``: nothing would say which PVR and camera its features came from."""
    import warnings

    from pvr_gym.baselines import load_policy
    from pvr_gym.baselines.bc import UNRECORDED_SCENE, scene_mismatch

    policy, train_cfg, meta = load_policy(policy_dir)
    if not meta.get("env") and not allow_unrecorded_scene:
        raise ValueError(
            f"{policy_dir}: {UNRECORDED_SCENE}, so its PVR and scene are unknown; pass "
            "allow_unrecorded_scene=True (--allow-unrecorded-scene) to run it in the scene you give"
        )
    if train_cfg.head != "afa":
        raise ValueError(f"attention needs an 'afa' policy; {policy_dir} has the {train_cfg.head!r} head")
    if train_cfg.token_layout != "cells":
        raise ValueError(
            f"{policy_dir} attends over {train_cfg.token_layout} tokens, which have no place in the frame: "
            "attention strips and metrics need token_layout='cells'"
        )
    saved_env = meta.get("env", {})
    keep = ("pvr", "dtype", "runtime", "render_profile", "camera", "image_size")
    base = {k: saved_env[k] for k in keep if k in saved_env}
    cfg = train_cfg.env_config(task=task, **{**base, **env_options})
    mismatch = scene_mismatch(meta, cfg, allow_unrecorded=True)
    if mismatch:
        warnings.warn(f"{policy_dir} runs in another scene than it was trained in: {'; '.join(mismatch)}", stacklevel=2)
    return policy, cfg


FULL_TINT = 4.0  # attention at this multiple of uniform (or more) gets the full tint


def attention_overlay(frame: np.ndarray, ratio: np.ndarray, max_alpha: float = 0.7) -> np.ndarray:
    """The frame in grey with attention as a translucent red tint.

    ``ratio`` (same height and width as the frame) is the attention relative to uniform: 1 where a head
    spreads its weight evenly over the token grid. Only attention above uniform is tinted, its opacity
    growing up to ``max_alpha`` at ``FULL_TINT`` times uniform, so a head that looks everywhere leaves
    the scene plainly visible and one that settles on an object tints that object (still visible under it).

    >>> attention_overlay(np.full((2, 2, 3), 200, np.uint8), np.array([[1.0, 1.0], [1.0, 4.0]])).shape
    (2, 2, 3)
    """
    grey = frame.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    grey = np.repeat(0.35 * 255 + 0.55 * grey[..., None], 3, axis=-1)  # lighter, lower contrast: the tint shows
    weight = np.clip((ratio - 1.0) / (FULL_TINT - 1.0), 0, 1)[..., None] * max_alpha
    tint = np.array([230.0, 20.0, 20.0], np.float32)
    return np.clip((1 - weight) * grey + weight * tint, 0, 255).astype(np.uint8)


def plot_strip(rollouts: list[AttentionRollout], path: str | Path, title: str = "") -> Path:
    """Rows: (condition, head); columns: steps; each head's attention above uniform as a red tint over
    the frame in grey (``attention_overlay``), with a cyan contour where it reaches twice uniform."""
    import cv2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heads = rollouts[0].attention[0].shape[0]
    cols = max(len(r.frames) for r in rollouts)
    rows = [(r, h) for r in rollouts for h in range(heads)]
    fig, axes = plt.subplots(len(rows), cols, figsize=(1.6 * cols, 1.6 * len(rows)), squeeze=False)
    for i, (r, h) in enumerate(rows):
        for j in range(cols):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            if j >= len(r.frames):
                ax.axis("off")
                continue
            frame = r.frames[j]
            grid = r.attention[j][h].astype(np.float32)
            ratio = cv2.resize(grid * grid.size, frame.shape[1::-1], interpolation=cv2.INTER_CUBIC)  # 1 = uniform
            ax.imshow(attention_overlay(frame, ratio))
            if ratio.max() > 2.0:
                ax.contour(ratio, levels=[2.0], colors="cyan", linewidths=0.6)
            if i == 0 or (h == 0):
                ax.set_title(f"t={r.steps[j]}", fontsize=7)
            if j == 0:
                ax.set_ylabel(f"{r.condition}\nhead {h}" + (" (success)" if r.success and h == 0 else ""), fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    from pvr_gym.figures import save_figure

    return save_figure(fig, path, dpi=100)
