"""Encoder runtimes: a PVR's backbone in PyTorch eager, or exported once to ONNX Runtime (CPU).

On this project's CPUs the CNN PVRs are encoder-bound, and ONNX Runtime runs their backbones about
twice as fast as PyTorch eager (``pvr-gym throughput`` prints both rows). The export happens once per
(PVR, weights, input size, software versions) and is cached under ``$PVR_GYM_HOME/onnx``; every new
export is **verified** against PyTorch on fixed inputs before it is used. A cached graph is used only if
its record carries an HMAC of its bytes under this user's own key (:func:`cache_key`, kept outside the
home), so a graph planted in a shared home is exported again, even one that passes every numeric check
by knowing its inputs; it is then verified again too. A missing ``onnxruntime``,
a failed export or a verification above :data:`ONNX_TOLERANCE` warns (:class:`RuntimeFallbackWarning`)
and leaves the encoder on PyTorch: nothing is lost but speed.

Preprocessing (resize, normalisation) stays in PyTorch either way; only the backbone changes.

Examples:
    >>> enc = encoders.load("efficientnet-lite2", runtime="onnx")
    >>> enc.runtime
    'onnx'
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..atomic import atomic_path, atomic_write_text
from ..hashing import content_key

RUNTIMES = ("auto", "torch", "onnx")
# What "auto" picks on a CPU in fp32, by PVR family (measured: `pvr-gym throughput`, docs/performance.md): CNN
# backbones run ~2x faster in ONNX Runtime; ViT-B/16 is GEMM-bound and gains nothing at batch >= 4.
CPU_RUNTIME_BY_FAMILY = {"cnn": "onnx", "vit": "torch", "video": "torch"}
ONNX_OPSET = 17
# Largest |onnx - torch| over the verification batch, relative to max |torch|, per output. Measured
# on the offline CNNs: 1e-6 to 5e-6 (float32 reassociation); a wrong export is off by O(1).
ONNX_TOLERANCE = 1e-4
EXPORT_FORMAT = 1  # bump when the exported graph's interface changes
SPIN_WAIT = False
DATA_PARALLEL = True  # batches split over single-threaded sessions (see OnnxBackbone)


class RuntimeFallbackWarning(UserWarning):
    """ONNX Runtime was asked for (or chosen by ``auto``) but the encoder stays on PyTorch."""


class OnnxCacheWarning(UserWarning):
    """A cached ONNX graph no longer matches its PyTorch backbone (changed after export): it is re-exported."""


def onnx_unsupported(device: str | torch.device, dtype: str, frames: int = 1) -> str | None:
    """Why ONNX Runtime cannot run an encoder here, or ``None`` when it can: the one rule, used by an
    explicit request (an error), by ``auto`` and by a suite's preference (both fall back to PyTorch)."""
    if torch.device(device).type != "cpu":
        return f"runtime 'onnx' runs on the CPU only, not device {str(device)!r}; use runtime='torch'"
    if dtype != "fp32":
        return f"runtime 'onnx' runs fp32 only, not dtype {dtype!r}; use runtime='torch' for {dtype}"
    if frames > 1:
        return "runtime 'onnx' supports image PVRs only; video PVRs run on runtime='torch'"
    return None


def resolve_runtime(requested: str, family: str, device: str | torch.device, dtype: str, frames: int = 1) -> str:
    """The runtime an encoder will try: ``torch`` or ``onnx`` (``auto``: by family on CPU fp32)."""
    if requested not in RUNTIMES:
        raise ValueError(f"unknown runtime {requested!r}; valid: {', '.join(RUNTIMES)}")
    why_not = onnx_unsupported(device, dtype, frames)
    if requested == "onnx":
        if why_not:
            raise ValueError(why_not)
        return "onnx"
    if requested == "torch" or why_not:
        return "torch"
    return CPU_RUNTIME_BY_FAMILY.get(family, "torch")


