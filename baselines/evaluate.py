"""Rolling a policy out in PVR envs: success = the success flag at any step within the horizon.

The evaluator keeps every sub-env busy: when an episode ends, that sub-env starts the next seed of the
queue at once (a partial reset), instead of idling until the slowest episode of a batch ends.
"""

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
    """Run one episode per seed in a batched vector env; returns per-episode records (in ``seeds``
    order) and wall seconds.

    ``policy`` is anything with an SB3-style ``predict(obs, deterministic=True)`` (an SB3 policy, or a
    :class:`~pvr_gym.baselines.transformer.ChunkingAgent` built for ``num_envs`` envs; stateful agents
    get ``reset(mask)`` whenever sub-envs start a new episode).

    ``env`` is the env's :class:`~pvr_gym.config.PVREnvConfig` (or its ``gym.make`` options as a
    dict: task, pvr, temporal, tokens, horizon, perturbation, ...); episodes end at the first success.
    ``on_records`` receives each finished episode's record as soon as it ends (so a caller can log it).
    Results are deterministic for the same seeds and ``num_envs``.
    """
    from pvr_gym.vector import PVRVectorEnv

    base = env if isinstance(env, PVREnvConfig) else PVREnvConfig.from_kwargs(**env)
    cfg = base.replace(terminate_on_success=True)
    seeds = [int(s) for s in seeds]
    if not seeds:
        return [], 0.0
    n = min(num_envs, len(seeds))
    vec = PVRVectorEnv(cfg, n)
    done_records: dict[int, EpisodeRecord] = {}
    start = time.perf_counter()
    try:
        queue = list(range(len(seeds)))  # indices into seeds, in order
        slot = np.array([queue.pop(0) for _ in range(n)])  # which seed index each sub-env runs
        obs, _ = vec.reset(seed=[seeds[i] for i in slot])
        if hasattr(policy, "reset"):
            policy.reset(np.ones(n, bool))
        perts = list(vec.pixel_envs.get_attr("_perturbation_info"))
        active = np.ones(n, bool)
        t = np.zeros(n, np.int64)
        while active.any():
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = vec.step(np.clip(action, -1, 1))
            t += 1
            ended = active & (terminated | truncated)
            if not ended.any():
                continue
            finished = []
            for i in np.flatnonzero(ended):
                record = EpisodeRecord(
                    cfg.task, seeds[slot[i]], bool(terminated[i]), int(t[i]) if terminated[i] else cfg.resolved_horizon,
                    perts[i],
                )  # fmt: skip
                done_records[int(slot[i])] = record
                finished.append(record)
            if on_records is not None:
                on_records(finished)
            restart = np.zeros(n, bool)
            for i in np.flatnonzero(ended):
                if queue:
                    slot[i] = queue.pop(0)
                    restart[i] = True
                else:
                    active[i] = False  # nothing left: this sub-env idles (its steps are ignored)
            if restart.any():
                reset_seeds = [seeds[slot[i]] if restart[i] else None for i in range(n)]
                obs, _ = vec.reset(seed=reset_seeds, options={"reset_mask": restart})
                t[restart] = 0
                if hasattr(policy, "reset"):
                    policy.reset(restart)
                new_perts = vec.pixel_envs.get_attr("_perturbation_info")
                for i in np.flatnonzero(restart):
                    perts[i] = new_perts[i]
    finally:
        vec.close()
    return [done_records[i] for i in range(len(seeds))], time.perf_counter() - start
