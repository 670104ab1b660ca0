"""The paper's video PVRs: upstream (Hugging Face) checkpoints load strictly and compute the same,
and the observation wrappers feed them each env's last T frames."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from pvr_gym import encoders
from pvr_gym.encoders.video import VIDEO_SPECS

from conftest import FAST

transformers = pytest.importorskip("transformers")

SMALL = {"hidden_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2, "intermediate_size": 64}

UPSTREAM = {  # the HF repos' layouts: the base model under a prefix, plus the task head
    "timesformer-b16": lambda sd: {
        **{"timesformer." + k: v for k, v in sd.items()},
        "classifier.weight": torch.zeros(400, 32),
    },
    "videomae-b16": lambda sd: {
        **{"videomae." + k: v for k, v in sd.items()},
        "encoder_to_decoder.weight": torch.zeros(4, 4),
        "decoder.head.weight": torch.zeros(4, 4),
        "mask_token": torch.zeros(1, 1, 4),
    },
    "vivit-b16": lambda sd: {**{"vivit." + k: v for k, v in sd.items()}, "classifier.weight": torch.zeros(400, 32)},
}


# MCG-NJU/videomae-base config.json, as published (a VideoMAEForPreTraining checkpoint).
VIDEOMAE_BASE_JSON = """{"architectures": ["VideoMAEForPreTraining"], "attention_probs_dropout_prob": 0.0,
 "decoder_hidden_size": 384, "decoder_intermediate_size": 1536, "decoder_num_attention_heads": 6,
 "decoder_num_hidden_layers": 4, "hidden_act": "gelu", "hidden_dropout_prob": 0.0, "hidden_size": 768,
 "image_size": 224, "initializer_range": 0.02, "intermediate_size": 3072, "layer_norm_eps": 1e-12,
 "model_type": "videomae", "norm_pix_loss": true, "num_attention_heads": 12, "num_channels": 3,
 "num_frames": 16, "num_hidden_layers": 12, "patch_size": 16, "qkv_bias": true, "tubelet_size": 2,
 "use_mean_pooling": false}"""


def _upstream_config(spec):
    if spec.name == "videomae-b16":
        import json

        return transformers.VideoMAEConfig(**{**json.loads(VIDEOMAE_BASE_JSON), **SMALL})
    return getattr(transformers, spec.extra["config"])(**{**spec.extra["config_kwargs"], **SMALL})


@pytest.mark.parametrize("spec", VIDEO_SPECS, ids=lambda s: s.name)
def test_video_checkpoint_loads_strictly_and_computes_the_same(spec, tmp_path, pvr_home):
    config = _upstream_config(spec)
    kwargs = {"add_pooling_layer": False} if spec.extra["model"] == "VivitModel" else {}
    torch.manual_seed(0)
    ref = getattr(transformers, spec.extra["model"])(config, **kwargs).eval()
    path = tmp_path / spec.weights.filename
    state = UPSTREAM[spec.name](ref.state_dict())
    if spec.name == "videomae-b16":  # use_mean_pooling=false: the final layernorm is in the file
        assert "videomae.layernorm.weight" in state
    torch.save(state, path)
    registered = spec.weights.sha256 is not None  # a test file cannot have the real file's hash
    enc = encoders.load(spec.name, weights=path, arch_kwargs=SMALL, allow_custom_weights=registered)
    clip = np.random.default_rng(0).integers(0, 255, (1, spec.frames, 64, 64, 3), dtype=np.uint8)
    out = enc(clip)
    with torch.inference_mode():
        hidden = ref(pixel_values=enc.preprocess(clip)).last_hidden_state
    prefix = spec.extra["prefix_tokens"]
    want = hidden[:, 0] if spec.extra["pooling"] == "cls" else hidden[:, prefix:].mean(1)
    if spec.name == "videomae-b16":  # the mean is over layer-normed tokens
        assert ref.layernorm is not None
    torch.testing.assert_close(out.global_, want, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(out.tokens, hidden[:, prefix:], atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError, match=f"takes clips \\[B, {spec.frames}, H, W, 3\\]"):
        enc(clip[:, :2])


@pytest.fixture(scope="module")
def tiny_video_pvr():
    base = encoders.get_spec("videomae-b16")
    spec = dataclasses.replace(
        base,
        name="test-tiny-videomae",
        random_weights=True,
        weights=None,
        frames=3,
        global_dim=32,
        token_dim=32,
        extra={**base.extra, "config_kwargs": {**SMALL, "num_frames": 3, "tubelet_size": 1}},
    )
    encoders.register_pvr(spec, overwrite=True)
    return spec


def test_wrapper_feeds_the_last_t_frames(tiny_video_pvr):
    from pvr_gym.envs import MetaWorldPixelEnv

    env = gym.make("PVR-DrawerOpen-v0", pvr=tiny_video_pvr.name, **FAST)
    pixel = MetaWorldPixelEnv("DrawerOpen", **FAST)
    from pvr_gym.pvr_env.encoder_cache import _cached_encoder

    encoder = _cached_encoder(tiny_video_pvr.name, "cpu", "fp32", None, False)
    obs, _ = env.reset(seed=0)
    frames = [pixel.reset(seed=0)[0]["image"]]
    clip = np.stack([frames[0]] * 3)[None]
    np.testing.assert_allclose(obs["pvr"], encoder(clip).global_[0].numpy(), atol=1e-5)
    actions = np.random.default_rng(1).uniform(-1, 1, (4, 4)).astype(np.float32)
    for act in actions:
        obs, *_ = env.step(act)
        frames.append(pixel.step(act)[0]["image"])
    clip = np.stack(frames[-3:])[None]
    np.testing.assert_allclose(obs["pvr"], encoder(clip).global_[0].numpy(), atol=1e-5)
    env.close()
    pixel.close()


def test_vector_env_matches_single_env_for_video_pvrs(tiny_video_pvr):
    opts = dict(**FAST, horizon=2, pvr=tiny_video_pvr.name)
    vec = gym.make_vec("PVR-DrawerOpen-v0", num_envs=2, **opts)
    singles = [gym.make("PVR-DrawerOpen-v0", **opts) for _ in range(2)]
    vobs, _ = vec.reset(seed=0)
    sobs = [e.reset(seed=i)[0] for i, e in enumerate(singles)]
    done = np.zeros(2, bool)
    for step in range(4):
        for i in range(2):
            np.testing.assert_allclose(vobs["pvr"][i], sobs[i]["pvr"], atol=1e-4, err_msg=f"step {step} env {i}")
        act = np.zeros((2, 4), np.float32)
        vobs, _, term, trunc, _ = vec.step(act)
        for i, e in enumerate(singles):
            sobs[i] = e.reset()[0] if done[i] else e.step(act[i])[0]
        done = term | trunc
    vec.close()
    for e in singles:
        e.close()


def test_vivit_pixels_span_minus_one_to_one_as_in_scenic():
    base = encoders.get_spec("vivit-b16")
    tiny = dataclasses.replace(
        base,
        name="test-tiny-vivit",
        random_weights=True,
        weights=None,
        frames=2,
        extra={**base.extra, "config_kwargs": {**SMALL, "num_frames": 2, "image_size": 224}},
    )
    encoders.register_pvr(tiny, overwrite=True)
    enc = encoders.load("test-tiny-vivit")
    clip = np.zeros((1, 2, 224, 224, 3), np.uint8)
    clip[..., 1] = 255
    x = enc.preprocess(clip)  # [B, T, 3, S, S]
    torch.testing.assert_close(x[:, :, 0].min(), torch.tensor(-1.0)) and None
    torch.testing.assert_close(x[:, :, 1].max(), torch.tensor(1.0))  # not the HF processor's [-3, 1]


VIDEO_ENV = dict(render_profile="fast", image_size=64)


@pytest.fixture(scope="module")
def video_demos(tmp_path_factory):
    from pvr_gym.data import collect_demos

    return collect_demos("DrawerOpen", n=2, root=tmp_path_factory.mktemp("demos"), **VIDEO_ENV)


def test_feature_cache_holds_each_steps_clip_as_the_env_builds_it(tiny_video_pvr, video_demos, tmp_path):
    from pvr_gym.data import extract_features
    from pvr_gym.data.features import step_clips

    frames = np.arange(5)[:, None] * np.ones((5, 2), int)  # frame i holds i
    assert step_clips(frames, 3, slice(0, 5))[:, :, 0].tolist() == [
        [0, 0, 0],
        [0, 0, 1],
        [0, 1, 2],
        [1, 2, 3],
        [2, 3, 4],
    ]
    enc = encoders.load(tiny_video_pvr.name)
    cache = extract_features(video_demos, enc, tokens=True, root=tmp_path, batch=4)  # batches cut across clips
    assert cache.index["clip_frames"] == 3 and cache.tokens.shape[1:] == (enc.num_tokens, 32)
    ep = video_demos.episode(0)
    env = gym.make("PVR-DrawerOpen-v0", pvr=tiny_video_pvr.name, **VIDEO_ENV)
    obs, _ = env.reset(seed=int(video_demos.manifest["episodes"][0]["seed"]))
    sl = cache.episode_slice(0)
    for t in range(6):  # the env's observation at step t = the cached feature of step t
        np.testing.assert_allclose(obs["pvr"], cache.global_[sl][t].astype(np.float32), atol=2e-2, err_msg=f"step {t}")
        obs, *_ = env.step(ep["actions"][t])
    env.close()


def test_partial_reset_restarts_only_the_masked_windows(tiny_video_pvr):
    """The keep-busy evaluator resets finished sub-envs alone: the others' clips must not change."""
    from pvr_gym.pvr_env.config import PVREnvConfig
    from pvr_gym.pvr_env.vector import PVRVectorEnv

    cfg = PVREnvConfig.from_kwargs(task="DrawerOpen", pvr=tiny_video_pvr.name, **VIDEO_ENV)
    vec = PVRVectorEnv(cfg, 2)
    singles = [gym.make("PVR-DrawerOpen-v0", pvr=tiny_video_pvr.name, **VIDEO_ENV) for _ in range(2)]
    vec.reset(seed=[0, 1])
    for i, e in enumerate(singles):
        e.reset(seed=i)
    act = np.full((2, 4), 0.5, np.float32)
    for _ in range(2):
        vec.step(act)
        for i, e in enumerate(singles):
            e.step(act[i])
    vobs, _ = vec.reset(seed=[7, None], options={"reset_mask": np.array([True, False])})
    fresh, _ = singles[0].reset(seed=7)
    np.testing.assert_allclose(vobs["pvr"][0], fresh["pvr"], atol=1e-4)
    vobs, *_ = vec.step(act)  # env 1 continued: its window holds its last 3 frames, no repeats
    np.testing.assert_allclose(vobs["pvr"][1], singles[1].step(act[1])[0]["pvr"], atol=1e-4)
    np.testing.assert_allclose(vobs["pvr"][0], singles[0].step(act[0])[0]["pvr"], atol=1e-4)
    vec.close()
    for e in singles:
        e.close()


