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


TEST_PVRS = ("my-pvr", "other-pvr", "hand")  # made-up PVRs of the board tests, registered by test_pvrs_registered
TEST_SHA = "a" * 64


def _weights_of(pvr: str) -> str | None:
    """The sha256 a submission of ``pvr`` must name: the registry's (None for random weights)."""
    from pvr_gym import encoders

    if pvr in TEST_PVRS or pvr not in encoders.registered():
        return TEST_SHA
    spec = encoders.get_spec(pvr)
    return None if spec.random_weights or spec.weights is None else spec.weights.sha256


@pytest.fixture
def test_pvrs_registered(monkeypatch):
    """Register the made-up PVRs of :func:`smoke_submission` (weights sha256 ``TEST_SHA``) for one test."""
    import dataclasses

    from pvr_gym import encoders
    from pvr_gym.encoders.registry import _REGISTRY

    base = encoders.get_spec("efficientnet-lite0")
    for name in TEST_PVRS:
        weights = dataclasses.replace(base.weights, sha256=TEST_SHA)
        monkeypatch.setitem(_REGISTRY, name, dataclasses.replace(base, name=name, weights=weights))


def smoke_submission(success=lambda m, c, e: e % 2 == 0, pvr: str = "my-pvr", suite=None) -> dict:
    """A complete smoke-suite (or ``suite``) submission with synthetic outcomes (``success(method,
    condition, episode_seed)``), its aggregates computed as ``pvr-gym bench`` does; JSON round-tripped."""
    import json

    from pvr_gym.bench import get_suite, summarize
    from pvr_gym.bench.runner import RESULTS_SCHEMA, RESULTS_SCHEMA_VERSION

    suite = suite or get_suite("smoke")
    records = [
        {
            "task": t,
            "method": m.name,
            "seed": s,
            "condition": c.name,
            "episode_seed": e,
            "success": bool(success(m.name, c.name, e)),
            "steps": 50,
            "perturbation": None,
        }
        for t in suite.tasks
        for m in suite.methods
        for s in suite.seeds
        for c in suite.conditions
        for e in suite.episode_seeds(s)
    ]
    data = {
        "schema": RESULTS_SCHEMA,
        "schema_version": RESULTS_SCHEMA_VERSION,
        "suite": {"name": suite.name, "version": suite.version, "hash": suite.hash, "definition": suite.to_dict()},
        "pvr": {"name": pvr, "weights_sha256": _weights_of(pvr)},
        "versions": {"pvr-gym": "0.1.0"},
        "machine": {"device": "cpu"},
        "created": "2026-12-12T00:00:00Z",
        **summarize(records),
        "records": records,
    }
    return json.loads(json.dumps(data))


_SLOW_LIST = os.path.join(os.path.dirname(__file__), "slow_tests.txt")


def _slow_ids() -> set[str]:
    with open(_SLOW_LIST) as f:
        return {line.strip() for line in f if line.strip() and not line.startswith("#")}


@pytest.hookimpl(tryfirst=True)  # before -m deselects: every collected test is seen
def pytest_collection_modifyitems(config, items):
    """Mark the measured slow tests (``tests/slow_tests.txt``) ``slow``: ``pytest -m "not slow"`` is the
    fast tier. A listed test that was not collected is an error, so the list cannot rot silently."""
    listed = _slow_ids()
    fixtures = {s.removeprefix("fixture:") for s in listed if s.startswith("fixture:")}
    slow = listed - {f"fixture:{f}" for f in fixtures}
    seen = set()
    for item in items:
        base = item.nodeid.split("[")[0]
        if base in slow or fixtures & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
            seen.add(base)
    collected_files = {item.nodeid.split("::")[0] for item in items}
    whole_run = not config.args or all(a.rstrip("/").endswith("tests") for a in config.args)
    stale = {s for s in slow - seen if s.split("::")[0] in collected_files and not config.option.keyword}
    if whole_run and stale:
        raise pytest.UsageError(f"tests/slow_tests.txt lists tests that do not exist: {sorted(stale)}")
