"""What machine a run was made on, and whether two runs were made on the same *kind* of machine.

The benchmark is deterministic on one machine kind: same software, same CPU instruction set, same
device. Across kinds the kernels differ (PyTorch and ONNX Runtime dispatch AVX2, AVX-512 or AMX code
paths; the software renderer JIT-compiles for the host CPU), renders and features differ in the last
bits and a few borderline episodes flip. So a rerun can be held to *identical* only on the record's
own kind; elsewhere it is held to a tolerance (:func:`allowed_flips`).

The kind is the CPU architecture, model, numerics-relevant instruction-set flags and core count (the
thread count can change a reduction's order), plus device, GPU, dtype and runtime. The kernel build in ``platform`` is not part of it (two hosts with one kernel build
can have different CPUs, and a kernel update does not change a matrix product). Records written before
pvr-gym recorded the CPU (2026-12-18) have no kind: they are compared as another kind.

Examples:
    >>> m = machine_info("cpu", "fp32", "onnx")
    >>> same_kind(m, m)
    True
"""

from __future__ import annotations

import functools
import math
import os
import platform
from pathlib import Path
from typing import Any

# The flags that select a different code path in the numeric kernels (matrix products, convolutions,
# software rendering). Others (crypto, virtualisation) do not change a result.
ISA_FLAGS = (
    "sse4_1",
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "f16c",
    "avx512f",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
    "avx_vnni",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
    "asimd",  # aarch64
    "sve",
)
KIND_FIELDS = ("arch", "cpu_model", "isa", "cpus", "device", "gpu", "dtype", "runtime")


@functools.cache
def cpu_info() -> dict[str, Any]:
    """This CPU: architecture, model name, the numerics-relevant ISA flags, and PyTorch's dispatch level."""
    import torch

    model, flags = "", set[str]()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key == "model name" and not model:
                model = value.strip()
            elif key in ("flags", "Features") and not flags:
                flags = set(value.split())
    return {
        "arch": platform.machine(),
        "cpu_model": model or platform.processor() or "unknown",
        "isa": [f for f in ISA_FLAGS if f in flags],
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def machine_info(device: str, dtype: str | None = None, runtime: str | None = None) -> dict[str, Any]:
    """The ``machine`` of a results folder, a submission and a verification record."""
    import torch

    info: dict[str, Any] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "device": device,
        "torch": torch.__version__,
        **cpu_info(),
    }
    if dtype is not None:
        info["dtype"] = dtype
    if runtime is not None:
        info["runtime"] = runtime
    if device.startswith("cuda") and torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    return info


def machine_kind(machine: dict[str, Any]) -> tuple | None:
    """The fields that decide whether a rerun must be identical; ``None`` for a record made before
    pvr-gym recorded the CPU (its kind is unknown)."""
    if not isinstance(machine, dict) or "isa" not in machine or "cpu_model" not in machine:
        return None
    return tuple(
        tuple(machine[k]) if isinstance(machine.get(k), list) else machine.get(k, "torch" if k == "runtime" else None)
        for k in KIND_FIELDS
    )


def same_kind(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two machines are of one kind (both known and equal)."""
    ka, kb = machine_kind(a), machine_kind(b)
    return ka is not None and ka == kb


def describe(machine: dict[str, Any], short: bool = False) -> str:
    """One line for a person: ``x86_64 Intel(R) Xeon(R) Processor, AVX512+AMX, cpu/onnx fp32``
    (``short``: ``x86_64 AVX512+AMX cpu/onnx``, for a table cell)."""
    run = f"{machine.get('device', '?')}/{machine.get('runtime', 'torch')}"
    if machine_kind(machine) is None:
        kernel = str(machine.get("platform", "?")).split("-x86_64")[0].split("-aarch64")[0]
        return f"{'-'.join(kernel.split('-')[-2:]) if short else kernel}, CPU not recorded, {run}"
    isa = set(machine["isa"])
    level = "AVX512" if "avx512f" in isa else "AVX2" if "avx2" in isa else "SVE" if "sve" in isa else "base ISA"
    level += "+AMX" if "amx_tile" in isa else ""
    if short:
        return f"{machine['arch']} {level} {run}"
    gpu = f" ({machine['gpu']})" if machine.get("gpu") else ""
    return f"{machine['arch']} {machine['cpu_model']}, {level}, {run}{gpu} {machine.get('dtype', '')}".rstrip()


# Across machine kinds an episode's success flips with about this probability. Measured on the only pair of
# kinds seen so far (records of platform fc-v2771, CPU not recorded, rerun on an AVX-512 + AMX Xeon, fc-v2836).
# 2026-12-18 (afternoon): the main job 3 of 48 paired episodes; verification draws of the quick and robustness
# submissions 1 of 8 and 2 of 10 (the recheck of their first records), 0 of 8 and 4 of 20 (their
# re-verification, seeds 20261222 and 20261223): 10 of 94. 2026-12-18 (night): robustness v2's global+te, the
# same protocol as v1's, run on fc-v2836, against v1's global+te records: 45 of 300 (10 of them are the draw
# counted above, with 2 flips). Pooled without the overlap: 53 of 384.
CROSS_KIND_FLIP_RATE = 53 / 384
FALSE_REFUTATION_RATE = 0.01


def allowed_flips(episodes: int, rate: float = CROSS_KIND_FLIP_RATE, alpha: float = FALSE_REFUTATION_RATE) -> int:
    """The most success flips a rerun of ``episodes`` episodes on another machine kind may show and still
    count as within tolerance: the smallest ``k`` with P(Binomial(episodes, rate) > k) <= ``alpha``, so an
    honest submission is refuted on another kind with probability at most ``alpha``.

    Examples:
        >>> [allowed_flips(n) for n in (4, 8, 12, 48)]
        [2, 4, 5, 13]
    """
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    tail = 1.0
    for k in range(episodes + 1):
        tail -= math.comb(episodes, k) * rate**k * (1 - rate) ** (episodes - k)
        if tail <= alpha:
            return k
    return episodes
