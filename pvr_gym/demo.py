"""`pvr-gym demo`: a scripted-expert rollout in a PVR env, reported (the quick look before `pvr-gym bench`)."""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np


@dataclasses.dataclass
class EpisodeReport:
    seed: int
    success: bool
    success_step: int | None
    steps: int
    seconds: float


def expert_rollouts(env_id: str, episodes: int = 2, seed: int = 0, **make_kwargs) -> tuple[list[EpisodeReport], dict]:
    """Run MetaWorld's scripted expert in a ``PVR-*`` env; returns per-episode reports and obs shapes."""
    import gymnasium as gym
    from metaworld.policies import ENV_POLICY_MAP

    # MetaWorld's experts warn that their gains exceed the action range; the env clips, as intended.
    warnings.filterwarnings("ignore", message="Constant.*may be too high", category=UserWarning)
    env = gym.make(env_id, **make_kwargs)
    policy = ENV_POLICY_MAP[env.unwrapped.task.env_name]()
    reports, shapes = [], {}
    for ep in range(episodes):
        start = time.perf_counter()
        obs, info = env.reset(seed=seed + ep)
        shapes = {k: (tuple(v.shape), str(v.dtype)) for k, v in obs.items()}
        success_step, terminated, truncated = None, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.get_action(info["state"]))
            if info["success"] and success_step is None:
                success_step = info["step"]
        reports.append(
            EpisodeReport(seed + ep, success_step is not None, success_step, info["step"], time.perf_counter() - start)
        )
    env.close()
    return reports, shapes


def format_reports(env_id: str, reports: list[EpisodeReport], shapes: dict) -> str:
    lines = [f"{env_id}: scripted expert, {len(reports)} episode(s)"]
    lines.append("observation: " + ", ".join(f"{k} {s} {d}" for k, (s, d) in shapes.items()))
    lines.append("| episode seed | success | first success step | steps | env steps/s |")
    lines.append("|---:|:---:|---:|---:|---:|")
    for r in reports:
        lines.append(
            f"| {r.seed} | {'yes' if r.success else 'no'} | {r.success_step if r.success_step is not None else '-'} "
            f"| {r.steps} | {r.steps / r.seconds:.1f} |"
        )
    rate = np.mean([r.success for r in reports])
    lines.append(f"success rate: {rate:.0%}")
    return "\n".join(lines)