def cache_key() -> bytes:
    """This user's secret for the ONNX cache: 32 random bytes in ``$PVR_GYM_KEY_DIR`` (default
    ``~/.config/pvr-gym``), a ``0700`` folder outside ``$PVR_GYM_HOME``, made on first use.

    The cache may sit in a home others can write (a shared ``$PVR_GYM_HOME``). A graph there is used only
    if its record carries this key's HMAC of the graph's bytes, which only this user's own exports can
    write: a planted graph, even one that passes the numeric check (a graph can tell rendered frames from
    the check's inputs), is exported again instead."""
    import os

    path = cache_key_path()
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    try:
        key = path.read_bytes()
        if len(key) == 32:
            return key
    except OSError:
        pass
    key = os.urandom(32)
    tmp = folder / f"onnx-cache.key.{os.getpid()}.partial"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key)
    os.replace(tmp, path)
    return key


def cache_key_path() -> Path:
    import os

    return Path(os.environ.get("PVR_GYM_KEY_DIR") or Path.home() / ".config" / "pvr-gym") / "onnx-cache.key"


def graph_mac(graph: bytes, key_fields: dict[str, Any]) -> str:
    """HMAC-SHA256, under :func:`cache_key`, of a graph's bytes and the export key it was made for."""
    import hmac

    payload = hashlib.sha256(graph).hexdigest() + json.dumps(key_fields, sort_keys=True)
    return hmac.new(cache_key(), payload.encode(), hashlib.sha256).hexdigest()


def onnx_cache_dir() -> Path:
    from .weights import pvr_gym_home

    return pvr_gym_home() / "onnx"


def state_digest(module: torch.nn.Module) -> str:
    """sha256 over a module's parameters and buffers (names, shapes, dtypes, bytes): identifies the
    weights actually loaded, random-initialised ones and architecture overrides included."""
    h = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def export_key(encoder) -> dict[str, Any]:
    """Everything an exported graph depends on (its sha256 names the cache file)."""
    import onnxruntime

    return {
        "format": EXPORT_FORMAT,
        "pvr": encoder.name,
        "weights_sha256": encoder.weights_sha256,
        "state": state_digest(encoder.backbone),
        "input_size": encoder.preprocessing.input_size,
        "torch": torch.__version__,
        "onnxruntime": onnxruntime.__version__,
        "opset": ONNX_OPSET,
    }


def verification_images(encoder, n: int = 3) -> np.ndarray:
    """Fixed uint8 inputs for the check: seeded noise, a flat grey frame and a gradient."""
    size = encoder.preprocessing.input_size
    rng = np.random.default_rng(20_240_601)
    images = [rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for _ in range(max(1, n - 2))]
    images.append(np.full((size, size, 3), 128, np.uint8))
    ramp = np.linspace(0, 255, size, dtype=np.float32)
    images.append(
        np.stack([np.add.outer(ramp, ramp) / 2, np.tile(ramp, (size, 1)), np.tile(ramp[:, None], size)], -1).astype(
            np.uint8
        )
    )
    return np.stack(images[:n])


def relative_errors(reference: tuple[torch.Tensor, ...], other: tuple[torch.Tensor, ...]) -> list[float]:
    """Per output: max |other - reference| / max |reference|."""
    out = []
    for ref, val in zip(reference, other, strict=True):
        ref, val = ref.float(), torch.as_tensor(val).float()
        if ref.shape != val.shape:
            return [float("inf")]
        out.append(float((val - ref).abs().max() / ref.abs().max().clamp_min(1e-12)))
    return out


