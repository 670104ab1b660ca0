"""Rolling a policy out in PVR envs: success = the success flag at any step within the horizon.

The evaluator keeps every sub-env busy: when an episode ends, that sub-env starts the next seed of the
queue at once (a partial reset), instead of idling until the slowest episode of a batch ends. A sub-env
with no seed left is parked: it is neither simulated, rendered nor encoded while the others finish.

An episode's actions do not depend on which other episodes share its steps: a stateless policy is run on
fixed-size batches of :data:`POLICY_BATCH` rows (padded or split; see :func:`predict_rows`), because
CPU matrix kernels round differently at different batch sizes (about 4e-7 on an action), and that
difference, compounded by contact physics over a hundred steps, flips episodes. So a start gives the
same outcome whether it runs alone, beside others or after a resume.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from pvr_gym.pvr_env.config import PVREnvConfig

POLICY_BATCH = 4  # rows per policy call; the suites' num_envs, so their records are unchanged by padding


def _rows(obs: Any, index: np.ndarray) -> Any:
    return {k: v[index] for k, v in obs.items()} if isinstance(obs, dict) else obs[index]


def predict_rows(predict: Callable[[Any], np.ndarray], obs: Any, batch: int = POLICY_BATCH) -> np.ndarray:
    """``predict(obs)`` computed on batches of exactly ``batch`` rows (the last one padded by repeating
    its final row), so each row's output is bitwise independent of how many rows came with it.

    >>> f = lambda x: x * 2.0
    >>> predict_rows(f, np.arange(6.0)).tolist()
    [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
    """
    first = next(iter(obs.values())) if isinstance(obs, dict) else obs
    n = len(first)
    out = []
    for start in range(0, n, batch):
        index = np.minimum(np.arange(start, start + batch), n - 1)
        out.append(np.asarray(predict(_rows(obs, index)))[: min(batch, n - start)])
    return np.concatenate(out) if out else np.asarray(predict(obs))


def check_spaces_match(policy, space) -> None:
    """Refuse an env whose observation the policy was not trained on. SB3's ``predict`` reshapes each key to
    the policy's space, so a transposed or reordered key of the same size (tokens in another layout) would
    otherwise act, silently, on scrambled inputs."""
    expected = getattr(policy, "observation_space", None)
    if not isinstance(expected, gym.spaces.Dict) or not isinstance(space, gym.spaces.Dict):
        return
    problems = [
        f"{key}: the policy takes {tuple(expected[key].shape)}, the env gives "
        f"{tuple(space[key].shape) if key in space.spaces else 'nothing'}"
        for key in expected.spaces
        if key not in space.spaces or tuple(space[key].shape) != tuple(expected[key].shape)
    ]
    if problems:
        raise ValueError(
            "the env's observation is not the one the policy was trained on ("
            + "; ".join(problems)
            + "): build the env from the policy's config (TrainConfig.env_config / policy.json's env)"
        )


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
    overlap: bool | None = None,
    meta: dict[str, Any] | None = None,
) -> tuple[list[EpisodeRecord], float]:
    """Run one episode per seed in a batched vector env; returns per-episode records (in ``seeds``
    order) and wall seconds.

    ``policy`` is anything with an SB3-style ``predict(obs, deterministic=True)`` (an SB3 policy, or a
    :class:`~pvr_gym.baselines.transformer.ChunkingAgent` built for ``num_envs`` envs; stateful agents
    get ``reset(mask)`` whenever sub-envs start a new episode).

    ``env`` is the env's :class:`~pvr_gym.pvr_env.config.PVREnvConfig` (or its ``gym.make`` options as a
    dict: task, pvr, temporal, tokens, horizon, perturbation, ...); episodes end at the first success.
    ``on_records`` receives each finished episode's record as soon as it ends (so a caller can log it).

    ``meta``: the policy's ``policy.json`` (what :func:`~pvr_gym.baselines.bc.load_policy` returns third);
    with it, a scene other than the one the policy was trained in (PVR, render profile, camera, image
    size), or none recorded, is warned about before any episode runs.

    ``overlap`` splits the sub-envs into two groups that alternate (one renders while the other is
    encoded; see :mod:`pvr_gym.pvr_env.overlap`); ``None`` chooses it when the encoder is off the CPU and the
    policy is stateless. Results are deterministic for the same seeds, ``num_envs`` and ``overlap``.
    """
    from pvr_gym.pvr_env.encoder_cache import encoder_for
    from pvr_gym.pvr_env.overlap import group_sizes, should_overlap
    from pvr_gym.pvr_env.vector import PVRVectorEnv

    base = env if isinstance(env, PVREnvConfig) else PVREnvConfig.from_kwargs(**env)
    cfg = base.replace(terminate_on_success=True)
    if meta is not None:
        from .bc import scene_mismatch

        if problems := scene_mismatch(meta, cfg):
            warnings.warn(f"evaluating in another scene than the policy's: {'; '.join(problems)}", stacklevel=2)
    seeds = [int(s) for s in seeds]
    if not seeds:
        return [], 0.0
    n = min(num_envs, len(seeds))
    stateful = hasattr(policy, "reset")
    encoder = encoder_for(cfg)
    if overlap is None:
        overlap = should_overlap(encoder, n) and not stateful
    if overlap and stateful:
        raise ValueError("overlap=True needs a stateless policy (a stateful agent keeps one state per sub-env)")
    sizes = group_sizes(n, 2 if overlap and n >= 2 else 1)
    queue = list(range(len(seeds)))  # indices into seeds, in order
    done_records: dict[int, EpisodeRecord] = {}
    groups: list[_Group] = []
    start = time.perf_counter()
    try:
        for size in sizes:
            vec = PVRVectorEnv(cfg, size, encoder=encoder)
            if not groups:
                check_spaces_match(policy, vec.single_observation_space)
            groups.append(_Group(vec, cfg, seeds, queue, policy, stateful))
        for g in groups:
            g.send()
        while any(g.pending for g in groups):
            for g in groups:  # one group's frames are encoded while the others render
                if g.pending:
                    finished = g.receive()
                    for slot, record in finished:
                        done_records[slot] = record
                    if finished and on_records is not None:
                        on_records([record for _, record in finished])
                    if g.active.any():
                        g.send()
    finally:
        for g in groups:
            g.vec.close()
    return [done_records[i] for i in range(len(seeds))], time.perf_counter() - start


class _Group:
    """One vector env of the evaluator: which start each sub-env runs, its step counters, its scenes."""

    def __init__(self, vec, cfg: PVREnvConfig, seeds: list[int], queue: list[int], policy, stateful: bool):
        self.vec, self.cfg, self.seeds, self.queue, self.policy, self.stateful = (
            vec,
            cfg,
            seeds,
            queue,
            policy,
            stateful,
        )
        n = vec.num_envs
        self.slot = np.array([queue.pop(0) if queue else -1 for _ in range(n)])  # which seed index each runs
        self.active = self.slot >= 0
        self.obs, _ = vec.reset(seed=[seeds[i] if i >= 0 else seeds[0] for i in self.slot])
        if stateful:
            policy.reset(np.ones(n, bool))
        self.perts = list(vec.pixel_envs.get_attr("_perturbation_info"))
        self.t = np.zeros(n, np.int64)
        self.pending = False

    def send(self) -> None:
        if self.stateful:  # the transformer's calls are (B * context)-row matmuls: measured batch-invariant
            action, _ = self.policy.predict(self.obs, deterministic=True)
        else:
            action = predict_rows(lambda o: self.policy.predict(o, deterministic=True)[0], self.obs)
        self.vec.step_async(np.clip(action, -1, 1))
        self.pending = True

    def receive(self) -> list[tuple[int, EpisodeRecord]]:
        """Finish the step; record ended episodes and start the next starts in their sub-envs."""
        self.obs, _, terminated, truncated, _ = self.vec.step_wait()
        self.pending = False
        self.t += 1
        ended = self.active & (terminated | truncated)
        if not ended.any():
            return []
        finished = []
        for i in np.flatnonzero(ended):
            steps = int(self.t[i]) if terminated[i] else self.cfg.resolved_horizon
            record = EpisodeRecord(self.cfg.task, self.seeds[self.slot[i]], bool(terminated[i]), steps, self.perts[i])
            finished.append((int(self.slot[i]), record))
        restart = np.zeros(self.vec.num_envs, bool)
        for i in np.flatnonzero(ended):
            if self.queue:
                self.slot[i] = self.queue.pop(0)
                restart[i] = True
            else:
                self.active[i] = False  # nothing left: this sub-env is parked (no physics, render or encode)
        if not self.active.all():
            self.vec.park(~self.active)
        if restart.any():
            reset_seeds = [self.seeds[self.slot[i]] if restart[i] else None for i in range(self.vec.num_envs)]
            self.obs, _ = self.vec.reset(seed=reset_seeds, options={"reset_mask": restart})
            self.t[restart] = 0
            if self.stateful:
                self.policy.reset(restart)
            new_perts = self.vec.pixel_envs.get_attr("_perturbation_info")
            for i in np.flatnonzero(restart):
                self.perts[i] = new_perts[i]
        return finished
