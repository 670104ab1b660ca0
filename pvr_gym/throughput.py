"""``pvr-gym throughput``: where the time goes, measured in one run.

Rows: physics only; one pixel env (render); the render workers alone (R, frames/s with every
sub-env in its own process); the encoder alone (E, batched img/s); the naive loop (one env,
one encoder call per step, as most research code does); and the batched vector pipeline.
Where rendering and encoding share the CPU the pipeline's ceiling is 1 / (1/R + 1/E); where the
encoder runs on a GPU it is min(R, E). The target is >= 80% of that ceiling.

Example:
    >>> rows = measure(task="BinPicking", pvr="efficientnet-lite2", num_envs=4, seconds=3)
    >>> print(format_table(rows))
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import numpy as np

from .config import PVREnvConfig


@dataclasses.dataclass
class Row:
    name: str
    steps_per_s: float | None
    frames_per_s: float | None
    note: str = ""


def _rate(step: Callable[[], int], seconds: float, warmup: int = 2) -> float:
    """Items per second of ``step`` (which returns how many items it did), after a warm-up."""
    for _ in range(warmup):
        step()
    done, start = 0, time.perf_counter()
    while True:
        done += step()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return done / elapsed


def _physics_rate(cfg: PVREnvConfig, seconds: float) -> float:
    from .envs.pixel_env import MetaWorldPixelEnv

    env = MetaWorldPixelEnv(**cfg.pixel_kwargs())
    env.reset(seed=0)
    mw, rng = env.unwrapped_metaworld, np.random.default_rng(0)

    def step() -> int:
        if mw.curr_path_length >= mw.max_path_length:
            mw.reset()
        mw.step(rng.uniform(-1, 1, 4).astype(np.float32))
        return 1

    rate = _rate(step, seconds)
    env.close()
    return rate


def _single_env_rate(make: Callable, seconds: float) -> float:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> int:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if terminated or truncated:
            env.reset()
        return 1

    rate = _rate(step, seconds)
    env.close()
    return rate


def _vector_rate(vec, num_envs: int, seconds: float) -> float:
    vec.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> int:
        vec.step(rng.uniform(-1, 1, (num_envs, 4)).astype(np.float32))
        return 1

    return _rate(step, seconds)


def measure(
    task: str = "BinPicking",
    pvr: str = "efficientnet-lite2",
    num_envs: int = 4,
    seconds: float = 4.0,
    render_profile: str = "benchmark",
    device: str = "cpu",
    dtype: str = "fp32",
    progress: Callable[[str], None] | None = None,
) -> list[Row]:
    """Measure every row of the throughput table in this process, one after another."""
    import gymnasium as gym
    from gymnasium.vector import AsyncVectorEnv

    from .envs.pixel_env import MetaWorldPixelEnv
    from .factory import encoder_for, make_pvr_env
    from .vector import PVRVectorEnv, default_context

    say = progress or (lambda _msg: None)
    cfg = PVREnvConfig.from_kwargs(task=task, pvr=pvr, render_profile=render_profile, device=device, dtype=dtype)
    rows: list[Row] = []

    say("physics only")
    phys = _physics_rate(cfg, seconds)
    rows.append(Row("physics only (no rendering)", phys, None, "MetaWorld step"))

    say("pixel env")
    pix = _single_env_rate(functools.partial(MetaWorldPixelEnv, **cfg.pixel_kwargs()), seconds)
    rows.append(Row("pixel env, 1 process", pix, pix, f"render profile {render_profile!r}"))

    say(f"render workers alone ({num_envs} processes)")
    workers = AsyncVectorEnv(
        [functools.partial(MetaWorldPixelEnv, **cfg.pixel_kwargs())] * num_envs,
        shared_memory=True,
        copy=False,
        context=default_context(),
    )
    r_steps = _vector_rate(workers, num_envs, seconds)
    workers.close()
    render_fps = r_steps * num_envs
    rows.append(Row(f"render workers alone (R), {num_envs} envs", r_steps, render_fps, "no encoding"))

    say("encoder alone")
    encoder = encoder_for(cfg)
    frames = _rendered_frames(cfg, num_envs)  # real frames: what the pipeline encodes
    enc_ips = _rate(lambda: (encoder(frames, tokens=False), num_envs)[1], seconds)
    rows.append(Row(f"encoder alone (E), batch {num_envs}", None, enc_ips, f"{pvr}, {device}, {dtype}"))

    say("naive loop")
    naive = _single_env_rate(lambda: make_pvr_env(**dataclasses.asdict(cfg)), seconds)
    rows.append(Row("naive: 1 env, encode every step", naive, naive, "batch-1 encoder call per step"))

    say(f"batched pipeline ({num_envs} envs)")
    vec = PVRVectorEnv(cfg, num_envs, encoder=encoder)
    v_steps = _vector_rate(vec, num_envs, seconds)
    vec.close()
    pipe_fps = v_steps * num_envs
    on_gpu = device.startswith("cuda")
    ceiling = min(render_fps, enc_ips) if on_gpu else 1.0 / (1.0 / render_fps + 1.0 / enc_ips)
    rule = "min(R, E)" if on_gpu else "1/(1/R + 1/E)"
    rows.append(
        Row(
            f"batched pipeline, {num_envs} envs",
            v_steps,
            pipe_fps,
            f"{pipe_fps / ceiling:.0%} of ceiling {ceiling:.1f} = {rule}; {pipe_fps / naive:.1f}x naive",
        )
    )
    del gym
    return rows


def _rendered_frames(cfg: PVREnvConfig, n: int) -> np.ndarray:
    from .envs.pixel_env import MetaWorldPixelEnv

    env = MetaWorldPixelEnv(**cfg.pixel_kwargs())
    frames = np.stack([env.reset(seed=i)[0]["image"] for i in range(n)])
    env.close()
    return frames


def format_table(rows: list[Row]) -> str:
    """A plain-text table (also valid Markdown)."""

    def fmt(x: float | None) -> str:
        return "-" if x is None else f"{x:,.1f}"

    lines = ["| stage | env steps/s | frames/s | note |", "|---|---:|---:|---|"]
    lines += [f"| {r.name} | {fmt(r.steps_per_s)} | {fmt(r.frames_per_s)} | {r.note} |" for r in rows]
    return "\n".join(lines)
