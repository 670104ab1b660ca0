"""Feature history for FLARE and feature stacking, batched over sub-environments.

FLARE (Shang et al. 2021, "Reinforcement Learning with Latent Flow"), in the form Cortex-Bench
uses for frozen PVRs: for a window of the last H features ``z_{t-H+1} .. z_t`` the fused
feature is the H-1 consecutive differences followed by the newest feature,

    [z_{t-H+2} - z_{t-H+1}, ..., z_t - z_{t-1}, z_t]      (size H * D)

At reset the window is filled with copies of the first feature (all differences zero). Plain
stacking concatenates ``[z_{t-H+1}, ..., z_t]``.
"""

from __future__ import annotations

import numpy as np

FUSIONS = ("flare", "stack")
DEFAULT_HISTORY = 3  # the paper's FLARE window


class FeatureHistory:
    """The last ``history`` features (or frames) of each of ``num_envs`` sub-envs, oldest first."""

    def __init__(
        self, num_envs: int, history: int, dim: int | tuple[int, ...], fusion: str = "flare", dtype=np.float32
    ):
        if fusion not in FUSIONS:
            raise ValueError(f"unknown fusion {fusion!r}; valid: {', '.join(FUSIONS)}")
        if int(history) != history or history < 2:
            raise ValueError(f"history must be an integer >= 2, got {history!r}")
        self.fusion = fusion
        self.history = int(history)
        dims = (dim,) if isinstance(dim, int) else tuple(dim)
        self._buf = np.zeros((num_envs, self.history, *dims), dtype)

    def reset(self, features: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Fill the windows of the masked envs (all if None) with their first feature."""
        mask = np.ones(len(self._buf), bool) if mask is None else np.asarray(mask, bool)
        self._buf[mask] = features[mask][:, None]

    def push(self, features: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Append the newest feature of the masked envs (all if None)."""
        mask = np.ones(len(self._buf), bool) if mask is None else np.asarray(mask, bool)
        self._buf[mask] = np.concatenate([self._buf[mask][:, 1:], features[mask][:, None]], axis=1)

    def window(self) -> np.ndarray:
        """The raw windows ``[num_envs, history, ...]``, oldest first (e.g. video clips)."""
        return self._buf

    def fused(self) -> np.ndarray:
        """``[num_envs, history * dim]`` float32 (FLARE or stacked, see module docstring)."""
        if self.fusion == "stack":
            return self._buf.reshape(len(self._buf), -1).copy()
        deltas = self._buf[:, 1:] - self._buf[:, :-1]
        return np.concatenate([deltas, self._buf[:, -1:]], axis=1).reshape(len(self._buf), -1)
