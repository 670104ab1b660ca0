"""The PVR zoo: a registry of frozen pre-trained visual representations behind one interface.

Examples:
    >>> from pvr_gym import encoders
    >>> [s.name for s in encoders.list()][:3]
    ['clip-vitb16', 'densecl-rn50', 'dino-vitb16']
    >>> enc = encoders.load("efficientnet-lite2", device="cpu", dtype="fp32")
    >>> out = enc(images_uint8)   # out.global_ [B, 1280], out.tokens [B, 49, 1280]
"""

from __future__ import annotations

import builtins
import contextlib
from pathlib import Path

from ..defaults import DEFAULT_PVR
from . import efficientnet, mobilenet, video, zoo  # noqa: F401  (register the built-in PVRs)
from .base import DTYPES, TOKEN_LAYOUTS, EncoderOutput, Preprocessing, PVREncoder, arrange_tokens, check_token_layout
from .checkpoints import UnsafePickleError, trusted_pickle
from .registry import ENTRY_POINT_GROUP, PVRSpec, get_spec, register_pvr, registered, reload_entry_points
from .runtime import RUNTIMES, RuntimeFallbackWarning, resolve_runtime
from .runtime import attach as attach_runtime
from .weights import (
    FULL_HASH_STATUSES,
    VERIFIED_STATUSES,
    WeightsChecksumError,
    WeightsLayoutError,
    WeightsNotFoundError,
    WeightsSource,
    check,
    resolve,
    verified_snapshot,
)


def list() -> builtins.list[PVRSpec]:  # noqa: A001  (mirrors timm.list_models)
    """All registered PVRs, sorted by name."""
    return [registered()[name] for name in sorted(registered())]


def weights_available(name: str) -> bool:
    """Whether ``name``'s weights can be found offline (always True for random-weight PVRs)."""
    spec = get_spec(name)
    if spec.random_weights or spec.weights is None:
        return True
    try:
        resolve(name, spec.weights)
        return True
    except WeightsNotFoundError:
        return False


def load(
    name: str = DEFAULT_PVR,
    device: str = "cpu",
    dtype: str = "fp32",
    weights: str | Path | None = None,
    allow_custom_weights: bool = False,
    channels_last: bool = True,
    seed: int = 0,
    arch_kwargs: dict | None = None,
    allow_unsafe_pickle: bool = False,
    runtime: str = "auto",
) -> PVREncoder:
    """Build a frozen PVR by name with its weights, verified by sha256.

    Args:
        name: a registry name (see :func:`list`).
        device: torch device string.
        dtype: ``fp32``, ``bf16`` or ``fp16`` autocast.
        weights: explicit weights file (otherwise searched: see ``pvr_gym.encoders.weights``).
        allow_custom_weights: accept a file whose sha256 differs from the registry's.
        channels_last: channels-last memory format.
        seed: initialisation seed for random-weight PVRs.
        arch_kwargs: overrides for the architecture constructor (smaller test models, custom variants);
            the checkpoint must then match the changed architecture, still with strict keys.
        allow_unsafe_pickle: fully unpickle a checkpoint that is not verified (no registered hash,
            or pin matched its full sha256) if it needs more than tensors, or open a TorchScript archive
            that is not. Pickles can run arbitrary code: only for files you trust. Files whose full
            hash is registered or pinned never need it (an upstream hash *prefix* is not enough).
        runtime: ``torch``, ``onnx`` (the backbone exported to ONNX Runtime once, verified against
            PyTorch, cached; CPU fp32 only) or ``auto`` (ONNX Runtime for CNNs on a CPU in fp32, else
            PyTorch; see :mod:`pvr_gym.encoders.runtime`). ``encoder.runtime`` says which one runs: an
            ONNX Runtime that cannot be had warns and falls back to PyTorch.
    """
    import torch

    spec = get_spec(name)
    if dtype not in DTYPES:
        raise ValueError(f"unknown dtype {dtype!r}; valid: {', '.join(DTYPES)}")
    wanted = resolve_runtime(runtime, spec.family, device, dtype, spec.frames)
    sha, status = None, "random"
    with contextlib.ExitStack() as stack:
        path = None
        if not spec.random_weights and spec.weights is not None:
            user_path = resolve(name, spec.weights, weights)
            # Hash and load the same bytes: a private copy, hashed as it is made (no swap in between).
            path, digest = stack.enter_context(verified_snapshot(user_path))
            sha, status = check(
                path, spec.weights, name, allow_mismatch=allow_custom_weights, digest=digest, shown=user_path
            )
        trusted = [path] if path is not None and (status in FULL_HASH_STATUSES or allow_unsafe_pickle) else []
        with torch.random.fork_rng(devices=[]), trusted_pickle(*trusted):
            torch.manual_seed(seed)
            backbone = spec.build(spec, path, arch_kwargs)
    global_dim, token_dim = spec.global_dim, spec.token_dim
    if arch_kwargs:  # a changed architecture changes the widths: read them off the model
        global_dim, token_dim = _probe_dims(backbone, spec)
    encoder = PVREncoder(
        backbone,
        spec.preprocessing,
        name=name,
        global_dim=global_dim,
        token_dim=token_dim,
        device=device,
        dtype=dtype,
        channels_last=channels_last,
        weights_sha256=sha,
        frames=spec.frames,
    )
    encoder.weights_status = status
    attach_runtime(encoder, wanted)
    return encoder


