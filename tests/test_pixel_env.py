import gc
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pvr_gym.envs import CAMERAS, MetaWorldPixelEnv

from conftest import thumbnail

GOLDEN = json.loads((Path(__file__).parent / "golden" / "renders.json").read_text())


def test_observation_matches_space_and_documented_dims():
    env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["image"].shape == (224, 224, 3) and obs["image"].dtype == np.uint8
    np.testing.assert_allclose(obs["proprio"], info["state"][:4].astype(np.float32))
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    assert info["success"] in (0.0, 1.0) and info["render_profile"] == "fast" and info["camera"] == "corner4"
    env.close()


def _start(env, seed):
    obs, info = env.reset(seed=seed)
    return obs["image"], info["state"]


def test_same_seed_same_start_and_frames():
    a = MetaWorldPixelEnv("PickPlaceWall", render_profile="fast")
    b = MetaWorldPixelEnv("PickPlaceWall", render_profile="fast")
    img_a, st_a = _start(a, 7)
    _start(b, 3)  # b's history must not matter
    img_b, st_b = _start(b, 7)
    np.testing.assert_array_equal(st_a, st_b)
    np.testing.assert_array_equal(img_a, img_b)
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 4)).astype(np.float32)
    for act in actions:
        oa, *_ = a.step(act)
        ob, *_ = b.step(act)
        np.testing.assert_array_equal(oa["image"], ob["image"])
    a.close()
    b.close()


def test_different_seeds_give_many_distinct_starts():
    env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    starts = {tuple(np.round(env.reset(seed=s)[1]["state"][4:7], 6)) for s in range(60)}
    env.close()
    assert len(starts) == 60  # MetaWorld's own seeding has only 50 presampled starts


def test_unseeded_resets_continue_a_reproducible_sequence():
    env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    env.reset(seed=11)
    seq1 = [env.reset()[1]["episode_seed"] for _ in range(3)]
    env.reset(seed=11)
    seq2 = [env.reset()[1] for _ in range(3)]
    assert seq1 == [i["episode_seed"] for i in seq2]
    # The recorded episode seed reproduces that episode exactly.
    replay = env.reset(seed=seq2[1]["episode_seed"])[1]
    np.testing.assert_array_equal(replay["state"], seq2[1]["state"])
    env.close()


