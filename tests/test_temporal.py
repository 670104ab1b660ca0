"""TE, progress and the FLARE / stack history, by hand, through the observation builder every PVR env uses."""

import math
import warnings

import numpy as np
import pytest

from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.history import FeatureHistory
from pvr_gym.pvr_env.observation import ObservationBuilder
from pvr_gym.pvr_env.temporal import progress, temporal_encoding


def _episode(steps: int = 5, dim: int = 1, **cfg) -> dict[str, np.ndarray]:
    """The observations of one episode whose global feature at step t is t^2 (every channel)."""
    builder = ObservationBuilder(PVREnvConfig(**cfg), dim)
    feats = np.repeat((np.arange(steps, dtype=np.float32) ** 2)[:, None], dim, axis=1)
    return builder.episode(feats, np.zeros((steps, 4), np.float32))


def test_te_matches_the_papers_formula_by_hand():
    t, T, s = 5, 3, 4.0
    expected = []
    for k in range(T):
        angle = (2**k) * math.pi * t / (s**k)
        expected += [math.sin(angle), math.cos(angle)]
    np.testing.assert_allclose(temporal_encoding(t, T, s, mode="paper"), expected, atol=1e-6)
    # t = 5, s = 4: angles 5pi, 5pi/2, 5pi/4
    np.testing.assert_allclose(
        temporal_encoding(5, 3, 4.0, mode="paper"), [0, -1, 1, 0, -math.sqrt(0.5), -math.sqrt(0.5)], atol=1e-6
    )


def test_te_normalized_mode_by_hand():
    t, T, s = 30, 4, 175.0
    expected = []
    for k in range(T):
        angle = (2**k) * math.pi * t / s
        expected += [math.sin(angle), math.cos(angle)]
    np.testing.assert_allclose(temporal_encoding(t, T, s, mode="normalized"), expected, atol=1e-6)


def test_degenerate_cases():
    ts = np.arange(20)
    te = temporal_encoding(ts, 4, 4.0, mode="paper")
    np.testing.assert_allclose(te[:, 0], 0, atol=1e-9)  # k = 0: sin(pi t) = 0
    np.testing.assert_allclose(te[:, 1], (-1.0) ** ts, atol=1e-9)  # cos(pi t) = parity
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        temporal_encoding_check(num_frequencies=4, scale=2.0, mode="paper")
    assert any("parity" in str(w.message) for w in caught)
    te2 = temporal_encoding(ts, 4, 2.0, mode="paper")
    for k in range(4):  # s = 2: every pair is the parity bit
        np.testing.assert_allclose(te2[:, 2 * k + 1], (-1.0) ** ts, atol=1e-9)
    with pytest.raises(ValueError, match="te_scale"):
        temporal_encoding_check(scale=0)
    with pytest.raises(ValueError, match="te_frequencies"):
        temporal_encoding_check(num_frequencies=0)
    with pytest.raises(ValueError, match="unknown TE mode 'nerf'"):
        temporal_encoding_check(mode="nerf")


def temporal_encoding_check(num_frequencies=8, scale=4.0, mode="paper"):
    from pvr_gym.pvr_env.temporal import check_te_params

    check_te_params(num_frequencies, scale, mode)


def test_defaults_give_a_unique_code_for_every_step_of_the_horizon():
    # normalized, T = 4, s = 175: slow channels only (periods 350 .. 43.75 steps), unique below 350 steps
    codes = temporal_encoding(np.arange(256))
    assert codes.shape == (256, 8)
    dists = np.linalg.norm(codes[:, None] - codes[None], axis=-1)
    assert dists[~np.eye(256, dtype=bool)].min() > 0.1
    by_hand = [f(2**k * math.pi * 100 / 175) for k in range(4) for f in (math.sin, math.cos)]
    np.testing.assert_allclose(codes[100], by_hand, atol=1e-6)
    # ... and no channel is faster than a period of 40 steps (the parity bit of the printed T=8, s=4 is gone)
    assert np.abs(np.diff(codes, axis=0)).max() < 2 * math.pi / 40 + 1e-6
    paper = temporal_encoding(np.arange(256), 8, 4.0, mode="paper")
    assert np.abs(np.diff(paper, axis=0)).max() == pytest.approx(2.0)  # the parity bit flips every step


def test_te_counts_steps_since_reset():
    obs = _episode(5, temporal="te", te_frequencies=3, te_scale=4.0, te_mode="paper", progress=True, horizon=10)
    for t in range(5):
        np.testing.assert_allclose(obs["te"][t], temporal_encoding(t, 3, 4.0, mode="paper"))
    np.testing.assert_allclose(obs["progress"][:, 0], np.arange(5) / 10)
    np.testing.assert_allclose(progress(np.array([0, 5, 20]), 10)[:, 0], [0, 0.5, 1.0])


def test_flare_by_hand():
    obs = _episode(4, temporal="flare", history=3)  # z_t = t^2
    np.testing.assert_allclose(obs["pvr"][0], [0, 0, 0])  # window [0, 0, 0]: deltas 0, newest 0
    np.testing.assert_allclose(obs["pvr"][2], [1 - 0, 4 - 1, 4])  # window [0, 1, 4]
    np.testing.assert_allclose(obs["pvr"][3], [3, 5, 9])  # window [1, 4, 9]


def test_stack_by_hand():
    obs = _episode(3, temporal="stack", history=2)
    np.testing.assert_allclose(obs["pvr"][2], [1, 4])


def test_history_masks_only_touch_selected_envs():
    h = FeatureHistory(2, 2, 1, "stack")
    h.reset(np.array([[1.0], [5.0]]))
    h.push(np.array([[2.0], [6.0]]), mask=np.array([True, False]))
    np.testing.assert_allclose(h.fused(), [[1, 2], [5, 5]])
    with pytest.raises(ValueError, match="history"):
        FeatureHistory(1, 1, 1)
