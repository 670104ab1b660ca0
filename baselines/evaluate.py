"""Rolling a policy out in PVR envs: success = the success flag at any step within the horizon."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np


@dataclasses.dataclass
class EpisodeRecord:
    task: str
    episode_seed: int
    success: bool
    steps: int  # first success step, or the horizon
    perturbation: dict | None = None


def evaluate(
    policy, env_kwargs: dict[str, Any], seeds: list[int], num_envs: int = 2
) -> tuple[list[EpisodeRecord], float]:
    """Run one episode per seed in a batched vector env; returns per-episode records and wall seconds.

    ``env_kwargs`` are ``gym.make`` options (task, pvr, temporal, tokens, horizon, perturbation, ...);
    episodes end at the first success.
    """
    from pvr_gym.config import PVREnvConfig
    from pvr_gym.vector import PVRVectorEnv

    cfg = PVREnvConfig.from_kwargs(**{**env_kwargs, "terminate_on_success": True})
    n = min(num_envs, len(seeds))
    vec = PVRVectorEnv(cfg, n)
    records: list[EpisodeRecord] = []
    start = time.perf_counter()
    try:
        for b in range(0, len(seeds), n):
            batch = list(seeds[b : b + n])
            batch += [batch[-1]] * (n - len(batch))  # pad the last batch; extra episodes are discarded
            obs, info = vec.reset(seed=batch)
            perts = info.get("perturbation")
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
            for i, seed in enumerate(batch[: len(seeds) - b]):
                pert = None if perts is None else perts[i]
                records.append(EpisodeRecord(cfg.task, int(seed), bool(success[i]), int(steps[i]), pert))
    finally:
        vec.close()
    return records, time.perf_counter() - start
