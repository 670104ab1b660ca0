"""Rolling a policy out in PVR envs: success = the success flag at any step within the horizon."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pvr_gym.config import PVREnvConfig


@dataclasses.dataclass
class EpisodeRecord:
    task: str
    episode_seed: int
    success: bool
    steps: int  # first success step, or the horizon
    perturbation: dict | None = None


def evaluate(
    policy,
    env: PVREnvConfig | dict[str, Any],
    seeds: list[int],
    num_envs: int = 2,
    on_records: Callable[[list[EpisodeRecord]], None] | None = None,
) -> tuple[list[EpisodeRecord], float]:
    """Run one episode per seed in a batched vector env; returns per-episode records and wall seconds.

    ``policy`` is anything with an SB3-style ``predict(obs, deterministic=True)`` (an SB3 policy, or a
    :class:`~pvr_gym.baselines.transformer.ChunkingAgent` built for ``num_envs`` envs).

    ``env`` is the env's :class:`~pvr_gym.config.PVREnvConfig` (or its ``gym.make`` options as a
    dict: task, pvr, temporal, tokens, horizon, perturbation, ...); episodes end at the first success. ``on_records`` receives each finished batch of records at
    once (so a caller can log them before the next batch starts).
    """
    from pvr_gym.vector import PVRVectorEnv

    base = env if isinstance(env, PVREnvConfig) else PVREnvConfig.from_kwargs(**env)
    cfg = base.replace(terminate_on_success=True)
    n = min(num_envs, len(seeds))
    vec = PVRVectorEnv(cfg, n)
    records: list[EpisodeRecord] = []
    start = time.perf_counter()
    try:
        for b in range(0, len(seeds), n):
            batch = list(seeds[b : b + n])
            batch += [batch[-1]] * (n - len(batch))  # pad the last batch; extra episodes are discarded
            obs, _ = vec.reset(seed=batch)
            if hasattr(policy, "reset"):  # stateful agents (the chunking transformer) start afresh
                policy.reset()
            perts = vec.pixel_envs.get_attr("_perturbation_info")  # per sub-env: the sampled scene
            done = np.zeros(n, bool)
            success = np.zeros(n, bool)
            steps = np.full(n, cfg.resolved_horizon)
            t = 0
            while not done.all():
                action, _ = policy.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = vec.step(np.clip(action, -1, 1))
                t += 1
                newly = ~done & (terminated | truncated)
                hit = newly & terminated  # terminated only on success here
                success |= hit
                steps[hit] = t
                done |= newly
            finished = []
            for i, seed in enumerate(batch[: len(seeds) - b]):
                pert = perts[i]
                finished.append(EpisodeRecord(cfg.task, int(seed), bool(success[i]), int(steps[i]), pert))
            records += finished
            if on_records is not None:
                on_records(finished)
    finally:
        vec.close()
    return records, time.perf_counter() - start
