"""Shared fixtures. Tests run offline on CPU; the fast render profile keeps them quick."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("PVR_GYM_HOME", os.path.join(os.path.dirname(__file__), ".pvr_gym_home"))

import pvr_gym  # noqa: E402,F401  (registers envs, picks the GL backend)

FAST = {"render_profile": "fast"}


@pytest.fixture(scope="session")
def encoder():
    from pvr_gym import encoders

    return encoders.load("efficientnet-lite2")


@pytest.fixture
def pvr_home(tmp_path, monkeypatch):
    """An empty PVR_GYM_HOME for tests that put weights files there."""
    monkeypatch.setenv("PVR_GYM_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def thumbnail(frame: np.ndarray, size: int = 16) -> np.ndarray:
    """Mean-pool a frame to size x size (tolerant to renderer noise, sensitive to flips and corruption)."""
    h, w, _ = frame.shape
    return frame.reshape(size, h // size, size, w // size, 3).mean(axis=(1, 3))