class OnnxBackbone:
    """An exported backbone in ONNX Runtime: ``(x [B, 3, S, S]) -> (global, tokens)``.

    With ``threads`` >= 2 and ``data_parallel``, a batch of at least ``threads`` rows is split into
    ``threads`` slices, each run by its own single-threaded session at the same time (ONNX Runtime
    releases the GIL); smaller batches go to one session with ``threads`` intra-op threads. On this
    project's 2-core CPU a second intra-op thread buys only ~1.25x, two sessions side by side ~1.2x more
    than that (docs/performance.md, "Encoder runtime"). A row's output is bitwise the same either way: ONNX Runtime's
    rows depend neither on their batch nor on the thread count (``tests/test_runtime.py``).
    """

    def __init__(
        self, path: Path, threads: int | None = None, spinning: bool = SPIN_WAIT, data_parallel: bool = DATA_PARALLEL
    ):
        self.path = Path(path)
        self.model = self.path.read_bytes()  # read once: every session runs these bytes, whatever the file becomes
        self.threads = int(threads or torch.get_num_threads())
        self.spinning = spinning
        self.data_parallel = data_parallel and self.threads >= 2
        self.session = self._session(self.threads, spinning)
        self._workers: list[Any] = []
        self._pool: Any = None

    @property
    def workers(self) -> list[Any]:
        """The single-threaded sessions a split batch runs on; created on first use (a single env,
        which encodes one frame at a time, never pays for them)."""
        if self.data_parallel and not self._workers:
            from concurrent.futures import ThreadPoolExecutor

            self._workers = [self._session(1, self.spinning) for _ in range(self.threads)]
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="pvr-gym-onnx")
        return self._workers

    def _session(self, threads: int, spinning: bool):
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.log_severity_level = 3
        # Idle pool threads busy-wait for the next call by default; beside render workers on the same
        # cores that steals their CPU (measured: docs/performance.md, "Encoder runtime").
        options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
        return ort.InferenceSession(self.model, options, providers=["CPUExecutionProvider"])

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # Preprocessing hands over channels-last memory; the graph takes contiguous NCHW.
        pixels = np.ascontiguousarray(x.detach().cpu().float().numpy())
        if not self.data_parallel or len(pixels) < self.threads:
            global_, tokens = self.session.run(None, {"pixels": pixels})
            return torch.from_numpy(global_), torch.from_numpy(tokens)
        workers = self.workers
        parts = np.array_split(pixels, len(workers))
        outs = list(self._pool.map(lambda session, part: session.run(None, {"pixels": part}), workers, parts))
        global_ = np.concatenate([o[0] for o in outs])
        tokens = np.concatenate([o[1] for o in outs])
        return torch.from_numpy(global_), torch.from_numpy(tokens)


def _export(backbone: torch.nn.Module, size: int, dest: Path) -> None:
    example = torch.zeros(2, 3, size, size)
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notes
        torch.onnx.export(
            backbone,
            (example,),
            str(dest),
            input_names=["pixels"],
            output_names=["global", "tokens"],
            dynamic_axes={"pixels": {0: "batch"}, "global": {0: "batch"}, "tokens": {0: "batch"}},
            opset_version=ONNX_OPSET,
            dynamo=False,
        )


def verify(encoder, session: OnnxBackbone, fresh: bool = False) -> list[float]:
    """Relative errors of ``session`` against the encoder's PyTorch backbone on the fixed inputs,
    at batch 3 and batch 1 (the dynamic batch axis); with ``fresh``, plus one noise image drawn from the
    OS's entropy (not reproducible, which is the point: no graph can know it in advance)."""
    images = verification_images(encoder)
    if fresh:
        size = encoder.preprocessing.input_size
        noise = np.random.default_rng().integers(0, 256, (1, size, size, 3), dtype=np.uint8)
        images = np.concatenate([images, noise])
    x = encoder.preprocess(images)
    with torch.inference_mode():
        ref = encoder.backbone(x)
    errors = relative_errors(ref, session(x))
    errors += relative_errors(tuple(r[:1] for r in ref), session(x[:1]))
    return errors