def verify_layout(
    name: str, path: str | Path, arch_kwargs: dict | None = None, allow_unsafe_pickle: bool = False
) -> None:
    """Raise :class:`WeightsLayoutError` unless ``path`` loads (safely, unless allowed) into ``name``'s
    architecture with strict keys and the right shapes."""
    import torch

    spec = get_spec(name)
    path = Path(path)
    try:
        with torch.random.fork_rng(devices=[]), trusted_pickle(*([path] if allow_unsafe_pickle else [])):
            spec.build(spec, path, arch_kwargs)
    except UnsafePickleError as exc:
        raise WeightsLayoutError(f"refusing {path} as weights for {name!r}: {exc}") from None
    except Exception as exc:  # not a checkpoint at all, another PVR's, wrong shapes, missing keys
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WeightsLayoutError(
            f"refusing {path} as weights for {name!r}: it is not a checkpoint of {spec.architecture} in the "
            f"upstream layout ({type(exc).__name__}: {reason[:400]}). Check that it is the file "
            f"{spec.weights.filename if spec.weights else ''!r} of this PVR."
        ) from None


def import_weights(
    name: str, file: str | Path, arch_kwargs: dict | None = None, allow_unsafe_pickle: bool = False
) -> tuple[Path, str, str]:
    """Verify ``file`` as ``name``'s weights, copy it into the cache and pin its hash if it has no
    registered one; returns ``(path, sha256, status)`` (what ``pvr-gym pvr import`` runs)."""
    from . import weights as _weights

    spec = get_spec(name)
    if spec.random_weights or spec.weights is None:
        raise ValueError(f"{name!r} has random weights; there is nothing to import")
    return _weights.import_file(
        name, spec.weights, file, verify=lambda p: verify_layout(name, p, arch_kwargs, allow_unsafe_pickle)
    )


def download_weights(name: str, allow_unsafe_pickle: bool = False) -> tuple[Path, str, str]:
    """Download ``name``'s weights, verified like :func:`import_weights` (``pvr-gym pvr download``)."""
    from . import weights as _weights

    spec = get_spec(name)
    if spec.random_weights or spec.weights is None:
        raise ValueError(f"{name!r} has random weights; there is nothing to download")
    return _weights.download(name, spec.weights, verify=lambda p: verify_layout(name, p, None, allow_unsafe_pickle))


def _probe_dims(backbone, spec: PVRSpec) -> tuple[int, int]:
    import torch

    size = spec.preprocessing.input_size
    shape = (1, spec.frames, 3, size, size) if spec.frames > 1 else (1, 3, size, size)
    with torch.inference_mode():
        g, t = backbone.eval()(torch.zeros(shape))
    return int(g.shape[-1]), int(t.shape[-1])


__all__ = [
    "DEFAULT_PVR",
    "ENTRY_POINT_GROUP",
    "EncoderOutput",
    "FULL_HASH_STATUSES",
    "PVREncoder",
    "PVRSpec",
    "Preprocessing",
    "RUNTIMES",
    "TOKEN_LAYOUTS",
    "RuntimeFallbackWarning",
    "UnsafePickleError",
    "VERIFIED_STATUSES",
    "WeightsChecksumError",
    "WeightsLayoutError",
    "WeightsNotFoundError",
    "WeightsSource",
    "arrange_tokens",
    "check_token_layout",
    "download_weights",
    "resolve_runtime",
    "get_spec",
    "import_weights",
    "list",
    "load",
    "register_pvr",
    "reload_entry_points",
    "verify_layout",
    "weights_available",
]
