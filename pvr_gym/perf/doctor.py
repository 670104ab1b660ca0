"""``pvr-gym doctor``: what this machine renders with, what the encoder runs on, which weights are here.

Each check gives a status (``ok``, ``warn``, ``FAIL``), what it found, and a one-line remedy for a
problem. ``FAIL`` means the main job (``pvr-gym bench`` on the offline default PVR) cannot run; the
command then exits non-zero.

Examples:
    >>> checks = run_checks()
    >>> print(format_checks(checks))
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

OK, WARN, FAIL = "ok", "warn", "FAIL"


@dataclasses.dataclass
class Check:
    name: str
    status: str
    found: str
    remedy: str = ""


def _gl_checks(render_profiles: tuple[str, ...], size: int, frames: int) -> list[Check]:
    out = [
        Check(
            "GL environment",
            OK,
            ", ".join(
                f"{k}={os.environ.get(k, '(unset)')}"
                for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "MUJOCO_EGL_DEVICE_ID")
            ),
        )
    ]
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    for i, profile in enumerate(render_profiles):
        try:
            env = MetaWorldPixelEnv("bin-picking", image_size=size, render_profile=profile)
            env.reset(seed=0)
            if i == 0:
                out.append(_gl_strings(env))
            start = time.perf_counter()
            for _ in range(frames):
                obs = env.renderer.render(env.unwrapped_metaworld.data)
            ms = 1000 * (time.perf_counter() - start) / frames
            blank = obs is None or int(obs.max()) == 0
            env.close()
        except Exception as exc:  # noqa: BLE001 -- the doctor reports every failure instead of dying
            out.append(
                Check(
                    f"render ({profile})",
                    FAIL,
                    f"{type(exc).__name__}: {exc}"[:300],
                    "install headless GL (sudo apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 "
                    "libosmesa6) or set MUJOCO_GL=egl / osmesa; see docs/install.md",
                )
            )
            continue
        if blank:
            out.append(Check(f"render ({profile})", FAIL, "frames are all black", "try MUJOCO_GL=osmesa"))
        else:
            out.append(Check(f"render ({profile}), {size} px", OK, f"{ms:.1f} ms per frame ({1000 / ms:.0f} frames/s)"))
    return out


def _gl_strings(env) -> Check:
    """Vendor and renderer of the GL context the env renders with (Mesa llvmpipe vs a GPU's EGL)."""
    try:
        from OpenGL import GL

        env.renderer.make_current()
        vendor = GL.glGetString(GL.GL_VENDOR)
        name = GL.glGetString(GL.GL_RENDERER)
        version = GL.glGetString(GL.GL_VERSION)
        text = " / ".join(x.decode() if isinstance(x, bytes) else str(x) for x in (vendor, name, version))
    except Exception as exc:  # noqa: BLE001
        return Check("GL renderer", WARN, f"could not query GL strings: {exc}"[:200])
    software = "llvmpipe" in text.lower() or "softpipe" in text.lower()
    remedy = (
        "software rendering (fine on CPU machines); on a GPU machine set MUJOCO_GL=egl and install the NVIDIA "
        "EGL driver (libnvidia-gl) to render on the GPU"
        if software
        else ""
    )
    return Check("GL renderer", OK, f"{os.environ.get('MUJOCO_GL', '?')}: {text}", remedy)


def _cpu_bf16() -> str:
    try:
        flags = Path("/proc/cpuinfo").read_text().split("flags", 2)[1].split("\n", 1)[0].split()
    except (OSError, IndexError):
        return "unknown"
    native = [f for f in ("amx_bf16", "avx512_bf16") if f in flags]
    return (
        f"native ({', '.join(native)})" if native else "emulated (no avx512_bf16 / amx_bf16: usually slower than fp32)"
    )


def _omp_check() -> Check:
    from pvr_gym.perf import omp

    policy = os.environ.get("OMP_WAIT_POLICY", "?")
    if omp.torch_was_loaded_first:
        return Check(
            "OpenMP wait",
            WARN,
            f"torch was imported before pvr_gym: its idle threads spin (OMP_WAIT_POLICY {policy} came too late)",
            "import pvr_gym before torch, or export OMP_WAIT_POLICY=PASSIVE (the evaluator is ~15% slower spinning)",
        )
    if policy.upper() != omp.WAIT_POLICY:
        return Check(
            "OpenMP wait",
            WARN,
            f"OMP_WAIT_POLICY={policy}: idle torch threads spin beside the encoder and the render workers",
            "unset OMP_WAIT_POLICY (pvr_gym then sets PASSIVE; the evaluator is ~15% slower spinning)",
        )
    return Check("OpenMP wait", OK, f"OMP_WAIT_POLICY={policy}: idle torch threads sleep")


def _torch_checks() -> list[Check]:
    try:
        import torch
    except Exception as exc:  # noqa: BLE001
        return [Check("torch", FAIL, f"cannot import torch: {exc}", "bash scripts/setup.sh")]
    out = [
        Check(
            "torch",
            OK,
            f"torch {torch.__version__}, CUDA build {torch.version.cuda or 'none'}, {torch.get_num_threads()} threads, "
            f"python {platform.python_version()}",
        ),
        Check("bf16 on CPU", OK, _cpu_bf16()),
        _omp_check(),
    ]
    if torch.cuda.is_available():
        for i in range(torch.cuda.device_count()):
            p = torch.cuda.get_device_properties(i)
            out.append(
                Check(
                    f"cuda:{i}",
                    OK,
                    f"{p.name}, {p.total_memory / 2**30:.0f} GiB, capability {p.major}.{p.minor}, "
                    f"bf16 {'yes' if torch.cuda.is_bf16_supported() else 'no'}",
                )
            )
    else:
        if torch.version.cuda is None:
            reason = "a CPU-only build of torch"
            remedy = (
                "for a GPU, a CUDA build: TORCH_SPEC='torch==2.14.1 torchvision==0.29.1 --index-url "
                "https://download.pytorch.org/whl/cu130' bash scripts/setup.sh"
            )
        else:
            reason = f"no GPU visible to this CUDA {torch.version.cuda} build"
            remedy = "on a GPU machine: check nvidia-smi and CUDA_VISIBLE_DEVICES; the CPU is fine for the main job"
        out.append(Check("accelerator", OK, f"none ({reason}): encoders run on the CPU", remedy))
    return out


def _weights_checks(verify: bool) -> list[Check]:
    from pvr_gym import encoders
    from pvr_gym.encoders import weights

    out = []
    present, missing = [], []
    for spec in encoders.list():
        if spec.random_weights or spec.weights is None:
            continue
        try:
            path = weights.resolve(spec.name, spec.weights)
        except weights.WeightsNotFoundError:
            missing.append(spec.name)
            if spec.name == encoders.DEFAULT_PVR:
                out.append(Check(f"weights {spec.name}", FAIL, "missing (the default PVR)", "bash scripts/setup.sh"))
            continue
        if not verify and spec.name != encoders.DEFAULT_PVR:
            present.append(f"{spec.name} (not verified)")
            continue
        try:
            _, status = weights.check(path, spec.weights, spec.name)
        except Exception as exc:  # noqa: BLE001
            bad = FAIL if spec.name == encoders.DEFAULT_PVR else WARN
            out.append(Check(f"weights {spec.name}", bad, str(exc)[:300], f"pvr-gym pvr download {spec.name}"))
            continue
        present.append(f"{spec.name} ({status})")
    out.append(Check("PVR weights here", OK, ", ".join(present) or "none"))
    if missing:
        out.append(
            Check(
                "PVR weights missing",
                OK,
                f"{len(missing)}: {', '.join(missing)}",
                "pvr-gym pvr sources lists where each comes from; pvr-gym pvr download NAME / import NAME FILE",
            )
        )
    return out


def _lock_check() -> Check:
    """Whether the installed packages are a lock's pins: what records name as ``versions["lock"]``."""
    from pvr_gym.lockfile import lock_status

    status = lock_status()
    if status.lock:
        return Check("lock", OK, f"{status.describe()}; records name lock {status.label}")
    return Check(
        "lock",
        WARN,
        status.describe(),
        "bash scripts/setup.sh installs requirements/cpu.lock; records made outside it are verified within "
        "tolerance, not identical (docs/install.md)",
    )


def run_checks(
    render_profiles: tuple[str, ...] = ("fast", "benchmark"),
    size: int = 224,
    frames: int = 20,
    verify_weights: bool = True,
    progress: Callable[[str], None] | None = None,
) -> list[Check]:
    """Every check, in order: GL and rendering, torch and the accelerator, the lock, PVR weights."""
    say = progress or (lambda _m: None)
    say("rendering")
    checks = _gl_checks(render_profiles, size, frames)
    say("torch and accelerator")
    checks += _torch_checks()
    checks.append(_lock_check())
    say("PVR weights")
    checks += _weights_checks(verify_weights)
    return checks


def format_checks(checks: list[Check]) -> str:
    lines = ["| check | status | found | remedy |", "|---|---|---|---|"]
    lines += [f"| {c.name} | {c.status} | {c.found} | {c.remedy} |" for c in checks]
    failed = [c.name for c in checks if c.status == FAIL]
    lines.append("")
    lines.append(f"FAILED: {', '.join(failed)}" if failed else "all needed for the main job works")
    return "\n".join(lines)


def exit_code(checks: list[Check]) -> int:
    return 1 if any(c.status == FAIL for c in checks) else 0
