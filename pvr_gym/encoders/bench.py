"""``pvr-gym pvr bench``: img/s of a PVR at batch 1 and batch N, fp32 and bf16, through the zoo's
wrapper (uint8 in, preprocessing included) against a plain forward of the same network on an
already-preprocessed tensor, measured in the same run (alternating, best of three each)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch


@dataclasses.dataclass
class BenchRow:
    pvr: str
    dtype: str
    batch: int
    plain_ips: float
    wrapper_ips: float
    preprocess_ms: float = 0.0

    @property
    def preprocess_share(self) -> float:
        """The wrapper's own work (uint8 -> normalised tensor) as a share of a plain forward."""
        return self.preprocess_ms / 1000 / (self.batch / self.plain_ips)

    @property
    def overhead(self) -> float:
        return self.plain_ips / self.wrapper_ips - 1.0


def _rate(fn, items: int, seconds: float) -> float:
    fn()
    done, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or done == 0:
        fn()
        done += items
    return done / elapsed


def bench(
    name: str, batches=(1, 8), dtypes=("fp32", "bf16"), seconds: float = 3.0, device: str = "cpu"
) -> list[BenchRow]:
    """Measure one PVR (random weights stand in when its weights are not here: speed is the same)."""
    from . import get_spec, load, weights_available

    spec = get_spec(name)
    rows = []
    for dtype in dtypes:
        if weights_available(name):
            enc = load(name, device=device, dtype=dtype)
        else:
            enc = (
                load(name, device=device, dtype=dtype, weights=None)
                if spec.random_weights
                else _random(spec, device, dtype)
            )
        enc.max_batch = None  # measure the batch as given
        size = spec.preprocessing.input_size
        for batch in batches:
            shape = (batch, spec.frames, size, size, 3) if spec.frames > 1 else (batch, size, size, 3)
            images = np.random.default_rng(0).integers(0, 255, shape, dtype=np.uint8)
            x = enc.preprocess(images)
            autocast = torch.autocast(enc.device.type, dtype=torch.bfloat16, enabled=dtype != "fp32")

            def plain(x=x, autocast=autocast, enc=enc):
                with torch.inference_mode(), autocast:
                    enc.backbone(x)

            def wrapped(images=images, enc=enc):
                enc(images)

            # Alternate the two, best of 3 each: this shared CPU's speed drifts by 10-20% between runs.
            plain_r, wrapped_r = [], []
            for _ in range(3):
                plain_r.append(_rate(plain, batch, seconds / 3))
                wrapped_r.append(_rate(wrapped, batch, seconds / 3))
            pre = []
            for _ in range(20):
                t0 = time.perf_counter()
                enc.preprocess(images)
                pre.append(time.perf_counter() - t0)
            rows.append(BenchRow(name, dtype, batch, max(plain_r), max(wrapped_r), 1000 * float(np.median(pre))))
    return rows


def _random(spec, device, dtype):
    """The PVR's architecture with random weights, for timing only."""
    from .base import PVREncoder

    backbone = spec.build(spec, None)
    return PVREncoder(
        backbone, spec.preprocessing, spec.name, spec.global_dim, spec.token_dim, device, dtype, frames=spec.frames
    )


def format_rows(rows: list[BenchRow]) -> str:
    lines = [
        "| PVR | dtype | batch | plain forward img/s | pvr-gym encoder img/s | wrapper overhead |",
        "|---|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r.pvr} | {r.dtype} | {r.batch} | {r.plain_ips:.1f} | {r.wrapper_ips:.1f} | {r.overhead:+.1%} |"
        for r in rows
    ]
    return "\n".join(lines)