def onnx_backbone(encoder) -> tuple[OnnxBackbone | None, str]:
    """The verified ONNX Runtime backbone for ``encoder`` (exported and checked on first use, then
    read from the cache), or ``(None, reason)`` when it cannot be had; never raises."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError as exc:
        return None, f"onnxruntime is not importable ({exc}); install it with `pip install onnxruntime onnx`"
    try:
        key = export_key(encoder)
    except Exception as exc:  # pragma: no cover - a backbone whose state cannot be read
        return None, f"cannot identify the backbone for export ({type(exc).__name__}: {exc})"
    digest = content_key(key, length=24)
    folder = onnx_cache_dir()
    model = folder / f"{encoder.name}-{digest}.onnx"
    record_path = model.with_suffix(".json")
    record = _read_record(record_path)
    if record is not None and record.get("key") == key:
        if not record.get("verified"):
            return None, record.get("reason", "an earlier export failed verification")
        session = None
        if model.is_file():
            try:
                session = OnnxBackbone(model)  # reads the graph once; the MAC is of those bytes
            except Exception:  # unreadable: export again below
                session = None
        if session is not None and record.get("mac") != graph_mac(session.model, key):
            # The record vouches for the file only as far as whoever wrote it: a graph planted with a record
            # of its own sha256 would pass a hash check, and a graph that knows its inputs passes the numeric
            # one. Only this user's key makes the MAC, so only this user's exports are used.
            warnings.warn(
                f"the cached ONNX model {model} was not exported by this user (its record has no valid MAC under "
                f"this user's key, {cache_key_path()}): exporting it again",
                OnnxCacheWarning,
                stacklevel=3,
            )
            session = None
        if session is not None:
            # Defence in depth: the graph still matches PyTorch on the fixed inputs plus one drawn fresh.
            try:
                worst = max(verify(encoder, session, fresh=True))
            except Exception:
                worst = float("inf")
            if worst <= ONNX_TOLERANCE:
                return session, "cached"
            warnings.warn(
                f"the cached ONNX model {model} differs from {encoder.name}'s PyTorch backbone by {worst:.2e} "
                f"(relative, tolerance {ONNX_TOLERANCE:.0e}): it was changed after its export; exporting it again",
                OnnxCacheWarning,
                stacklevel=3,
            )
    # Export, verify, then publish the file and its record (a kill leaves neither half-written).
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(model, suffix=".onnx") as tmp:
            _export(encoder.backbone, encoder.preprocessing.input_size, tmp)
            session = OnnxBackbone(tmp)
            errors = verify(encoder, session)
            worst = max(errors)
            if not worst <= ONNX_TOLERANCE:
                reason = (
                    f"the ONNX export of {encoder.name} differs from PyTorch by {worst:.2e} (relative), above the "
                    f"tolerance {ONNX_TOLERANCE:.0e}"
                )
                atomic_write_text(record_path, json.dumps({"key": key, "verified": False, "reason": reason}, indent=1))
                raise _Refused(reason)
            sha = hashlib.sha256(session.model).hexdigest()  # the bytes just verified, not another read
            mac = graph_mac(session.model, key)
        session = OnnxBackbone(model)
        if graph_mac(session.model, key) != mac:  # replaced between the publish and this read
            raise RuntimeError(f"{model} changed while it was being published")
    except _Refused as exc:
        return None, str(exc)
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
        return None, f"exporting {encoder.name} to ONNX failed ({type(exc).__name__}: {first})"
    atomic_write_text(
        record_path,
        json.dumps(
            {
                "key": key,
                "verified": True,
                "sha256": sha,
                "mac": mac,
                "max_relative_error": worst,
                "tolerance": ONNX_TOLERANCE,
            },
            indent=1,
        ),
    )
    return session, "exported"


class _Refused(Exception):
    pass


def _read_record(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def attach(encoder, runtime: str) -> str:
    """Put ``encoder`` on ``runtime`` (already resolved); returns the runtime it ends on (``onnx``, or
    ``torch`` after a :class:`RuntimeFallbackWarning`)."""
    if runtime != "onnx":
        encoder.set_onnx(None)
        return "torch"
    session, reason = onnx_backbone(encoder)
    if session is None:
        warnings.warn(
            f"{encoder.name}: staying on PyTorch: {reason}. Features are the same up to float rounding, only slower; "
            "pass runtime='torch' to silence this.",
            RuntimeFallbackWarning,
            stacklevel=3,
        )
        encoder.set_onnx(None)
        return "torch"
    encoder.set_onnx(session)
    return "onnx"
