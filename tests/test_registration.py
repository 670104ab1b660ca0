import gymnasium as gym
import numpy as np
import pytest

import pvr_gym

from conftest import FAST


def test_ids_for_the_ten_tasks_and_all_variants():
    ids = pvr_gym.list_envs(paper_only=True)
    assert len(ids) == 40 * 9  # 10 tasks x 4 temporal inputs x (clean + 8 perturbations)
    for task in ("BinPicking", "PegInsertSide", "ButtonPressWall", "BoxClose"):
        for suffix in ("", "-TE", "-FLARE", "-Stack"):
            assert f"PVR-{task}{suffix}-v0" in ids
    assert "PVR-SweepInto-TE-v0" in pvr_gym.list_envs()
    assert pvr_gym.parse_env_id("PVR-PegInsertSide-FLARE-v0") == {"task": "PegInsertSide", "temporal": "flare"}


def test_bad_id_lists_grammar():
    with pytest.raises(
        ValueError, match=r"Grammar: PVR-<Task>\[-TE\|-FLARE\|-Stack\]\[-<Perturbation>\]-v0.*Texture.*BinPicking"
    ):
        pvr_gym.parse_env_id("PVR-BinPicking-Fancy-v0")


def test_make_te_env_default_pvr_and_spec_records_profile():
    env = gym.make("PVR-BinPicking-TE-v0", **FAST)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"pvr", "proprio", "te"}
    assert obs["pvr"].shape == (1280,) and obs["te"].shape == (8,)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert "success" in info and info["render_profile"] == "fast"
    assert env.spec.kwargs["render_profile"] == "fast"
    env.close()
    env = gym.make("PVR-BinPicking-v0")
    assert env.spec.kwargs["render_profile"] == "benchmark"
    env.close()


@pytest.mark.parametrize(
    "env_id, kwargs, keys, pvr_dim",
    [
        ("PVR-DrawerOpen-v0", {"tokens": True}, {"pvr", "proprio", "tokens"}, 1280),
        ("PVR-DrawerOpen-FLARE-v0", {}, {"pvr", "proprio"}, 3 * 1280),
        ("PVR-DrawerOpen-Stack-v0", {"history": 2}, {"pvr", "proprio"}, 2 * 1280),
        ("PVR-DrawerOpen-v0", {"progress": True}, {"pvr", "proprio", "progress"}, 1280),
        ("PVR-DrawerOpen-TE-v0", {"te_frequencies": 4, "progress": True}, {"pvr", "proprio", "te", "progress"}, 1280),
    ],
)
def test_variants_observation_keys(env_id, kwargs, keys, pvr_dim):
    env = gym.make(env_id, **FAST, **kwargs)
    obs, _ = env.reset(seed=1)
    assert set(obs) == keys and obs["pvr"].shape == (pvr_dim,)
    assert env.observation_space.contains(obs)
    if "tokens" in obs:
        assert obs["tokens"].shape == (49, 1280)
    env.close()


def test_flare_env_first_obs_has_zero_deltas():
    env = gym.make("PVR-DrawerOpen-FLARE-v0", **FAST)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["pvr"][: 2 * 1280], 0)
    obs, *_ = env.step(np.zeros(4, np.float32))
    assert np.abs(obs["pvr"][1280 : 2 * 1280]).sum() > 0
    env.close()


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"pvr": "dinov9"}, ValueError, "unknown PVR 'dinov9'.*efficientnet-lite2"),
        ({"camera": "front"}, ValueError, "unknown camera 'front'.*corner4"),
        ({"render_profile": "nice"}, ValueError, "unknown render profile 'nice'.*fast"),
        ({"dtype": "int8"}, ValueError, "unknown dtype 'int8'"),
        (
            {"device": "cuda:0"} if not __import__("torch").cuda.is_available() else {"device": "tpu"},
            ValueError,
            "device",
        ),
        ({"colour": "red"}, TypeError, "unknown option.*'colour'.*valid options: task, temporal, pvr"),
        ({"te_mode": "nerf"}, ValueError, "unknown TE mode 'nerf'"),
    ],
)
def test_bad_options_fail_at_once_with_choices(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        gym.make("PVR-BinPicking-TE-v0", **kwargs)


def test_the_one_wrapper_over_a_pixel_env_of_your_own_is_the_registered_env():
    """``PVRObservation`` over a bare pixel env (what the docs show for an env of your own) gives exactly
    the ``PVR-*`` env's observations: one frames -> features step."""
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv
    from pvr_gym.pvr_env.observation import PVRObservation

    env = gym.make("PVR-DrawerOpen-v0", tokens=True, **FAST)
    cfg = env.get_wrapper_attr("cfg")
    wrapped = PVRObservation(MetaWorldPixelEnv(**cfg.pixel_kwargs()), cfg)
    pairs = [(env.reset(seed=3)[0], wrapped.reset(seed=3)[0])]
    action = np.full(4, 0.3, np.float32)
    pairs += [(env.step(action)[0], wrapped.step(action)[0]) for _ in range(2)]
    for ref, obs in pairs:
        assert set(obs) == {"pvr", "tokens", "proprio"} and wrapped.observation_space.contains(obs)
        for key in obs:
            np.testing.assert_array_equal(obs[key], ref[key])
    env.close()
    wrapped.close()