def test_sb3_vec_env_runs_video_pvrs_with_terminal_clips(tiny_video_pvr):
    """SameStep autoreset: the terminal observation ends the old clip, the returned one starts a new clip."""
    from stable_baselines3.common.vec_env import VecEnv

    from pvr_gym.pvr_env.sb3 import make_sb3_vec_env

    opts = dict(**VIDEO_ENV, horizon=3, pvr=tiny_video_pvr.name)
    venv = make_sb3_vec_env("PVR-DrawerOpen-v0", num_envs=2, seed=0, **opts)
    assert isinstance(venv, VecEnv)
    singles = [gym.make("PVR-DrawerOpen-v0", **opts) for _ in range(2)]
    obs = venv.reset()
    sobs = [e.reset(seed=i)[0] for i, e in enumerate(singles)]  # SB3 seeds env i with seed + i
    act = np.zeros((2, 4), np.float32)
    for step in range(3):
        np.testing.assert_allclose(obs["pvr"], np.stack([o["pvr"] for o in sobs]), atol=1e-4, err_msg=f"step {step}")
        obs, _, dones, infos = venv.step(act)
        sobs = [e.step(act[i])[0] for i, e in enumerate(singles)]
    assert dones.all()
    for i, e in enumerate(singles):
        np.testing.assert_allclose(infos[i]["terminal_observation"]["pvr"], sobs[i]["pvr"], atol=1e-4)
        assert infos[i]["TimeLimit.truncated"]
        np.testing.assert_allclose(obs["pvr"][i], e.reset()[0]["pvr"], atol=1e-4)  # a new clip: first frame x 3
    venv.close()
    for e in singles:
        e.close()


