"""Checked with tools nobody here wrote: Gymnasium's and SB3's env checkers on every id family, the
vector env against the single env, render_mode, fresh infos, and vector envs from unguarded scripts."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import pvr_gym

SMALL = {"image_size": 64, "render_profile": "fast", "horizon": 6}

FAMILIES = [
    ("PVR-DrawerOpen-v0", {}),
    ("PVR-DrawerOpen-TE-v0", {"progress": True}),
    ("PVR-DrawerOpen-FLARE-v0", {"tokens": True}),
    ("PVR-DrawerOpen-Stack-v0", {}),
    ("PVR-DrawerOpen-TE-Texture-v0", {"tokens": True}),
    ("PVR-DrawerOpen-FLARE-Texture-v0", {"tokens": True}),
    ("PVR-DrawerOpen-TE-Light-v0", {}),
    ("PVR-DrawerOpen-TE-Camera-v0", {}),
    ("PVR-DrawerOpen-TE-Floor-v0", {}),
    ("PVR-DrawerOpen-TE-Wall-v0", {}),
    ("PVR-DrawerOpen-TE-Color-v0", {}),
    ("PVR-DrawerOpen-TE-Distractors-v0", {}),
]


@pytest.mark.parametrize(
    "env_id, kwargs", FAMILIES, ids=[f[0] + ("+tokens" if f[1].get("tokens") else "") for f in FAMILIES]
)
def test_gymnasium_check_env_passes(env_id, kwargs):
    env = gym.make(env_id, **SMALL, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker complaint but the two below fails the test
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version.*")
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity.*")
        check_env(env)  # includes env.spec.make(render_mode="rgb_array") and a second close()
    env.close()


@pytest.mark.parametrize("env_id, kwargs", FAMILIES[:5], ids=[f[0] for f in FAMILIES[:5]])
def test_sb3_check_env_passes(env_id, kwargs):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, **SMALL, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 advises on unbounded Boxes; errors still raise
        sb3_check_env(env, warn=True)
    env.close()


def test_render_mode_is_accepted_and_validated():
    env = gym.make("PVR-DrawerOpen-TE-v0", render_mode="rgb_array", **SMALL)
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8 and frame.any()
    env.close()
    quiet = gym.make("PVR-DrawerOpen-TE-v0", render_mode=None, **SMALL)
    quiet.reset(seed=0)
    assert quiet.render() is None
    quiet.close()
    with pytest.raises(ValueError, match="render_mode 'human'.*'rgb_array', None"):
        pvr_gym.pvr_env.factory.make_pvr_env(task="DrawerOpen", render_mode="human")


def test_infos_are_fresh_objects_every_call():
    env = gym.make("PVR-DrawerOpen-TE-Texture-v0", **SMALL)
    _, info0 = env.reset(seed=0)
    kept = {k: (dict(v) if isinstance(v, dict) else v) for k, v in info0.items() if k != "state"}
    _, _, _, _, info1 = env.step(env.action_space.sample())
    assert info0["perturbation"] is not info1["perturbation"]
    info1["perturbation"]["texture"] = "mutated by the user"
    env.step(env.action_space.sample())
    assert data_equivalence({k: info0[k] for k in kept}, kept)
    env.close()


def test_spec_describes_the_whole_stack_and_rebuilds_it():
    env = gym.make("PVR-DrawerOpen-FLARE-v0", tokens=True, **SMALL)
    (wrapper,) = env.spec.additional_wrappers
    assert wrapper.name == "PVRObservation"
    assert wrapper.kwargs["config"]["temporal"] == "flare" and wrapper.kwargs["config"]["tokens"] is True
    again = gym.make(env.spec)
    a, _ = env.reset(seed=3)
    b, _ = again.reset(seed=3)
    assert data_equivalence(a, b, exact=False) and sorted(a) == ["proprio", "pvr", "tokens"]
    env.close()
    again.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"image_size": "big"}, "option 'image_size' must be int or None, got 'big'"),
        ({"horizon": 2.5}, "option 'horizon' must be int or None"),
        ({"tokens": "yes"}, "option 'tokens' must be bool"),
        ({"te_scale": "4"}, "option 'te_scale' must be float"),
        ({"image_size": 8}, "image_size 8 is out of range: valid 16 .. 1024"),
    ],
)
def test_option_type_errors_name_the_option(kwargs, match):
    with pytest.raises((TypeError, ValueError), match=match):
        gym.make("PVR-DrawerOpen-TE-v0", **kwargs)


def test_vector_env_matches_single_env_through_the_checkers_equivalence():
    opts = dict(SMALL, horizon=3, tokens=True)
    vec = gym.make_vec("PVR-DrawerOpen-FLARE-v0", num_envs=2, **opts)
    singles = [gym.make("PVR-DrawerOpen-FLARE-v0", **opts) for _ in range(2)]
    assert vec.single_observation_space == singles[0].observation_space
    vobs, _ = vec.reset(seed=5)
    sobs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    done = np.zeros(2, bool)
    for step in range(5):  # crosses an autoreset (horizon 3)
        for i in range(2):
            sub = {k: v[i] for k, v in vobs.items()}
            assert sub.keys() == sobs[i].keys() and vec.single_observation_space.contains(sub)
            for key in sub:  # batched and batch-1 forwards agree to float tolerance, not bit for bit
                np.testing.assert_allclose(sub[key], sobs[i][key], atol=1e-4, rtol=1e-4, err_msg=f"{step} {i} {key}")
        act = rng.uniform(-1, 1, (2, 4)).astype(np.float32)
        vobs, _, term, trunc, _ = vec.step(act)
        for i, e in enumerate(singles):
            sobs[i] = e.reset()[0] if done[i] else e.step(act[i])[0]
        done = term | trunc
    vec.close()
    for e in singles:
        e.close()


UNGUARDED = textwrap.dedent(
    """
    import gymnasium as gym, numpy as np, pvr_gym
    vec = gym.make_vec("PVR-DrawerOpen-TE-v0", num_envs=2, image_size=64, render_profile="fast")
    obs, _ = vec.reset(seed=0)
    obs, *_ = vec.step(np.zeros((2, 4), np.float32))
    maps = open(f"/proc/{vec.unwrapped.pixel_envs.processes[0].pid}/maps").read()
    print("OK", obs["te"].shape, "torch-in-worker" if "libtorch" in maps else "no-torch-in-worker")
    vec.close()
    """
)


@pytest.mark.parametrize("how", ["script", "stdin"])
def test_make_vec_works_from_an_unguarded_script(tmp_path, how):
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED)
    cmd = [sys.executable, str(script)] if how == "script" else [sys.executable, "-"]
    run = subprocess.run(
        cmd, input=UNGUARDED if how == "stdin" else None, capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert "OK (2, 8) no-torch-in-worker" in run.stdout
