"""Fit -> save -> load -> act: the two built-in :class:`~pvr_gym.baselines.learner.Learner` s, BC (``"bc"``)
and the causal transformer (``"ct"``), registered here; one path for ``pvr-gym train`` and the benchmark's jobs.

A fitted policy folder holds the policy (``policy.pt`` / ``model.pt``), ``policy.json`` (its configs,
env and stats; written last, so its presence marks a complete folder) and the training curves
(:mod:`~pvr_gym.baselines.curves`: ``progress.csv`` and TensorBoard events).

Examples:
    >>> policy, stats = fit_bc(demos, cache, TrainConfig(temporal="te"), "runs/bc", env_cfg)  # doctest: +SKIP
    >>> model, stats = fit_transformer(sources, CTConfig(), "runs/ct", {"tasks": ["BinPicking"]})  # doctest: +SKIP
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pvr_gym.pvr_env.config import PVREnvConfig

from .bc import TrainConfig, UnsafePolicyError, load_policy, save_policy, scene_mismatch, train_bc
from .curves import VAL_EVERY, write_curves
from .learner import OnBatch, Source, register_learner
from .transformer import ChunkingAgent, CTConfig, load_transformer


class _Curve:
    """Collects a fit's per-batch and held-out losses, forwarding the batches to the caller's hook."""

    def __init__(self, on_batch: OnBatch | None):
        self.train: list[float] = []
        self.val: list[tuple[int, float]] = []
        self.forward = on_batch

    def batch(self, i: int, loss: float) -> None:
        self.train.append(loss)
        if self.forward is not None:
            self.forward(i, loss)

    def held_out(self, i: int, loss: float) -> None:
        self.val.append((i, loss))


def fit_bc(
    demos,
    cache,
    cfg: TrainConfig,
    folder: str | Path,
    env: PVREnvConfig,
    device: str = "cpu",
    on_batch: OnBatch | None = None,
    meta: dict[str, Any] | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Train BC (:func:`~pvr_gym.baselines.bc.train_bc`), write its curves and save it to ``folder``
    with ``env`` (the env it acts in) and ``meta``; returns ``(policy, stats)``."""
    curve = _Curve(on_batch)
    policy, stats = train_bc(
        demos, cache, cfg, device=device, on_batch=curve.batch, on_val=curve.held_out, val_every=VAL_EVERY
    )
    write_curves(folder, curve.train, curve.val)
    save_policy(folder, policy, cfg, {"stats": stats, "env": env.to_dict(), **(meta or {})})
    return policy, stats


def fit_transformer(
    sources, cfg, folder: str | Path, meta: dict[str, Any], on_batch: OnBatch | None = None
) -> tuple[Any, dict[str, Any]]:
    """Train the causal transformer on ``sources`` (:func:`~pvr_gym.baselines.transformer.train_transformer`),
    write its curves and save it with ``meta`` (plus its stats); returns ``(model, stats)``."""
    from .transformer import save_transformer, train_transformer

    curve = _Curve(on_batch)
    model, stats = train_transformer(sources, cfg, on_batch=curve.batch, on_val=curve.held_out, val_every=VAL_EVERY)
    write_curves(folder, curve.train, curve.val)
    save_transformer(folder, model, {"stats": stats, **meta})
    return model, stats


def _refuse_other_scene(out: Path, mismatch: list[str]) -> None:
    if mismatch:
        raise ValueError(
            f"{out} was trained in another scene than this evaluates in ({'; '.join(mismatch)}); use another folder"
        )


class BCLearner:
    """Behaviour cloning of one task's demos (:class:`~pvr_gym.baselines.TrainConfig`)."""

    name = "bc"
    config_type = TrainConfig

    def env_configs(self, sources: Sequence[Source], cfg: TrainConfig, scene) -> dict[str, PVREnvConfig]:
        if len(sources) != 1:
            tasks = ", ".join(d.config["task"] for d, _, _ in sources)
            raise ValueError(f"BC trains on one task's demos; got {len(sources)} sources ({tasks})")
        demos, _, horizon = sources[0]
        if cfg.horizon != horizon:
            raise ValueError(f"TrainConfig.horizon {cfg.horizon} is not the source's horizon {horizon}")
        return {demos.config["task"]: cfg.env_config(**scene(demos))}

    def batch_label(self, cfg: TrainConfig) -> str:
        return str(cfg.batch_size)

    def fit(self, sources, cfg, out, envs, *, device, meta, on_batch):
        demos, features, _ = sources[0]
        (env,) = envs.values()
        return fit_bc(demos, features, cfg, out, env, device=device, on_batch=on_batch, meta=meta)

    def load(self, out: Path, envs: dict[str, PVREnvConfig]):
        try:
            policy, _, saved = load_policy(out)
        except UnsafePolicyError as exc:  # an old full-pickle file: never unpickled; retrain it (same bits)
            warnings.warn(f"retraining {out}: {exc}", stacklevel=3)
            return None
        _refuse_other_scene(out, [p for env in envs.values() for p in scene_mismatch(saved, env)])
        return policy

    def agent(self, policy):
        return policy  # stateless: the same policy serves every evaluation


class TransformerLearner:
    """The causal transformer, one model over every source's task (:class:`~pvr_gym.baselines.transformer.CTConfig`)."""

    name = "ct"
    config_type = CTConfig

    def env_configs(self, sources: Sequence[Source], cfg: CTConfig, scene) -> dict[str, PVREnvConfig]:
        return {d.config["task"]: cfg.env_config(**scene(d), horizon=h) for d, _, h in sources}

    def batch_label(self, cfg: CTConfig) -> str:
        return f"{cfg.batch_size} windows"

    def fit(self, sources, cfg, out, envs, *, device, meta, on_batch):
        info = {"tasks": list(envs), "envs": {t: e.to_dict() for t, e in envs.items()}, **(meta or {})}
        return fit_transformer(list(sources), cfg, out, info, on_batch=on_batch)

    def load(self, out: Path, envs: dict[str, PVREnvConfig]):
        model, saved = load_transformer(out)
        trained = saved.get("envs") or {}
        _refuse_other_scene(
            out, [f"{t}: {p}" for t, env in envs.items() for p in scene_mismatch({"env": trained.get(t)}, env)]
        )
        return model

    def agent(self, model):
        return ChunkingAgent(model)  # a fresh context per evaluation


register_learner(BCLearner())
register_learner(TransformerLearner())
