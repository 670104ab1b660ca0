"""Shared fixtures. Tests run offline on CPU; the fast render profile keeps them quick."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

# Tests never touch the user's cache (~/.cache/pvr_gym or $PVR_GYM_HOME): a fresh home per session.
os.environ["PVR_GYM_HOME"] = tempfile.mkdtemp(prefix="pvr_gym_tests_")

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
