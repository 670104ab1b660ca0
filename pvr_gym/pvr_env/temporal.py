"""Temporal encoding (TE) of the step since reset, the paper's fix for temporal entanglement.

The paper's formula, with t the env step since reset:

    gamma(t) = ( sin(2^k * pi * t / s^k), cos(2^k * pi * t / s^k) )  for k = 0 .. T-1

The k-th pair has angular frequency ``pi * (2/s)^k``. Consequences worth knowing:

* k = 0 is always ``(0, +-1)``: a parity bit, whatever ``s`` is;
* ``s = 2`` makes every pair that parity bit (degenerate; a warning is raised);
* ``s = 4`` gives periods 2, 4, 8, ..., 2^T like a binary counter.

``mode="normalized"`` is the NeRF-style reading ``sin(2^k * pi * t / s)`` with ``s`` a horizon-like
scale (frequencies rise with k). Values are interleaved per k: ``[sin_0, cos_0, sin_1, cos_1, ...]``.

Defaults, chosen on dev starts (docs/environments.md, "Temporal encoding: the defaults and why"): ``mode="normalized"``, ``T = 4``, ``s = 175``: periods
350, 175, 87.5 and 43.75 steps, slow channels only, unique for every step below 350. The printed
formula with ``T = 8, s = 4`` (periods 2, 4, ..., 256, a binary counter whose fastest channels are the
parity of t) cost 20-25 points of success against this setting on both tasks measured; it stays
available as ``te_mode="paper", te_frequencies=8, te_scale=4``.

Examples:
    >>> np.round(temporal_encoding(1, num_frequencies=2, scale=4.0, mode="paper"), 6)   # angles pi and pi/2
    array([ 0., -1.,  1.,  0.], dtype=float32)
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from gymnasium import spaces

TE_MODES = ("paper", "normalized")
DEFAULT_TE_MODE = "normalized"
DEFAULT_TE_FREQUENCIES = 4
DEFAULT_TE_SCALE = 175.0


MAX_TE_FREQUENCIES = 64  # 128 channels; with s = 4, channel 64 has a period of 2^65 steps
MAX_TE_SCALE = 1e3


def check_te_params(num_frequencies: int, scale: float, mode: str) -> None:
    """Validate TE parameters; warns on the degenerate ``s <= 2`` of the paper's formula."""
    if mode not in TE_MODES:
        raise ValueError(f"unknown TE mode {mode!r}; valid modes: {', '.join(TE_MODES)}")
    if (
        isinstance(num_frequencies, bool)
        or not isinstance(num_frequencies, numbers.Real)
        or int(num_frequencies) != num_frequencies
        or not 1 <= num_frequencies <= MAX_TE_FREQUENCIES
    ):
        raise ValueError(
            f"te_frequencies (T) must be an integer in 1 .. {MAX_TE_FREQUENCIES}, got {num_frequencies!r} "
            "(beyond that 2^k and s^k overflow to NaN, and the slowest channels are already constant over an episode)"
        )
    if not 0 < scale <= MAX_TE_SCALE:
        raise ValueError(f"te_scale (s) must be in (0, {MAX_TE_SCALE:g}], got {scale!r}")
    if mode == "paper" and scale <= 2:
        warnings.warn(
            f"te_scale={scale} <= 2 with the paper's formula: every channel pair is the parity of t or "
            "oscillates faster; use s > 2 for slow channels (the paper-mode setting is te_frequencies=8, te_scale=4)",
            stacklevel=3,
        )


def temporal_encoding(
    t: int | np.ndarray,
    num_frequencies: int = DEFAULT_TE_FREQUENCIES,
    scale: float = DEFAULT_TE_SCALE,
    mode: str = DEFAULT_TE_MODE,
) -> np.ndarray:
    """gamma(t) as float32, shape ``t.shape + (2 * num_frequencies,)`` (see module docstring)."""
    t = np.asarray(t, dtype=np.float64)
    k = np.arange(num_frequencies, dtype=np.float64)
    if mode == "paper":
        freq = np.pi * (2.0 / scale) ** k
    elif mode == "normalized":
        freq = (2.0**k) * np.pi / scale
    else:
        raise ValueError(f"unknown TE mode {mode!r}; valid modes: {', '.join(TE_MODES)}")
    angle = t[..., None] * freq
    out = np.stack([np.sin(angle), np.cos(angle)], axis=-1)  # [..., T, 2]
    return out.reshape(*t.shape, 2 * num_frequencies).astype(np.float32)


def te_space(num_frequencies: int) -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (2 * num_frequencies,), np.float32)


def progress_space() -> spaces.Box:
    return spaces.Box(0.0, 1.0, (1,), np.float32)


def progress(t: int | np.ndarray, horizon: int) -> np.ndarray:
    """Normalised task progress ``t / horizon`` (clipped to [0, 1]) as float32 ``[..., 1]``."""
    return np.clip(np.asarray(t, dtype=np.float32) / float(horizon), 0.0, 1.0)[..., None]
