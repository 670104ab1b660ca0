"""Reading upstream checkpoint files: containers, prefixes and key renames, declared per PVR.

Upstream releases wrap their weights differently (``{"state_dict": ...}``, ``{"model": ...}``,
``{"r3m": ...}``; prefixes such as ``module.``, ``module.encoder_q.``, ``module.convnet.``,
``backbone.``; extra heads). A :class:`CheckpointFormat` says how to get from the file to the
architecture's state dict, which is then loaded with **strict** key matching.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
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


def read_file(path: str | Path, file_type: str = "torch") -> dict:
    """Load a checkpoint file without executing pickled code where the format allows it."""
    path = Path(path)
    if file_type == "safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    if file_type == "jit":
        try:
            return torch.jit.load(str(path), map_location="cpu").state_dict()
        except RuntimeError:  # a plain state dict saved under the JIT archive's name
            return torch.load(path, map_location="cpu", weights_only=True)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # old checkpoints pickle argparse Namespaces etc. next to the weights
        if "weights_only" not in str(exc) and "Unsupported global" not in str(exc):
            raise
        # The file's sha256 was verified against the registry before we got here.
        return torch.load(path, map_location="cpu", weights_only=False)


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