def test_seed_gives_same_start_in_another_process():
    code = (
        "import pvr_gym, hashlib; from pvr_gym.envs import MetaWorldPixelEnv;"
        "e=MetaWorldPixelEnv('BinPicking', render_profile='fast'); o,i=e.reset(seed=5);"
        "print(hashlib.sha256(i['state'].tobytes()).hexdigest())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    import hashlib

    here = hashlib.sha256(env.reset(seed=5)[1]["state"].tobytes()).hexdigest()
    env.close()
    assert out.stdout.strip().splitlines()[-1] == here


def test_truncation_at_horizon_and_step_after_end_raises():
    env = MetaWorldPixelEnv("DrawerOpen", render_profile="fast", horizon=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(4, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]
    with pytest.raises(RuntimeError, match="horizon"):
        env.step(np.zeros(4, np.float32))
    env.close()


def test_terminate_on_success_with_scripted_expert():
    from metaworld.policies import ENV_POLICY_MAP

    env = MetaWorldPixelEnv("DrawerOpen", render_profile="fast", terminate_on_success=True)
    policy = ENV_POLICY_MAP["drawer-open-v3"]()
    _, info = env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(policy.get_action(info["state"]))
    steps = env.elapsed_steps
    env.close()
    assert terminated and info["success"] == 1.0 and steps < env.horizon


@pytest.mark.parametrize("key", sorted(GOLDEN))
def test_render_matches_golden_thumbnail(key):
    task, camera, profile = key.split("/")
    env = MetaWorldPixelEnv(task, camera=camera, render_profile=profile)
    frame = env.reset(seed=0)[0]["image"]
    env.close()
    golden = np.array(GOLDEN[key])
    thumb = thumbnail(frame)
    assert frame.mean() > 20, "black frame"
    assert np.abs(thumb - golden).mean() < 4.0, "render drifted from the golden thumbnail"
    if camera.startswith("corner"):  # an upside-down frame must fail this test
        assert np.abs(thumbnail(frame[::-1, ::-1]) - golden).mean() > 10.0


def test_closing_other_envs_never_corrupts_a_live_one():
    live = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    first = live.reset(seed=0)[0]["image"]
    for i in range(4):
        other = MetaWorldPixelEnv("DrawerOpen", camera=CAMERAS[i % 4], render_profile="fast")
        other.reset(seed=i)
        other.close()
        del other
        gc.collect()
        again = live.reset(seed=0)[0]["image"]
        np.testing.assert_array_equal(again, first)
    live.close()


def test_two_live_envs_render_their_own_scenes_interleaved():
    a = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    b = MetaWorldPixelEnv("DrawerOpen", render_profile="fast")
    ref_a = a.reset(seed=0)[0]["image"]
    ref_b = b.reset(seed=0)[0]["image"]
    for _ in range(3):
        np.testing.assert_array_equal(a.reset(seed=0)[0]["image"], ref_a)
        np.testing.assert_array_equal(b.reset(seed=0)[0]["image"], ref_b)
    assert np.abs(ref_a.astype(int) - ref_b).mean() > 5
    a.close()
    b.close()


def test_many_envs_created_and_closed_never_render_black():
    for i in range(8):
        env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
        frame = env.reset(seed=0)[0]["image"]
        assert frame.mean() > 20, f"black frame on env #{i}"
        env.close()
        gc.collect()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"camera": "top"}, "unknown camera 'top'.*corner4"),
        ({"render_profile": "pretty"}, "unknown render profile 'pretty'.*benchmark"),
        ({"task": "Nope"}, "unknown task 'Nope'"),
        ({"horizon": 0}, "horizon must be >= 1"),
    ],
)
def test_bad_options_name_the_valid_choices(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MetaWorldPixelEnv(**{"task": "BinPicking", **kwargs})


def test_torch_imports_after_software_gl_without_crashing():
    # Mesa's llvmpipe and triton both bundle LLVM; importing triton after a GL context segfaulted.
    code = (
        "import pvr_gym; from pvr_gym.envs import MetaWorldPixelEnv;"
        "e=MetaWorldPixelEnv('BinPicking', render_profile='fast'); e.reset(seed=0);"
        "import timm, torch._dynamo; from pvr_gym import encoders; encoders.load('efficientnet-lite0'); print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


@pytest.mark.parametrize(
    "task",
    [
        "Assembly",
        "CoffeePull",
        "ButtonPressWall",
        "PickPlaceWall",
        "BinPicking",
        "DrawerOpen",
        "PegInsertSide",
        "ShelfPlace",
        "Disassemble",
        "BoxClose",
    ],
)
def test_scripted_expert_succeeds_on_every_paper_task(task):
    # Regression: MetaWorld clips states to an observation space cached while the goal was hidden,
    # which zeroed the goal and made goal-reading experts (peg-insert-side) fail every episode.
    import warnings

    from metaworld.policies import ENV_POLICY_MAP

    env = MetaWorldPixelEnv(task, render_profile="fast", image_size=32, terminate_on_success=True)
    policy = ENV_POLICY_MAP[env.task.env_name]()
    _, info = env.reset(seed=1_000_000)
    assert np.abs(info["state"][36:39]).sum() > 0, "the goal is missing from the state"
    done = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while not done:
            _, _, terminated, truncated, info = env.step(np.clip(policy.get_action(info["state"]), -1, 1))
            assert np.abs(info["state"][36:39]).sum() > 0
            done = terminated or truncated
    env.close()
    assert terminated, f"the {task} expert did not succeed within {env.horizon} steps"
