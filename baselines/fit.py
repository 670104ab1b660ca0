"""Fit -> save, one path for ``pvr-gym train`` and the benchmark's jobs.

A fitted policy folder holds the policy (``policy.pt`` / ``model.pt``), ``policy.json`` (its configs,
env and stats; written last, so its presence marks a complete folder) and the training curves
(:mod:`~pvr_gym.baselines.curves`: ``progress.csv`` and TensorBoard events).

Examples:
    >>> policy, stats = fit_bc(demos, cache, TrainConfig(temporal="te"), "runs/bc", env_cfg)  # doctest: +SKIP
    >>> model, stats = fit_transformer(sources, CTConfig(), "runs/ct", {"tasks": ["BinPicking"]})  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pvr_gym.env.config import PVREnvConfig

from .bc import TrainConfig, save_policy, train_bc
from .curves import VAL_EVERY, write_curves

OnBatch = Callable[[int, float], None]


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
