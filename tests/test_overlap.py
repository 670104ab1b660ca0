"""The overlapped pipeline: groups that alternate see exactly what single envs see; the evaluator's choice."""

from __future__ import annotations

import types

import gymnasium as gym
import numpy as np
import pytest

from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.overlap import SimulatedEncoder, closed_loop_rate, group_sizes, should_overlap
from pvr_gym.pvr_env.vector import PVRVectorEnv

from conftest import FAST

OPTS = dict(task="DrawerOpen", temporal="te", horizon=4, image_size=64, **FAST)


def test_group_sizes_split_evenly_and_reject_nonsense():
    assert group_sizes(4) == [2, 2] and group_sizes(5) == [3, 2] and group_sizes(1) == [1]
    assert sum(group_sizes(7, 3)) == 7
    with pytest.raises(ValueError, match="num_envs >= 1"):
        group_sizes(0)


def test_overlap_is_chosen_only_off_the_cpu(encoder):
    assert not should_overlap(encoder, 4)  # rendering and encoding share the cores: no gain
    sim = SimulatedEncoder(10, 4)
    assert should_overlap(sim, 4) and not should_overlap(sim, 1)


def test_alternating_groups_observe_what_single_envs_observe(encoder):
    """Group A is sent its actions before group B is received (the overlapped order); across an
    autoreset every sub-env's observation still equals the single env's for the same seed."""
    cfg = PVREnvConfig.from_kwargs(**OPTS)
    groups = [PVRVectorEnv(cfg, 1, encoder=encoder), PVRVectorEnv(cfg, 2, encoder=encoder)]
    singles = [
        gym.make("PVR-DrawerOpen-TE-v0", **{k: v for k, v in OPTS.items() if k not in ("task", "temporal")})
        for _ in range(3)
    ]
    seeds = [[7], [20, 21]]
    obs = [g.reset(seed=s)[0] for g, s in zip(groups, seeds, strict=True)]
    single_obs = [env.reset(seed=s)[0] for env, s in zip(singles, [7, 20, 21], strict=True)]
    rng = np.random.default_rng(0)
    single_done = np.zeros(3, bool)
    try:
        for _ in range(6):  # horizon 4: crosses an autoreset
            actions = [rng.uniform(-1, 1, (g.num_envs, 4)).astype(np.float32) for g in groups]
            for g, a in zip(groups, actions, strict=True):
                g.step_async(a)
            for gi, g in enumerate(groups):
                obs[gi], _, term, trunc, _ = g.step_wait()
            flat_actions = np.concatenate(actions)
            for j, env in enumerate(singles):
                if single_done[j]:
                    single_obs[j], _ = env.reset()
                    single_done[j] = False
                else:
                    single_obs[j], _, t, tr, _ = env.step(flat_actions[j])
                    single_done[j] = t or tr
            vec_obs = {k: np.concatenate([o[k] for o in obs]) for k in obs[0]}
            for j in range(3):
                np.testing.assert_allclose(vec_obs["pvr"][j], single_obs[j]["pvr"], atol=2e-4, rtol=1e-4)
                np.testing.assert_array_equal(vec_obs["te"][j], single_obs[j]["te"])
                np.testing.assert_array_equal(vec_obs["proprio"][j], single_obs[j]["proprio"])
    finally:
        for env in [*groups, *singles]:
            env.close()


class _ProprioPolicy:
    """Deterministic and blind to float noise in the features: acts from the hand position and step."""

    def predict(self, obs, deterministic=True):
        p = obs["proprio"][:, :3]
        return np.tanh(np.concatenate([np.sin(5 * p), np.cos(obs["te"][:, :1])], axis=1)), None


def test_overlapped_evaluation_gives_the_plain_evaluations_records(encoder):
    from pvr_gym.baselines import evaluate

    cfg = PVREnvConfig.from_kwargs(**{**OPTS, "horizon": 6})
    seeds = [3, 4, 5, 6, 7]
    plain, _ = evaluate(_ProprioPolicy(), cfg, seeds, num_envs=3, overlap=False)
    seen = []
    overlapped, _ = evaluate(_ProprioPolicy(), cfg, seeds, num_envs=3, overlap=True, on_records=seen.extend)
    assert [r.episode_seed for r in overlapped] == seeds and sorted(r.episode_seed for r in seen) == seeds
    assert [(r.success, r.steps) for r in overlapped] == [(r.success, r.steps) for r in plain]
    stateful = types.SimpleNamespace(predict=_ProprioPolicy().predict, reset=lambda mask: None)
    with pytest.raises(ValueError, match="stateless policy"):
        evaluate(stateful, cfg, seeds, num_envs=2, overlap=True)


def test_closed_loop_rate_counts_sub_env_steps(encoder):
    """The rate is sub-env steps (not group steps) per second: bounded by the actions this test hands
    out, counted here, over the wall time measured here."""
    import time

    sim = SimulatedEncoder(0.0, 2, encoder.global_dim)
    cfg = PVREnvConfig.from_kwargs(**OPTS)
    groups = [PVRVectorEnv(cfg, 2, encoder=sim), PVRVectorEnv(cfg, 2, encoder=sim)]
    handed = [0]

    def act(obs):
        handed[0] += len(obs["proprio"])
        return np.zeros((len(obs["proprio"]), 4), np.float32)

    try:
        t0 = time.perf_counter()
        rate = closed_loop_rate(groups, act, seconds=0.5, warmup_steps=2)
        wall = time.perf_counter() - t0
    finally:
        for g in groups:
            g.close()
    # Every timed sub-env step was handed an action; untimed: the first sends and 2 warm-up rounds (2 x 2 x 2
    # rows) and the last send. The timed window is at least 0.5 s and at most the whole call.
    assert rate * 0.5 <= handed[0]
    assert rate * wall >= handed[0] - 4 - 8 - 4


def test_render_devices_spread_workers_over_egl_devices_or_say_why_not(monkeypatch):
    from pvr_gym.pvr_env.vector import render_devices_for

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("MUJOCO_EGL_DEVICE_ID", raising=False)
    assert render_devices_for("0,1", 5) == [0, 1, 0, 1, 0]
    assert render_devices_for([2], 2) == [2, 2]
    assert render_devices_for("none", 2) == [None, None]
    with pytest.raises(ValueError, match="EGL device ids like '0,1', got 'gpu0'"):
        render_devices_for("gpu0", 2)
    with pytest.raises(ValueError, match="non-negative"):
        render_devices_for("-1", 2)
    monkeypatch.setenv("MUJOCO_EGL_DEVICE_ID", "0")
    assert render_devices_for("auto", 3) == [None] * 3  # the user's choice stands
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert render_devices_for(None, 2) == [None, None]
    with pytest.raises(ValueError, match="set MUJOCO_GL=egl"):
        render_devices_for("0", 2)
