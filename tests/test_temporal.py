import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from pvr_gym.wrappers import FeatureHistory, progress, temporal_encoding
from pvr_gym.wrappers.flare import FLARE, FeatureStack  # deprecated at the package level (0.2)
from pvr_gym.wrappers.temporal import TemporalEncoding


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
        TemporalEncoding(_DictEnv(), num_frequencies=4, scale=2.0, mode="paper")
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
    from pvr_gym.wrappers.temporal import check_te_params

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


class _DictEnv(gym.Env):
    """A tiny env with a Dict obs whose 'pvr' is the step count (to check wrappers by hand)."""

    def __init__(self, dim=2, horizon=10):
        self.observation_space = spaces.Dict({"pvr": spaces.Box(-np.inf, np.inf, (dim,), np.float32)})
        self.action_space = spaces.Box(-1, 1, (1,), np.float32)
        self.horizon = horizon
        self.dim = dim

    def _obs(self):
        return {"pvr": np.full(self.dim, self.t**2, np.float32)}

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, False, self.t >= self.horizon, {}


def test_te_wrapper_counts_steps_since_reset():
    env = TemporalEncoding(_DictEnv(), num_frequencies=3, scale=4.0, include_progress=True)
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["te"], temporal_encoding(0, 3, 4.0))
    for _ in range(4):
        obs, *_ = env.step(np.zeros(1))
    np.testing.assert_allclose(obs["te"], temporal_encoding(4, 3, 4.0))
    np.testing.assert_allclose(obs["progress"], [0.4])
    assert env.observation_space.contains(obs)
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["te"], temporal_encoding(0, 3, 4.0))
    np.testing.assert_allclose(progress(np.array([0, 5, 20]), 10)[:, 0], [0, 0.5, 1.0])


def test_flare_by_hand():
    env = FLARE(_DictEnv(dim=1), history=3)
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["pvr"], [0, 0, 0])  # window [0, 0, 0]: deltas 0, newest 0
    env.step(0)
    obs, *_ = env.step(0)  # window z = [0, 1, 4]
    np.testing.assert_allclose(obs["pvr"], [1 - 0, 4 - 1, 4])
    obs, *_ = env.step(0)  # window [1, 4, 9]
    np.testing.assert_allclose(obs["pvr"], [3, 5, 9])
    assert env.observation_space["pvr"].shape == (3,)
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["pvr"], [0, 0, 0])


def test_stack_by_hand():
    env = FeatureStack(_DictEnv(dim=1), history=2)
    env.reset()
    env.step(0)
    obs, *_ = env.step(0)
    np.testing.assert_allclose(obs["pvr"], [1, 4])


def test_history_masks_only_touch_selected_envs():
    h = FeatureHistory(2, 2, 1, "stack")
    h.reset(np.array([[1.0], [5.0]]))
    h.push(np.array([[2.0], [6.0]]), mask=np.array([True, False]))
    np.testing.assert_allclose(h.fused(), [[1, 2], [5, 5]])
    with pytest.raises(ValueError, match="history"):
        FeatureHistory(1, 1, 1)


@pytest.mark.parametrize("name", ["PVRFeatures", "TemporalEncoding", "FeatureFusion", "FLARE", "FeatureStack"])
def test_the_duplicate_wrappers_still_import_with_a_warning_naming_the_one_wrapper(name):
    import pvr_gym.wrappers as wrappers

    with pytest.warns(DeprecationWarning, match=rf"pvr_gym.wrappers.{name} is deprecated .*PVRObservation"):
        cls = getattr(wrappers, name)
    assert callable(cls) and name not in wrappers.__all__
    with pytest.raises(AttributeError, match="has no attribute 'Nope'"):
        wrappers.Nope  # noqa: B018
