"""``pvr-gym throughput``: where the time goes, measured in one run.

Rows: physics only; one pixel env (render); the render workers alone (R, frames/s with every
sub-env in its own process); the encoder alone (E, batched img/s); the naive loop (one env,
one encoder call per step, as most research code does); and the batched vector pipeline.
the batched vector pipeline (render every sub-env, then encode); and the overlapped pipeline (two
groups of sub-envs alternate, one renders while the other is encoded: :mod:`pvr_gym.pvr_env.overlap`).
Where rendering and encoding share the CPU the ceiling is 1 / (1/R + 1/E); where the encoder runs off
the CPU (a GPU, or ``simulate_encoder_ms``) it is min(R, E), which only the overlapped pipeline can
approach. The target is >= 80% of the ceiling.

Examples:
    >>> rows = measure(task="BinPicking", pvr="efficientnet-lite2", num_envs=4, seconds=3)
    >>> print(format_table(rows))
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import numpy as np

from pvr_gym.defaults import DEFAULT_PVR, DEFAULT_RENDER_PROFILE
from pvr_gym.pvr_env.config import PVREnvConfig


@dataclasses.dataclass
class Row:
    name: str
    steps_per_s: float | None
    frames_per_s: float | None
    note: str = ""


def _encode_n(enc, frames: np.ndarray, n: int) -> int:
    """Encode ``frames`` once; count ``n`` items (the frames one env step encodes)."""
    enc(frames, tokens=False)
    return n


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
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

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
    pvr: str = DEFAULT_PVR,
    num_envs: int = 4,
    seconds: float = 4.0,
    render_profile: str = DEFAULT_RENDER_PROFILE,
    device: str = "cpu",
    dtype: str = "fp32",
    runtime: str | None = None,
    progress: Callable[[str], None] | None = None,
    simulate_encoder_ms: float | None = None,
    rows_wanted: tuple[str, ...] | None = None,
) -> list[Row]:
    """Measure every row of the throughput table in this process, one after another.

    ``simulate_encoder_ms`` replaces the encoder by a :class:`~pvr_gym.pvr_env.overlap.SimulatedEncoder` that
    sleeps that many ms per batch of ``num_envs`` frames (no CPU, like an accelerator), so the
    overlapped pipeline can be measured on a CPU machine. ``rows_wanted`` picks the rows.
    ``runtime`` (``auto``, ``torch``, ``onnx``) is the encoder's backbone runtime; None measures the
    encoder row on both runtimes side by side (where ONNX Runtime applies) and runs the env rows on ``auto``.
    """
    from gymnasium.vector import AsyncVectorEnv

    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv
    from pvr_gym.pvr_env.factory import encoder_for, wrap_features
    from pvr_gym.pvr_env.overlap import SimulatedEncoder, closed_loop_rate, group_sizes
    from pvr_gym.pvr_env.vector import PVRVectorEnv, default_context

    rows_wanted = ROWS if rows_wanted is None else tuple(rows_wanted)
    unknown = set(rows_wanted) - set(ROWS)
    if unknown:
        raise ValueError(f"unknown throughput row(s) {sorted(unknown)}; valid: {', '.join(ROWS)}")
    say = progress or (lambda _msg: None)
    cfg = PVREnvConfig.from_kwargs(
        task=task, pvr=pvr, render_profile=render_profile, device=device, dtype=dtype, runtime=runtime or "auto"
    )
    rows: list[Row] = []
    rng = np.random.default_rng(0)

    def act(obs: dict) -> np.ndarray:
        return rng.uniform(-1, 1, (len(obs["proprio"]), 4)).astype(np.float32)

    if "physics" in rows_wanted:
        say("physics only")
        phys = _physics_rate(cfg, seconds)
        rows.append(Row("physics only (no rendering)", phys, None, "MetaWorld step"))

    if "pixel" in rows_wanted:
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

    real = encoder_for(cfg)
    frames = _rendered_frames(cfg, num_envs)  # real frames: what the pipeline encodes
    if simulate_encoder_ms is not None:
        say("encoder alone")
        encoder = SimulatedEncoder(simulate_encoder_ms, num_envs, real.global_dim)
        enc_note = f"simulated: sleeps {simulate_encoder_ms:g} ms per batch of {num_envs}, no CPU"
        enc_ips = _rate(lambda: (encoder(frames, tokens=False), num_envs)[1], seconds)
        rows.append(Row(f"encoder alone (E), batch {num_envs}", None, enc_ips, enc_note))
    else:
        encoder = real
        enc_ips = _encoder_rows(cfg, real, frames, num_envs, seconds, runtime is None, rows, say)
    off_cpu = simulate_encoder_ms is not None or device.startswith("cuda")
    ceiling = min(render_fps, enc_ips) if off_cpu else 1.0 / (1.0 / render_fps + 1.0 / enc_ips)
    rule = "min(R, E)" if off_cpu else "1/(1/R + 1/E)"
    serial = 1.0 / (1.0 / render_fps + 1.0 / enc_ips)

    naive = None
    if "naive" in rows_wanted:
        say("naive loop")
        naive = _single_env_rate(lambda: wrap_features(MetaWorldPixelEnv(**cfg.pixel_kwargs()), cfg, encoder), seconds)
        rows.append(Row("naive: 1 env, encode every step", naive, naive, "batch-1 encoder call per step"))

    def note(fps: float) -> str:
        text = f"{fps / ceiling:.0%} of {rule} = {ceiling:.1f}"
        if off_cpu:
            text += f"; render-then-encode bound 1/(1/R + 1/E) = {serial:.1f}"
        return text + (f"; {fps / naive:.1f}x naive" if naive else "")

    if "batched" in rows_wanted:
        say(f"batched pipeline ({num_envs} envs)")
        vec = PVRVectorEnv(cfg, num_envs, encoder=encoder)
        v_steps = closed_loop_rate([vec], act, seconds)
        vec.close()
        rows.append(
            Row(f"batched pipeline, {num_envs} envs (render, then encode)", v_steps / num_envs, v_steps, note(v_steps))
        )

    if "overlapped" in rows_wanted and num_envs >= 2:
        sizes = group_sizes(num_envs, 2)
        say(f"overlapped pipeline (groups of {' + '.join(map(str, sizes))})")
        groups = [PVRVectorEnv(cfg, n, encoder=encoder) for n in sizes]
        o_steps = closed_loop_rate(groups, act, seconds)
        for g in groups:
            g.close()
        name = f"overlapped pipeline, {num_envs} envs in groups of {' + '.join(map(str, sizes))}"
        rows.append(Row(name, o_steps / num_envs, o_steps, note(o_steps)))
    return rows


def _encoder_rows(cfg, real, frames, num_envs: int, seconds: float, both: bool, rows: list[Row], say) -> float:
    """The encoder-alone row(s): the pipeline's runtime, and with ``both`` the other runtime beside it
    (PyTorch eager vs ONNX Runtime, same frames, same batch, one run). Returns the pipeline encoder's img/s."""
    from pvr_gym import encoders
    from pvr_gym.pvr_env.factory import encoder_for

    spec = encoders.get_spec(cfg.pvr)
    onnx_applies = encoders.resolve_runtime("auto", "cnn", cfg.device, cfg.dtype, spec.frames) == "onnx"
    runtimes = ["torch", "onnx"] if both and onnx_applies else [real.runtime]
    encs = {}
    for rt in runtimes:
        enc = real if rt == real.runtime else encoder_for(cfg.replace(runtime=rt))
        encs[enc.runtime] = enc
    # Interleaved rounds, median per runtime: a shared machine's speed drifts within seconds, and a
    # side-by-side ratio must not be the drift's.
    rounds = 3 if len(encs) > 1 else 1
    samples: dict[str, list[float]] = {rt: [] for rt in encs}
    for r in range(rounds):
        for rt, enc in encs.items():
            say(f"encoder alone ({rt}, round {r + 1}/{rounds})")
            samples[rt].append(_rate(functools.partial(_encode_n, enc, frames, num_envs), seconds / rounds))
    rates = {rt: float(np.median(v)) for rt, v in samples.items()}
    base = rates.get("torch")
    for rt, ips in rates.items():
        note = f"{cfg.pvr}, {cfg.device}, {cfg.dtype}, {rt} runtime"
        if base and rt != "torch":
            note += f": {ips / base:.2f}x PyTorch eager"
        if rt == real.runtime and len(rates) > 1:
            note += " (the env rows use this one)"
        rows.append(Row(f"encoder alone (E), batch {num_envs}, {rt}", None, ips, note))
    return rates[real.runtime]


ROWS = ("physics", "pixel", "render", "encoder", "naive", "batched", "overlapped")


def _rendered_frames(cfg: PVREnvConfig, n: int) -> np.ndarray:
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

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
