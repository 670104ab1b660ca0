"""Reading upstream checkpoint files: containers, prefixes and key renames, declared per PVR.

Upstream releases wrap their weights differently (``{"state_dict": ...}``, ``{"model": ...}``,
``{"r3m": ...}``; prefixes such as ``module.``, ``module.encoder_q.``, ``module.convnet.``,
``backbone.``; extra heads). A :class:`CheckpointFormat` says how to get from the file to the
architecture's state dict, which is then loaded with **strict** key matching.
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import dataclasses
import re
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import torch


@dataclasses.dataclass(frozen=True)
class CheckpointFormat:
    """How one upstream file maps onto the architecture.

    Attributes:
        container: keys to descend into, in order, when present (e.g. ``("state_dict",)``).
        prefix: keep only keys starting with this and strip it (e.g. ``"module.encoder_q."``).
        drop: regexes of keys to discard after stripping (projection heads, text towers, ...).
        rename: a final ``dict -> dict`` conversion (e.g. mmcv ConvModule names -> torchvision).
        file_type: ``torch`` (``torch.load``), ``jit`` (a TorchScript archive) or ``safetensors``.
    """

    container: tuple[str, ...] = ()
    prefix: str = ""
    drop: tuple[str, ...] = ()
    rename: Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]] | None = None
    file_type: str = "torch"


class UnsafePickleError(ValueError):
    """A checkpoint needs full unpickling (arbitrary code) but its file was not verified."""


# Files whose full hash was verified (registered / pinned) or that the user opted into explicitly:
# only these may be fully unpickled. A context variable, so that builders keep their signature.
_PICKLE_TRUSTED: contextvars.ContextVar[frozenset[str]] = contextvars.ContextVar("pickle_trusted", default=frozenset())


@contextlib.contextmanager
def trusted_pickle(*paths: str | Path) -> Iterator[None]:
    """Allow :func:`read_file` to fully unpickle ``paths`` inside this block (and nothing else)."""
    token = _PICKLE_TRUSTED.set(_PICKLE_TRUSTED.get() | {str(Path(p).resolve()) for p in paths})
    try:
        yield
    finally:
        _PICKLE_TRUSTED.reset(token)


# Non-tensor objects that real upstream checkpoints pickle beside their weights and that are plain
# data (no code runs to rebuild them): allowed in the weights-only load of any file.
SAFE_GLOBALS: tuple = (argparse.Namespace,)


def _unsafe_message(path: Path, detail: str) -> str:
    return (
        f"{path} could not be read as plain tensors ({detail}), and its full sha256 matches no registered or "
        "locally pinned hash (an upstream hash prefix is not enough). It holds pickled Python objects or a "
        "TorchScript program, or is no checkpoint at all; unpickling or opening it would run whatever code it "
        "contains, so pvr-gym refuses. If you trust where it came from, opt in explicitly: "
        "allow_unsafe_pickle=True (encoders.load, gym.make / gym.make_vec; CLI: --allow-unsafe-pickle), e.g. "
        "`pvr-gym pvr import NAME FILE --allow-unsafe-pickle`, which checks its layout and pins its hash so "
        "later loads are verified."
    )


def read_file(path: str | Path, file_type: str = "torch") -> dict:
    """Load a checkpoint file without executing code from it unless the file is trusted.

    Trusted means inside :func:`trusted_pickle`: its full sha256 matched the registry or the local pin,
    or the user passed ``allow_unsafe_pickle``. An untrusted file is only ever read with
    ``torch.load(weights_only=True)`` (plus :data:`SAFE_GLOBALS`); a TorchScript archive is opened
    only when trusted. Any failure of the weights-only read of an untrusted file is refused with
    :class:`UnsafePickleError`, whatever torch's wording of the failure.
    """
    path = Path(path)
    if file_type == "safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))  # no code in the format: nothing to trust
    trusted = str(path.resolve()) in _PICKLE_TRUSTED.get()
    if file_type == "jit" and trusted:
        try:
            return torch.jit.load(str(path), map_location="cpu").state_dict()
        except RuntimeError:  # a plain state dict saved under the JIT archive's name
            pass
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*TorchScript archive")
            with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
                return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        detail = next((ln for ln in lines if "Unsupported" in ln or "TorchScript" in ln), lines[0] if lines else "")
        detail = f"{type(exc).__name__}: {detail[:300]}"
        if not trusted:
            raise UnsafePickleError(_unsafe_message(path, detail)) from None
        if file_type == "jit":
            raise ValueError(f"{path} is neither a TorchScript archive nor a PyTorch checkpoint ({detail})") from None
    try:
        return torch.load(path, map_location="cpu", weights_only=False)  # trusted: a verified old-style pickle
    except Exception as exc:
        raise ValueError(f"{path} is not a readable PyTorch checkpoint ({type(exc).__name__}: {exc})") from None


def extract_state_dict(raw: dict, fmt: CheckpointFormat) -> dict[str, torch.Tensor]:
    """Apply ``fmt`` to a loaded checkpoint; raises ``KeyError`` naming what is missing."""
    state = raw
    for key in fmt.container:
        if isinstance(state, dict) and key in state:
            state = state[key]
    if not isinstance(state, dict) or not state:
        raise KeyError(f"no state dict found in the checkpoint (looked under {fmt.container})")
    if fmt.prefix:
        state = {k[len(fmt.prefix) :]: v for k, v in state.items() if k.startswith(fmt.prefix)}
        if not state:
            raise KeyError(f"no checkpoint key starts with {fmt.prefix!r}")
    patterns = [re.compile(p) for p in fmt.drop]
    state = {k: v for k, v in state.items() if not any(p.search(k) for p in patterns)}
    if fmt.rename is not None:
        state = fmt.rename(state)
    return {k: v for k, v in state.items() if isinstance(v, torch.Tensor)}


def load_strict(model: torch.nn.Module, state: dict[str, torch.Tensor], pvr: str) -> None:
    """``load_state_dict(strict=True)`` with an error that lists a few missing / unexpected keys."""
    result = model.load_state_dict(state, strict=False)
    if result.missing_keys or result.unexpected_keys:
        raise KeyError(
            f"checkpoint for {pvr!r} does not match the architecture: "
            f"missing {result.missing_keys[:5]} ({len(result.missing_keys)} in all), "
            f"unexpected {result.unexpected_keys[:5]} ({len(result.unexpected_keys)} in all)"
        )
