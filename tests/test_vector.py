"""Vector env == single env, for the Gymnasium and SB3 paths, across autoresets."""

import gymnasium as gym
import numpy as np
import pytest

import pvr_gym

from conftest import FAST


def _assert_obs_close(vec_obs, i, single_obs):
    for key, value in single_obs.items():
        if key in ("pvr", "tokens"):
            np.testing.assert_allclose(vec_obs[key][i], value, atol=2e-4, rtol=1e-4, err_msg=key)
        else:
            np.testing.assert_array_equal(vec_obs[key][i], value, err_msg=key)


@pytest.mark.parametrize("env_id", ["PVR-BinPicking-TE-v0", "PVR-BinPicking-FLARE-v0"])
def test_make_vec_equals_single_envs_across_autoreset(env_id):
    n, horizon, steps = 2, 3, 7
    opts = dict(**FAST, horizon=horizon)
    vec = gym.make_vec(env_id, num_envs=n, **opts)
    singles = [gym.make(env_id, **opts) for _ in range(n)]
    assert vec.single_observation_space == singles[0].observation_space
    vobs, _ = vec.reset(seed=10)
    sobs = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    for i in range(n):
        _assert_obs_close(vobs, i, sobs[i])
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 4)).astype(np.float32)
    done = np.zeros(n, bool)
    for step in range(steps):
        vobs, vrew, vterm, vtrunc, _ = vec.step(actions[step])
        for i, env in enumerate(singles):
            if done[i]:  # NextStep autoreset: this step was a reset
                sobs[i], _ = env.reset()
                assert vrew[i] == 0 and not vtrunc[i]
            else:
                sobs[i], r, term, trunc, _ = env.step(actions[step, i])
                assert vtrunc[i] == trunc and vrew[i] == pytest.approx(r)
            _assert_obs_close(vobs, i, sobs[i])
        done = np.logical_or(vterm, vtrunc)
    assert vec.observation_space.contains(vobs)
    vec.close()
    for env in singles:
        env.close()


def test_sb3_vec_env_terminal_observation_and_reset_obs():
    n, horizon = 2, 2
    venv = pvr_gym.make_sb3_vec_env("PVR-DrawerOpen-TE-v0", num_envs=n, seed=3, **FAST, horizon=horizon)
    singles = [gym.make("PVR-DrawerOpen-TE-v0", **FAST, horizon=horizon) for _ in range(n)]
    obs = venv.reset()
    sobs = [env.reset(seed=3 + i)[0] for i, env in enumerate(singles)]
    for i in range(n):
        _assert_obs_close(obs, i, sobs[i])
    actions = np.zeros((n, 4), np.float32)
    for _ in range(horizon):
        venv.step_async(actions)
        obs, rewards, dones, infos = venv.step_wait()
    assert dones.all()
    for i, env in enumerate(singles):
        final, *_ = env.step(actions[i])
        final, _, _, trunc, _ = env.step(actions[i])
        assert trunc and infos[i]["TimeLimit.truncated"]
        terminal = {k: v[None] for k, v in infos[i]["terminal_observation"].items()}
        _assert_obs_close(terminal, 0, final)
        np.testing.assert_allclose(infos[i]["terminal_observation"]["te"], final["te"])
        reset_obs, _ = env.reset()
        _assert_obs_close(obs, i, reset_obs)  # SB3 gets the next episode's first obs
        assert "success" in infos[i]
    venv.close()
    for env in singles:
        env.close()