def test_benchmark_runs_a_video_pvr_and_records_its_inference_time(tiny_video_pvr, tmp_path, monkeypatch):
    from pvr_gym.bench import get_suite, run_suite, tables

    monkeypatch.setenv("PVR_GYM_HOME", str(tmp_path / "home"))
    suite = dataclasses.replace(
        get_suite("video"),
        tasks=("DrawerOpen",),
        demos=2,
        seeds=(0,),
        episodes=2,
        image_size=64,
        render_profile="fast",
        horizon=100,
        n_batches=10,
        batch_size=32,
    )
    summary = run_suite(suite, tmp_path / "video", pvr=tiny_video_pvr.name)
    assert {r["method"] for r in summary["records"]} == {"global", "global+te"} and len(summary["records"]) == 4
    assert summary["pvr"]["name"] == tiny_video_pvr.name and summary["inference_ms_per_step"] > 0
    assert "ms per step (batch 1, cpu)" in tables(summary)
    assert get_suite("video").hash != get_suite("paper").hash


def test_a_video_pvr_on_an_onnx_suite_falls_back_to_torch(tiny_video_pvr):
    """`rank` prefers ONNX Runtime, which runs image PVRs only: its jobs load a video PVR on PyTorch."""
    from pvr_gym.bench import get_suite
    from pvr_gym.bench.jobs import load_suite_encoder

    assert get_suite("rank").runtime == "onnx"
    enc = load_suite_encoder(get_suite("rank"), tiny_video_pvr.name, "cpu")
    assert enc.runtime == "torch" and enc.frames == 3
