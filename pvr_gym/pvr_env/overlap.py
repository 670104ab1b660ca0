"""Overlapping rendering with encoding: sub-envs in two groups, one renders while the other is encoded.

``PVRVectorEnv.step`` renders every sub-env, then encodes every frame. With the encoder on an
accelerator the render workers idle while it encodes and it idles while they render, so the rate is
``1 / (1/R + 1/E)`` (R: frames/s of the render workers, E: of the encoder). Two groups of sub-envs,
each its own :class:`~pvr_gym.pvr_env.vector.PVRVectorEnv` sharing one encoder, alternate: group A's workers
step and render while the main process encodes group B's frames and runs the policy on them, then the
other way round. That approaches ``min(R, E)``, and every sub-env still sees its own observation before
its next action (a closed loop), so the observations are the single env's for the same seeds.

Where rendering and encoding share the CPU the overlap buys nothing (both compete for the same cores),
so :func:`should_overlap` turns it on only for an encoder that is not on the CPU (or a simulated one).

Examples:
    >>> from pvr_gym.baselines import evaluate
    >>> records, secs = evaluate(policy, cfg, seeds=range(20), num_envs=8)  # overlaps on cuda by itself
"""

from __future__ import annotations

import time
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np


def should_overlap(encoder, num_envs: int) -> bool:
    """Overlap when there are two groups to alternate and the encoder does not run on the render cores."""
    device = getattr(encoder, "device", None)
    return num_envs >= 2 and getattr(device, "type", str(device)) != "cpu"


def group_sizes(num_envs: int, groups: int = 2) -> list[int]:
    """Split ``num_envs`` sub-envs into ``groups`` groups as evenly as possible (larger ones first).

    >>> group_sizes(5, 2)
    [3, 2]
    """
    if num_envs < 1 or groups < 1:
        raise ValueError(f"need num_envs >= 1 and groups >= 1, got {num_envs} and {groups}")
    groups = min(groups, num_envs)
    base, extra = divmod(num_envs, groups)
    return [base + (1 if g < extra else 0) for g in range(groups)]


class SimulatedEncoder:
    """Stands in for an accelerator: sleeps instead of computing, so it uses no CPU.

    It sleeps ``ms_per_batch`` for a batch of ``batch`` frames and proportionally for other batch sizes
    (an accelerator running at its throughput), and returns zero features of ``like``'s widths.
    ``pvr-gym throughput --simulate-encoder-ms MS`` uses it to measure the overlap on a CPU machine.
    """

    is_video = False
    frames = 1
    name = "simulated"
    dtype_name = "fp32"

    def __init__(
        self, ms_per_batch: float, batch: int, global_dim: int = 1280, num_tokens: int = 49, token_dim: int = 1280
    ):
        if ms_per_batch < 0 or batch < 1:
            raise ValueError(f"need ms_per_batch >= 0 and batch >= 1, got {ms_per_batch} and {batch}")
        self.ms_per_frame = ms_per_batch / batch
        self.global_dim, self.num_tokens, self.token_dim = global_dim, num_tokens, token_dim
        self.device = SimpleNamespace(type="simulated")

    def frames_per_s(self) -> float:
        return float("inf") if self.ms_per_frame == 0 else 1000.0 / self.ms_per_frame

    def __call__(self, images: np.ndarray, tokens: bool = False):
        import torch

        n = len(images)
        time.sleep(self.ms_per_frame * n / 1000.0)
        out = SimpleNamespace(global_=torch.zeros(n, self.global_dim), tokens=None)
        if tokens:
            out.tokens = torch.zeros(n, self.num_tokens, self.token_dim)
        return out


def closed_loop_rate(groups: list, act: Callable[[dict], np.ndarray], seconds: float, warmup_steps: int = 2) -> float:
    """Sub-env steps per second of a closed loop over ``groups`` (vector envs with ``step_async`` /
    ``step_wait``), alternating them: group g is sent its actions, then the next group is received.
    One group is the plain render-then-encode loop."""
    obs = [g.reset(seed=1000 * i)[0] for i, g in enumerate(groups)]
    for i, g in enumerate(groups):
        g.step_async(act(obs[i]))
    steps, start, k = 0, None, 0
    while True:
        for i, g in enumerate(groups):
            obs[i], *_ = g.step_wait()
            g.step_async(act(obs[i]))
            k += 1
            if start is None and k >= warmup_steps * len(groups):
                start = time.perf_counter()
            elif start is not None:
                steps += g.num_envs
        if start is not None and (elapsed := time.perf_counter() - start) >= seconds:
            for g in groups:
                g.step_wait()
            return steps / elapsed