def test_ppo_trains_on_the_sb3_vec_env():
    from stable_baselines3 import PPO

    venv = pvr_gym.make_sb3_vec_env("PVR-DrawerOpen-TE-v0", num_envs=2, seed=0, **FAST, horizon=8)
    model = PPO("MultiInputPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(16)
    assert model.num_timesteps == 16  # one rollout: 2 envs x n_steps 8
    assert model._n_updates == 1  # one epoch over the rollout
    changed = [
        not np.array_equal(b.numpy(), p.detach().numpy())
        for b, p in zip(before, model.policy.parameters(), strict=True)
    ]
    assert any(changed)  # the update reached the policy
    venv.close()


def test_imitation_rollout_and_bc_on_the_env_without_adapters():
    imitation = pytest.importorskip("imitation", reason="install with scripts/setup.sh (imitation needs --no-deps)")
    from imitation.algorithms import bc
    from imitation.data import rollout
    from imitation.data.wrappers import RolloutInfoWrapper
    from stable_baselines3.common.policies import MultiInputActorCriticPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    assert imitation
    rng = np.random.default_rng(0)
    venv = DummyVecEnv([lambda: RolloutInfoWrapper(gym.make("PVR-DrawerOpen-TE-v0", **FAST, horizon=6))])
    trajs = rollout.rollout(None, venv, rollout.make_sample_until(min_episodes=2), rng=rng)
    assert len(trajs) >= 2 and len(trajs[0]) == 6
    transitions = rollout.flatten_trajectories(trajs)
    policy = MultiInputActorCriticPolicy(venv.observation_space, venv.action_space, lambda _: 1e-3)
    trainer = bc.BC(
        observation_space=venv.observation_space,
        action_space=venv.action_space,
        demonstrations=transitions,
        rng=rng,
        policy=policy,
        batch_size=4,
    )
    before = [p.detach().clone() for p in policy.parameters()]
    batches = []
    trainer.train(n_batches=2, on_batch_end=lambda: batches.append(1))
    assert len(batches) == 2
    moved = [
        not np.array_equal(b.numpy(), p.detach().numpy()) for b, p in zip(before, policy.parameters(), strict=True)
    ]
    assert any(moved)
    venv.close()


def test_parked_sub_envs_are_not_simulated_and_leave_the_others_bitwise_unchanged():
    """The evaluator parks sub-envs with no start left; the running ones must see exactly what they
    would with every sub-env running (a lone running row too), and a reset brings a parked one back."""
    n = 3
    opts = dict(**FAST, horizon=20)
    vec = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=n, **opts)
    twin = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=n, **opts)
    vec.reset(seed=5)
    twin.reset(seed=5)
    actions = np.random.default_rng(1).uniform(-1, 1, (4, n, 4)).astype(np.float32)
    for step, parked in enumerate([[0, 1, 0], [0, 1, 0], [0, 1, 1], [0, 1, 1]]):
        vec.park(np.array(parked, bool))
        running = ~np.array(parked, bool)
        vobs, *_ = vec.step(actions[step])
        tobs, *_ = twin.step(actions[step])
        for key in vobs:
            np.testing.assert_array_equal(vobs[key][running], tobs[key][running], err_msg=f"{key} step {step}")
    assert vec.pixel_envs.get_attr("elapsed_steps") == (4, 0, 2)
    obs, _ = vec.reset(seed=[None, 9, None], options={"reset_mask": np.array([False, True, False])})
    assert vec.pixel_envs.get_attr("parked") == (False, False, True)
    single = gym.make("PVR-BinPicking-TE-v0", **opts)
    _assert_obs_close(obs, 1, single.reset(seed=9)[0])
    vobs, *_ = vec.step(actions[0])
    _assert_obs_close(vobs, 1, single.step(actions[0, 1])[0])
    assert vec.pixel_envs.get_attr("elapsed_steps") == (5, 1, 2)
    with pytest.raises(ValueError, match=r"park mask must have shape \(3,\)"):
        vec.park([True])
    for env in (vec, twin, single):
        env.close()


def test_same_step_autoreset_restarts_only_the_finished_sub_env():
    """SameStep: when one sub-env ends, only its TE clock and history restart; the others' observations
    stay those of their own episode (a sub-env reset apart puts them out of step)."""
    from gymnasium.vector import AutoresetMode

    opts = dict(**FAST, horizon=3)
    vec = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP, **opts)
    single = gym.make("PVR-BinPicking-TE-v0", **opts)
    actions = np.random.default_rng(2).uniform(-1, 1, (5, 2, 4)).astype(np.float32)
    vec.reset(seed=20)
    vec.step(actions[0])
    obs, _ = vec.reset(seed=[None, 31], options={"reset_mask": np.array([False, True])})  # sub-env 1 restarts
    _assert_obs_close(obs, 1, single.reset(seed=31)[0])
    for step in (1, 2):  # sub-env 0 reaches its horizon at step 2, sub-env 1 is one step behind
        obs, _, _, trunc, info = vec.step(actions[step])
        expected, *_ = single.step(actions[step, 1])
        assert trunc.tolist() == [step == 2, False]
        _assert_obs_close(obs, 1, expected)
    fresh = gym.make("PVR-BinPicking-TE-v0", **opts)
    assert obs["te"][0].tolist() == fresh.reset(seed=0)[0]["te"].tolist()  # sub-env 0 restarted: step 0
    fresh.close()
    obs, _, _, trunc, info = vec.step(actions[3])  # now sub-env 1 ends: its final obs is in info
    expected, *_ = single.step(actions[3, 1])
    assert trunc.tolist() == [False, True]
    final = info["final_obs"][1]
    _assert_obs_close({k: v[None] for k, v in final.items()}, 0, expected)
    vec.close()
    single.close()
