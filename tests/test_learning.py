"""Demos, the feature cache, the heads, BC through imitation and the causal transformer."""

import dataclasses
import types

import gymnasium as gym
import numpy as np
import pytest
import torch

from pvr_gym.baselines import (
    AFAExtractor,
    AttentiveFeatureAggregation,
    GlobalExtractor,
    SpatialSoftmaxExtractor,
    TokenLearnerExtractor,
    TrainConfig,
    evaluate,
    load_policy,
    save_policy,
    train_bc,
)
from pvr_gym.baselines.bc import UnsafePolicyError
from pvr_gym.baselines.transformer import ChunkingAgent, CTConfig, train_transformer
from pvr_gym.data import DEMO_SEED_BASE, collect_demos, extract_features, load_demo_set

pytest.importorskip("imitation", reason="install with scripts/setup.sh")

DEMO = dict(task="DrawerOpen", render_profile="fast", image_size=64)


@pytest.fixture(scope="module")
def demo_root(tmp_path_factory):
    return tmp_path_factory.mktemp("demos")


@pytest.fixture(scope="module")
def demos(demo_root):
    return collect_demos(n=2, root=demo_root, **DEMO)


def test_demos_are_successful_seeded_and_recorded(demos):
    assert len(demos) == 2
    m = demos.manifest
    assert m["config"]["camera"] == "corner4" and m["config"]["render_profile"] == "fast"
    assert {"metaworld", "mujoco", "gymnasium"} <= set(m["versions"])
    for entry in m["episodes"]:
        assert entry["seed"] >= DEMO_SEED_BASE  # never an evaluation start
    ep = demos.episode(0)
    T = len(ep["actions"])
    assert ep["frames"].shape == (T + 1, 64, 64, 3) and ep["frames"].dtype == np.uint8
    assert ep["success"][-1] and int(ep["success_step"]) == T  # stops at the first success
    trajs = demos.to_trajectories()
    assert len(trajs[0]) == T and trajs[0].obs.get("proprio").shape == (T + 1, 4)


def test_collection_resumes_repairs_and_never_duplicates(tmp_path):
    one = collect_demos(n=1, root=tmp_path, **DEMO)
    first = one.folder / one.manifest["episodes"][0]["file"]
    mtime = first.stat().st_mtime_ns
    two = collect_demos(n=2, root=tmp_path, **DEMO)
    assert first.stat().st_mtime_ns == mtime  # kept, not redone
    assert len({e["seed"] for e in two.manifest["episodes"]}) == 2
    # A corrupt file is detected and that episode collected again, identically (deterministic seeds).
    sha = two.manifest["episodes"][1]["sha256"]
    path = two.folder / two.manifest["episodes"][1]["file"]
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="missing or corrupt"):
        load_demo_set(two.folder)
    again = collect_demos(n=2, root=tmp_path, **DEMO)
    assert [e["sha256"] for e in again.manifest["episodes"]][1] == sha
    assert load_demo_set(again.folder).content_hash == two.content_hash


def test_parallel_collection_keeps_the_episodes_a_serial_one_keeps(tmp_path):
    serial = collect_demos(n=3, root=tmp_path / "serial", workers=1, **DEMO)
    # 2 workers for 3 demos: the last round has one attempt too many, which must leave no trace
    parallel = collect_demos(n=3, root=tmp_path / "parallel", workers=2, **DEMO)
    assert [e["seed"] for e in parallel.manifest["episodes"]] == [e["seed"] for e in serial.manifest["episodes"]]
    assert parallel.manifest["attempted"] == serial.manifest["attempted"]
    for i in range(3):
        a, b = serial.episode(i), parallel.episode(i)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    files = sorted(p.name for p in parallel.folder.iterdir() if p.name != "manifest.json")
    assert files == [e["file"] for e in parallel.manifest["episodes"]]
    assert load_demo_set(parallel.folder).episode(0, keys=("actions",)).keys() == {"actions"}
    with pytest.raises(ValueError, match="workers must be a positive integer, got 0"):
        collect_demos(n=4, root=tmp_path / "serial", workers=0, **DEMO)


def test_interrupted_collection_resumes(tmp_path):
    calls = []

    def interrupt(msg):
        calls.append(msg)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        collect_demos(n=2, root=tmp_path, progress=interrupt, **DEMO)
    done = collect_demos(n=2, root=tmp_path, **DEMO)
    assert len(done) == 2 and not list(done.folder.glob("*.partial*"))


def test_other_settings_in_the_same_folder_are_refused(tmp_path, demos):
    import json

    folder = demos.folder
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["config"]["horizon"] = 999
    (tmp_path / "m.json").write_text(json.dumps(manifest))
    bad = tmp_path / folder.relative_to(folder.parents[1])
    bad.mkdir(parents=True)
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="holds demos made with"):
        collect_demos(n=1, root=tmp_path, **DEMO)


@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("features")


def test_feature_cache_reuses_rebuilds_and_detects_corruption(demos, encoder, cache_root):
    cache = extract_features(demos, encoder, tokens=True, root=cache_root)
    frames = sum(e["steps"] + 1 for e in demos.manifest["episodes"])
    assert cache.global_.shape == (frames, 1280) and cache.tokens.shape == (frames, 49, 1280)
    assert cache.global_.dtype == np.float16
    want = encoder(demos.episode(0)["frames"][:3]).global_.numpy()
    np.testing.assert_allclose(cache.global_[:3].astype(np.float32), want, rtol=2e-2, atol=2e-2)
    original = np.array(cache.global_)
    built_at = (cache.folder / "global.npy").stat().st_mtime_ns

    again = extract_features(demos, encoder, tokens=True, root=cache_root)  # reused, not recomputed
    assert again.folder == cache.folder and (again.folder / "global.npy").stat().st_mtime_ns == built_at

    g = cache.folder / "global.npy"  # a flipped byte, same size: caught by the hash, rebuilt
    data = bytearray(g.read_bytes())
    data[-1] ^= 0xFF
    g.write_bytes(bytes(data))
    rebuilt = extract_features(demos, encoder, tokens=True, root=cache_root)
    np.testing.assert_array_equal(np.asarray(rebuilt.global_), original)

    t = rebuilt.folder / "tokens.npy"  # a truncated file: caught by its size, rebuilt
    with open(t, "r+b") as f:
        f.truncate(t.stat().st_size // 2)
    rebuilt2 = extract_features(demos, encoder, tokens=True, root=cache_root)
    assert rebuilt2.tokens.shape == (frames, 49, 1280)
    np.testing.assert_array_equal(np.asarray(rebuilt2.global_), original)
    # Global-only requests reuse a token cache (it holds the global features too) ...
    assert extract_features(demos, encoder, tokens=False, root=cache_root).folder == cache.folder
    # ... while another key part (the encoder and its weights) is another entry.
    from pvr_gym import encoders

    lite0 = extract_features(demos, encoders.load("efficientnet-lite0"), tokens=False, root=cache_root)
    assert lite0.folder != cache.folder


def _space(tokens=(16, 32), pvr=32, te=16):
    return gym.spaces.Dict(
        {
            "pvr": gym.spaces.Box(-np.inf, np.inf, (pvr,), np.float32),
            "tokens": gym.spaces.Box(-np.inf, np.inf, tokens, np.float32),
            "proprio": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
            "te": gym.spaces.Box(-1, 1, (te,), np.float32),
        }
    )


@pytest.mark.parametrize(
    "head, kwargs, dim",
    [
        (GlobalExtractor, {}, 32 + 4 + 16),
        (AFAExtractor, {"embed_dim": 64, "num_heads": 4}, 64 + 20),
        (SpatialSoftmaxExtractor, {"num_keypoints": 8}, 16 + 20),
        (TokenLearnerExtractor, {"num_output_tokens": 4, "token_proj": 8}, 32 + 20),
    ],
)
def test_heads_shapes_and_gradients(head, kwargs, dim):
    space = _space()
    ext = head(space, **kwargs)
    obs = {k: torch.randn(5, *v.shape) for k, v in space.spaces.items()}
    obs["tokens"].requires_grad_(True)
    out = ext(obs)
    assert out.shape == (5, dim) == (5, ext.features_dim)
    out.sum().backward()
    # AFA's key bias adds a constant per (query, head) to the logits, which the softmax cancels: its
    # gradient is exactly zero, and the fast form (tests/test_afa.py) does not compute it at all.
    exempt = {"afa.key.bias"} if head is AFAExtractor else set()
    assert all(p.grad is not None for n, p in ext.named_parameters() if p.requires_grad and n not in exempt)


def test_token_heads_explain_missing_tokens():
    space = gym.spaces.Dict({"pvr": gym.spaces.Box(-1, 1, (8,)), "proprio": gym.spaces.Box(-1, 1, (4,))})
    with pytest.raises(ValueError, match="tokens=True"):
        AFAExtractor(space)


def test_afa_attends_to_the_planted_informative_token():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    n, c = 16, 16
    key = torch.randn(c)  # the marker that tells where the information is
    afa = AttentiveFeatureAggregation(c, embed_dim=32, num_heads=1)
    readout = torch.nn.Linear(32, 1)
    opt = torch.optim.Adam([*afa.parameters(), *readout.parameters()], lr=3e-3)

    def batch(b=64):
        tokens = torch.randn(b, n, c)
        where = torch.from_numpy(rng.integers(n, size=b))
        label = torch.from_numpy(rng.choice([-1.0, 1.0], size=b)).float()
        tokens[torch.arange(b), where] = 2 * key + label[:, None] * 1.5 * torch.eye(c)[0]
        return tokens, where, label

    for _ in range(400):
        tokens, _, label = batch()
        loss = ((readout(afa(tokens)).squeeze(-1) - label) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    tokens, where, label = batch(256)
    with torch.no_grad():
        pred = readout(afa(tokens)).squeeze(-1)
    attn = afa.last_attention[:, 0, 0]  # [B, N]
    assert (torch.sign(pred) == label).float().mean() > 0.95
    assert attn[torch.arange(256), where].mean() > 0.5


def _fake_data(n_eps=4, T=40, dim=16, tokens=False, seed=0):
    """An in-memory demo set + feature cache whose actions are a fixed linear map of the features."""
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(dim, 4)) / np.sqrt(dim)
    episodes, feats = [], []
    for _ in range(n_eps):
        f = rng.normal(size=(T + 1, dim)).astype(np.float32)
        episodes.append({"actions": np.tanh(f[:T] @ W).astype(np.float32), "proprio": np.zeros((T + 1, 4), np.float32)})
        feats.append(f)
    offsets = np.cumsum([0] + [T + 1] * n_eps)
    g = np.concatenate(feats).astype(np.float16)
    cache = types.SimpleNamespace(
        global_=g,
        tokens=np.repeat(g[:, None, :], 4, axis=1) if tokens else None,
        episode_slice=lambda i: slice(int(offsets[i]), int(offsets[i + 1])),
    )
    return _FakeDemos(episodes), cache


class _FakeDemos:
    def __init__(self, episodes):
        self._episodes = episodes

    def __len__(self):
        return len(self._episodes)

    def episodes(self, keys=None):
        return iter([{k: ep[k] for k in (keys or ep)} for ep in self._episodes])


def test_bc_learns_a_synthetic_task_to_near_zero_loss_and_leaves_no_temp_folder(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where imitation's default logger writes
    demos, cache = _fake_data()
    cfg = TrainConfig(head="global", loss="mse", n_batches=600, batch_size=64, lr=1e-3, net_arch=(64, 64))
    policy, stats = train_bc(demos, cache, cfg)
    assert stats["loss_last"] < 0.1 * stats["loss_first"] and stats["loss_last"] < 0.01
    assert not list(tmp_path.glob("imitation-*"))  # no empty `imitation-<date>` folder per fit


def test_bc_reports_train_and_validation_loss_on_held_out_episodes():
    demos, cache = _fake_data(n_eps=10)
    cfg = TrainConfig(head="global", n_batches=300, batch_size=64, lr=1e-3, net_arch=(64, 64))
    policy, stats = train_bc(demos, cache, cfg)
    assert len(stats["val_episodes"]) == 1 and len(stats["train_episodes"]) == 9
    assert not set(stats["val_episodes"]) & set(stats["train_episodes"])
    assert stats["transitions"] == 9 * 40
    # The validation loss is the MSE of the deterministic action on the held-out episode, by hand:
    (v,) = stats["val_episodes"]
    ep = list(demos.episodes())[v]
    obs = {"pvr": np.asarray(cache.global_[cache.episode_slice(v)], np.float32)[:40], "proprio": ep["proprio"][:40]}
    with torch.no_grad():
        mean = policy.get_distribution({k: torch.as_tensor(x) for k, x in obs.items()}).distribution.mean.numpy()
    by_hand = float(np.mean((mean - ep["actions"]) ** 2))
    assert stats["val_loss"] == pytest.approx(by_hand, rel=1e-4) and stats["train_loss"] > 0
    none_held = train_bc(demos, cache, dataclasses.replace(cfg, val_fraction=0.0))[1]
    assert none_held["val_loss"] is None and none_held["transitions"] == 10 * 40


def test_early_stop_keeps_the_weights_with_the_lowest_held_out_loss_and_weight_decay_changes_the_fit():
    demos, cache = _fake_data(n_eps=10)
    cfg = TrainConfig(head="global", n_batches=400, batch_size=64, lr=1e-3, net_arch=(64, 64))
    seen: list[tuple[int, float]] = []
    _, plain = train_bc(demos, cache, cfg, on_val=lambda i, mse: seen.append((i, mse)))
    stopped_policy, stopped = train_bc(demos, cache, dataclasses.replace(cfg, early_stop=True))
    seen.append((cfg.n_batches, plain["val_loss"]))  # the final weights are a candidate too
    best_batch, best_mse = min(seen, key=lambda x: x[1])
    # Same seed, same batches: the early-stopped fit is the plain one, rewound to its best checkpoint.
    assert stopped["early_stop_batch"] == best_batch
    assert stopped["val_loss"] == pytest.approx(best_mse, rel=1e-6) and stopped["val_loss"] <= plain["val_loss"]
    # A recipe whose held-out loss rises again: stopping rewinds it.
    over = dataclasses.replace(cfg, n_batches=1500, lr=3e-3)
    seen.clear()
    _, long = train_bc(demos, cache, over, on_val=lambda i, mse: seen.append((i, mse)))
    _, long_stopped = train_bc(demos, cache, dataclasses.replace(over, early_stop=True))
    assert long_stopped["val_loss"] <= long["val_loss"] and long_stopped["val_loss"] == pytest.approx(
        min([m for _, m in seen] + [long["val_loss"]]), rel=1e-6
    )
    decayed = train_bc(demos, cache, dataclasses.replace(cfg, weight_decay=1e-2))[1]
    assert decayed["train_loss"] != plain["train_loss"]
    with pytest.raises(ValueError, match="early_stop needs held-out demos"):
        TrainConfig(early_stop=True, val_fraction=0.0).validate()


def test_afa_dropout_acts_in_training_only_and_zero_is_the_plain_head():
    import gymnasium as gym

    from pvr_gym.baselines.heads import AFAExtractor

    space = gym.spaces.Dict(
        {"tokens": gym.spaces.Box(-1, 1, (9, 16), np.float32), "proprio": gym.spaces.Box(-1, 1, (4,), np.float32)}
    )
    obs = {k: torch.as_tensor(v.sample()[None]) for k, v in space.spaces.items()}
    torch.manual_seed(0)
    plain = AFAExtractor(space, embed_dim=32, num_heads=4)
    torch.manual_seed(0)
    dropped = AFAExtractor(space, embed_dim=32, num_heads=4, dropout=0.5)
    assert plain.state_dict().keys() == dropped.state_dict().keys()  # dropout adds no parameters
    plain.eval(), dropped.eval()
    assert torch.equal(plain(obs), dropped(obs))  # off at evaluation
    dropped.train()
    assert not torch.equal(plain(obs), dropped(obs))
    with pytest.raises(ValueError, match="dropout must be in"):
        AFAExtractor(space, dropout=1.0)


def test_standardization_is_stored_in_the_policy_and_applied_in_predict(tmp_path):
    from pvr_gym.baselines.heads import InputStandardizer

    demos, cache = _fake_data(n_eps=6)
    cache.global_ = (cache.global_.astype(np.float32) * 50 + 7).astype(np.float16)  # a PVR with a large scale
    cfg = TrainConfig(head="global", n_batches=50, batch_size=32, net_arch=(32,), standardize=True)
    policy, stats = train_bc(demos, cache, cfg)
    (std,) = [m for m in policy.modules() if isinstance(m, InputStandardizer)]
    train_rows = np.concatenate(
        [np.asarray(cache.global_[cache.episode_slice(i)], np.float32)[:40] for i in stats["train_episodes"]]
    )
    np.testing.assert_allclose(std.mean_pvr.numpy(), train_rows.mean(0), rtol=1e-3, atol=1e-2)
    np.testing.assert_allclose(std.std_pvr.numpy(), train_rows.std(0), rtol=1e-3)
    obs = {"pvr": train_rows[:5], "proprio": np.zeros((5, 4), np.float32)}
    z = std({k: torch.as_tensor(v) for k, v in obs.items()})["pvr"]
    assert abs(float(z.mean())) < 1.0 and float(z.std()) < 3.0  # raw observations come out standardised
    save_policy(tmp_path / "p", policy, cfg)
    loaded, cfg2, _ = load_policy(tmp_path / "p")
    assert cfg2.standardize
    np.testing.assert_allclose(
        loaded.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0], atol=1e-6
    )


def test_bc_nll_loss_and_seeding():
    demos, cache = _fake_data()
    cfg = TrainConfig(head="global", loss="nll", n_batches=20, batch_size=32, net_arch=(32,))
    p1, s1 = train_bc(demos, cache, cfg)
    p2, s2 = train_bc(demos, cache, cfg)
    assert s1["loss_last"] == s2["loss_last"]  # same seed, same result
    with pytest.raises(ValueError, match="unknown loss 'l1'"):
        train_bc(demos, cache, dataclasses.replace(cfg, loss="l1"))


def test_policy_save_load_roundtrip(tmp_path):
    demos, cache = _fake_data(tokens=True)
    cfg = TrainConfig(
        head="afa", temporal="te", n_batches=5, batch_size=32, net_arch=(32,), head_kwargs={"embed_dim": 16}
    )
    policy, _ = train_bc(demos, cache, cfg)
    save_policy(tmp_path / "p", policy, cfg, {"note": "x"})
    loaded, cfg2, meta = load_policy(tmp_path / "p")
    assert cfg2 == cfg and meta["note"] == "x"
    obs = {
        k: np.random.default_rng(0).normal(size=(3, *v.shape)).astype(np.float32)
        for k, v in policy.observation_space.spaces.items()
    }
    np.testing.assert_allclose(
        policy.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0], atol=1e-6
    )


@pytest.mark.parametrize("head, temporal", [("global", "te"), ("afa", "none"), ("global", "flare")])
def test_end_to_end_collect_extract_train_rollout(demos, encoder, cache_root, head, temporal, tmp_path):
    from pvr_gym.baselines.heads import needs_tokens

    cache = extract_features(demos, encoder, tokens=needs_tokens(head), root=cache_root)
    cfg = TrainConfig(
        head=head,
        temporal=temporal,
        n_batches=30,
        batch_size=32,
        horizon=20,
        net_arch=(64,),
        head_kwargs={"embed_dim": 32} if head == "afa" else {},
    )
    frozen = {k: v.clone() for k, v in encoder.state_dict().items()}
    trained, stats = train_bc(demos, cache, cfg)
    assert all(torch.equal(v, encoder.state_dict()[k]) for k, v in frozen.items())  # the PVR stays frozen
    save_policy(tmp_path / "policy", trained, cfg)
    policy, _, _ = load_policy(tmp_path / "policy")
    env_kwargs = {**DEMO, **cfg.env_kwargs(), "pvr": "efficientnet-lite2"}
    # The training observations are exactly what the env produces (same keys and shapes).
    env = gym.make("PVR-DrawerOpen-v0", **env_kwargs)
    assert env.observation_space.spaces.keys() == policy.observation_space.spaces.keys()
    env.close()
    records, _ = evaluate(policy, env_kwargs, seeds=[0, 1], num_envs=2)
    assert [r.episode_seed for r in records] == [0, 1] and all(isinstance(r.success, bool) for r in records)


def test_channel_tokens_end_to_end_env_features_afa_fit_and_evaluation(demos, encoder, cache_root, tmp_path):
    """``token_layout="channels"``: the env's tokens are the cells' transposed (1280 tokens of 49), BC reads
    the same cache in that layout, AFA fits and is evaluated in the env, and the layout is saved with it."""
    import dataclasses

    from pvr_gym.baselines.bc import FeatureTransitions

    cells = gym.make("PVR-DrawerOpen-TE-v0", **DEMO, tokens=True)
    channels = gym.make("PVR-DrawerOpen-TE-v0", **DEMO, tokens=True, token_layout="channels")
    a, _ = cells.reset(seed=2)
    b, _ = channels.reset(seed=2)
    assert channels.observation_space["tokens"].shape == (1280, 49) and np.array_equal(b["tokens"], a["tokens"].T)
    cells.close(), channels.close()
    vec = gym.make_vec("PVR-DrawerOpen-TE-v0", num_envs=2, **DEMO, tokens=True, token_layout="channels")
    first, _ = vec.reset(seed=2)  # sub-env 0 starts where the single env did
    stepped = vec.step(np.zeros((2, 4), np.float32))[0]
    assert first["tokens"].shape == stepped["tokens"].shape == (2, 1280, 49)
    np.testing.assert_array_equal(first["tokens"][0], b["tokens"])
    vec.close()

    cache = extract_features(demos, encoder, tokens=True, root=cache_root)
    cfg = TrainConfig(
        head="afa", temporal="te", n_batches=5, batch_size=16, horizon=20, net_arch=(16,), token_layout="channels"
    )
    cfg = dataclasses.replace(cfg, head_kwargs={"embed_dim": 16, "num_heads": 2})
    data = FeatureTransitions(demos, cache, cfg)
    cell_data = FeatureTransitions(demos, cache, dataclasses.replace(cfg, token_layout="cells"))
    idx = np.arange(4)
    np.testing.assert_array_equal(
        data.batch(idx)["obs"].get("tokens"), cell_data.batch(idx)["obs"].get("tokens").swapaxes(1, 2)
    )
    assert data.observation_space()["tokens"].shape == (1280, 49)
    policy, _ = train_bc(demos, cache, cfg)
    assert policy.features_extractor.afa.norm.normalized_shape == (49,)  # each token is one channel's 7 x 7 map
    save_policy(tmp_path / "afa", policy, cfg)
    loaded, saved_cfg, _ = load_policy(tmp_path / "afa")
    assert saved_cfg.token_layout == "channels"
    records, _ = evaluate(
        loaded, {**DEMO, **saved_cfg.env_kwargs(), "pvr": "efficientnet-lite2"}, seeds=[0], num_envs=1
    )
    assert len(records) == 1 and isinstance(records[0].success, bool)
    cells_env = {**DEMO, **saved_cfg.env_kwargs(), "pvr": "efficientnet-lite2", "token_layout": "cells"}
    with pytest.raises(ValueError, match=r"tokens: the policy takes \(1280, 49\), the env gives \(49, 1280\)"):
        evaluate(loaded, cells_env, seeds=[0], num_envs=1)  # SB3 would reshape the transposed tokens silently
    with pytest.raises(ValueError, match="spatial-softmax .* needs token_layout='cells'"):
        TrainConfig(head="spatial-softmax", token_layout="channels").validate()
    with pytest.raises(ValueError, match="unknown token layout 'rows'; valid: cells, channels"):
        gym.make("PVR-DrawerOpen-v0", token_layout="rows")


def test_training_obs_match_the_env_replaying_a_demo(demos, encoder, cache_root):
    from pvr_gym.baselines.bc import episode_observations

    cache = extract_features(demos, encoder, tokens=False, root=cache_root)
    cfg = TrainConfig(temporal="flare", horizon=125)
    ep = demos.episode(0)
    built = episode_observations(cache.global_[cache.episode_slice(0)], ep["proprio"], cfg)
    env = gym.make("PVR-DrawerOpen-FLARE-v0", render_profile="fast", image_size=64)
    obs, _ = env.reset(seed=demos.manifest["episodes"][0]["seed"])
    for t in range(4):
        np.testing.assert_allclose(obs["pvr"], built["pvr"][t], atol=0.05)
        np.testing.assert_allclose(obs["proprio"], built["proprio"][t], atol=1e-6)
        obs, *_ = env.step(ep["actions"][t])
    env.close()


def test_causal_transformer_learns_and_executes_chunks():
    demos, cache = _fake_data(n_eps=3, T=30)
    cfg = CTConfig(
        temporal="te", context=4, chunk=3, d_model=32, depth=1, heads=2, n_batches=150, batch_size=16, lr=1e-3
    )
    model, stats = train_transformer([(demos, cache), (demos, cache)], cfg)
    assert stats["loss_last"] < 0.5 * stats["loss_first"]
    agent = ChunkingAgent(model, num_envs=2)
    obs = {
        "pvr": np.zeros((2, 16), np.float32),
        "proprio": np.zeros((2, 4), np.float32),
        "te": np.zeros((2, model.obs_dim - 16 - 4), np.float32),  # the default TE's width
    }
    with pytest.raises(ValueError, match="observation has 24 values, the model was trained on"):
        agent.act({**obs, "te": np.zeros((2, 4), np.float32)})
    replans = []
    for _ in range(7):
        before = agent.cursor.copy()
        a = agent.act(obs)
        replans.append(bool((agent.cursor == 1).all() and (before >= cfg.chunk).all()))
        assert a.shape == (2, 4) and np.abs(a).max() <= 1
    assert replans == [True, False, False, True, False, False, True]  # a new chunk every 3 steps
    with pytest.raises(ValueError, match="execute_steps"):
        ChunkingAgent(model, 1, execute_steps=9)


def test_causal_transformer_builds_each_tasks_progress_with_its_own_horizon():
    """Multitask training: a 125-step task's progress input is t / 125, as its env gives it, not t / 175."""
    from pvr_gym.baselines.transformer import _Windows
    from pvr_gym.pvr_env.observation import ObservationBuilder

    short, long_ = _fake_data(n_eps=2, T=20, seed=1), _fake_data(n_eps=2, T=20, seed=2)
    cfg = CTConfig(temporal="none", progress=True, val_fraction=0.0, context=4, chunk=3)
    windows = _Windows([(*short, 125), (*long_, 175)], cfg)
    progress = [obs[:, -1] for obs, _ in windows.episodes]
    t = np.arange(20)
    for got, horizon in zip(progress, [125, 125, 175, 175], strict=True):
        np.testing.assert_allclose(got, t / horizon, rtol=1e-6)
    env_cfg = cfg.env_config(task="DrawerOpen", horizon=125)  # what the evaluation env of that task builds
    env_side = ObservationBuilder(env_cfg, 16).episode(short[1].global_[:21].astype(np.float32), np.zeros((21, 4)))
    np.testing.assert_allclose(progress[0], env_side["progress"][:20, 0], rtol=1e-6)


def test_causal_transformer_rolls_out_in_the_env_multitask(demos, encoder, cache_root):
    cache = extract_features(demos, encoder, tokens=False, root=cache_root)
    cfg = CTConfig(temporal="te", horizon=30, d_model=32, depth=1, heads=2, n_batches=20, batch_size=8)
    model, _ = train_transformer([(demos, cache), (demos, cache)], cfg)
    agent = ChunkingAgent(model, num_envs=2)
    env_kwargs = {**DEMO, **cfg.env_kwargs(), "pvr": "efficientnet-lite2"}
    records, _ = evaluate(agent, env_kwargs, seeds=[0, 1], num_envs=2)
    assert len(records) == 2 and all(r.steps <= 30 for r in records)


def test_a_reused_causal_transformer_must_match_the_scene(demos, encoder, cache_root, tmp_path):
    """The transformer's reuse path checks each task's scene as BC's does: a model saved from another
    camera, or one whose policy.json records no scene, is refused."""
    import json

    from pvr_gym.baselines.pipeline import train_and_evaluate

    cache = extract_features(demos, encoder, tokens=False, root=cache_root)
    cfg = CTConfig(temporal="te", horizon=30, d_model=16, depth=1, heads=2, n_batches=2, batch_size=4)
    out = tmp_path / "ct"
    train_and_evaluate([(demos, cache, 30)], cfg, out, encoder=encoder)
    train_and_evaluate([(demos, cache, 30)], cfg, out, encoder=encoder, reuse=True)  # same scene: reused
    policy_json = out / "policy.json"
    meta = json.loads(policy_json.read_text())
    task = demos.config["task"]
    meta["envs"][task]["camera"] = "corner3"
    policy_json.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=f"{task}: camera: trained on 'corner3'"):
        train_and_evaluate([(demos, cache, 30)], cfg, out, encoder=encoder, reuse=True)
    del meta["envs"]
    policy_json.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="records no scene"):
        train_and_evaluate([(demos, cache, 30)], cfg, out, encoder=encoder, reuse=True)


def test_train_cli_fits_one_causal_transformer_over_several_tasks(demos, demo_root, tmp_path, capsys):
    import json

    from pvr_gym.baselines.transformer import load_transformer
    from pvr_gym.cli import main

    out = tmp_path / "ct"
    argv = [
        "train",
        "--head",
        "ct",
        "--te",
        "--task",
        "DrawerOpen,ButtonPressWall",
        "--n",
        "2",
        "--size",
        "64",
        "--render-profile",
        "fast",
        "--root",
        str(demo_root),
        "--batches",
        "5",
        "--episodes",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "trained ct (te)" in printed and "2 task(s)" in printed
    assert "DrawerOpen: 1 episodes" in printed and "ButtonPressWall: 1 episodes" in printed
    model, meta = load_transformer(out)
    assert meta["tasks"] == ["DrawerOpen", "ButtonPressWall"] and model.cfg.temporal == "te"
    assert model.cfg.batch_size == 64 and meta["stats"]["batches"] == 5  # ct's own batch default
    assert set(json.loads((out / "eval.json").read_text())) == {"DrawerOpen", "ButtonPressWall"}
    assert (
        main([*argv[:3], "--temporal", "flare", *argv[4:]]) == 2
    )  # --temporal flare: the transformer takes none or te


def test_train_cli_fits_bc_saves_it_with_curves_and_evaluates_in_the_demos_scene(demos, demo_root, tmp_path, capsys):
    import json

    from pvr_gym.baselines import load_policy
    from pvr_gym.cli import main

    out = tmp_path / "bc"
    argv = ["train", "--head", "global", "--te", "--task", "DrawerOpen", "--n", "2", "--size", "64"]
    argv += [
        "--render-profile",
        "fast",
        "--root",
        str(demo_root),
        "--batches",
        "5",
        "--batch-size",
        "32",
        "--episodes",
        "1",
    ]
    assert main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "trained global (te)" in printed and "5 batches" in printed
    _, cfg, _ = load_policy(out)
    assert cfg.temporal == "te" and cfg.n_batches == 5
    env = json.loads((out / "policy.json").read_text())["env"]
    assert (env["camera"], env["image_size"], env["render_profile"]) == ("corner4", 64, "fast")  # the demos' scene
    assert (out / "progress.csv").is_file() and (out / "eval.json").is_file()

    # Its policy.json is a config file: the same fit with another seed, every other field kept.
    again = tmp_path / "bc-seed1"
    rerun = ["train", "--task", "DrawerOpen", "--n", "2", "--size", "64", "--render-profile", "fast"]
    rerun += ["--root", str(demo_root), "--episodes", "0", "--config", str(out / "policy.json"), "--seed", "1"]
    assert main([*rerun, "--out", str(again)]) == 0
    _, cfg1, _ = load_policy(again)
    assert cfg1 == dataclasses.replace(cfg, seed=1)


def test_attention_strip_of_an_afa_policy_clean_and_perturbed(demos, encoder, cache_root, tmp_path, capsys):
    from pvr_gym.analysis.attention import attention_maps
    from pvr_gym.cli import main

    cache = extract_features(demos, encoder, tokens=True, root=cache_root)
    cfg = TrainConfig(
        head="afa",
        temporal="te",
        n_batches=3,
        batch_size=16,
        horizon=12,
        net_arch=(16,),
        head_kwargs={"embed_dim": 16, "num_heads": 2},
    )
    policy, _ = train_bc(demos, cache, cfg)
    env_cfg = cfg.env_config(**DEMO, pvr="efficientnet-lite2")
    save_policy(tmp_path / "afa", policy, cfg, {"env": env_cfg.to_dict()})
    clean, perturbed = attention_maps(tmp_path / "afa", "DrawerOpen", 3, "texture", n_frames=3)
    assert (clean.condition, perturbed.condition) == ("clean", "texture")
    assert clean.steps == [0, 6, 11] or clean.success
    assert clean.attention[0].shape == (2, 7, 7)  # 2 heads over the 7 x 7 token grid (frames resized to 224)
    np.testing.assert_allclose(clean.attention[0].sum((1, 2)), 1.0, atol=1e-5)
    assert clean.frames[0].shape == (64, 64, 3) and not np.array_equal(clean.frames[0], perturbed.frames[0])
    out = tmp_path / "strip.png"
    assert (
        main(
            [
                "attention",
                "--policy",
                str(tmp_path / "afa"),
                "--task",
                "DrawerOpen",
                "--episode-seed",
                "3",
                "--perturbation",
                "texture",
                "--frames",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert out.stat().st_size > 5_000 and "texture: steps" in capsys.readouterr().out
    global_cfg = dataclasses.replace(cfg, head="global", head_kwargs={})
    save_policy(tmp_path / "global", train_bc(demos, cache, global_cfg)[0], global_cfg)
    assert main(["attention", "--policy", str(tmp_path / "global"), "--task", "DrawerOpen"]) == 2


def test_attention_overlay_keeps_the_scene_visible_where_the_policy_does_not_look():
    from pvr_gym.analysis.attention import attention_overlay

    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    luma = frame.astype(float) @ [0.299, 0.587, 0.114]
    # A head that spreads its attention evenly (ratio 1 everywhere) tints nothing: the frame in grey.
    even = attention_overlay(frame, np.ones((8, 8))).astype(int)
    assert (even[..., 0] == even[..., 1]).all() and (even[..., 1] == even[..., 2]).all()
    assert np.corrcoef(luma.ravel(), even[..., 0].ravel())[0, 1] > 0.99
    # One that settles on a pixel (all its weight there: 64 x uniform) tints that pixel only, not opaquely.
    ratio = np.zeros((8, 8))
    ratio[2, 3] = 64.0
    out = attention_overlay(frame, ratio).astype(int)
    rest = np.ones((8, 8), bool)
    rest[2, 3] = False
    assert (out[rest] == even[rest]).all()
    r, g, b = out[2, 3]
    assert r > g + 50 and r > b + 50 and min(g, b) > 30  # an opaque tint would be (230, 20, 20)


def test_token_batches_from_memory_equal_the_memory_mapped_ones(demos, encoder, cache_root, monkeypatch):
    from pvr_gym.baselines import bc

    cache = extract_features(demos, encoder, tokens=True, root=cache_root)
    cfg = TrainConfig(head="afa", temporal="te", batch_size=8)
    in_ram = bc.FeatureTransitions(demos, cache, cfg)
    monkeypatch.setattr(bc, "TOKENS_IN_RAM_BYTES", 0)
    mapped = bc.FeatureTransitions(demos, cache, cfg)
    assert in_ram._tokens_ram is not None and mapped._tokens_ram is None
    idx = np.random.default_rng(0).permutation(len(in_ram))[:8]
    a, b = in_ram.batch(idx), mapped.batch(idx)
    assert a["obs"].get("tokens").dtype == np.float32
    np.testing.assert_array_equal(a["obs"].get("tokens"), b["obs"].get("tokens"))
    np.testing.assert_array_equal(a["acts"], b["acts"])


class _Payload:
    """Unpickling this runs code: it writes a marker file (what an attacker's policy.pt would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_policy_files_never_run_code(tmp_path):
    """A results folder someone sent: a policy.pt that is a full pickle (SB3's old format, or a payload)
    is refused, nothing in it runs, and the error names the way out; our own files load as tensors only."""
    demos, cache = _fake_data()
    cfg = TrainConfig(head="global", n_batches=5, batch_size=32, net_arch=(32,))
    policy, _ = train_bc(demos, cache, cfg)
    folder = save_policy(tmp_path / "p", policy, cfg)
    saved = torch.load(folder / "policy.pt", weights_only=True)  # ours: tensors only
    assert saved["format"].startswith("pvr-gym-policy/")
    marker = tmp_path / "pwned"
    torch.save({"state_dict": policy.state_dict(), "data": {"x": _Payload(marker)}}, folder / "policy.pt")
    with pytest.raises(UnsafePolicyError, match="can run any code.*Retrain"):
        load_policy(folder)
    assert not marker.exists()
    # The old SB3 format (policy.save) is refused the same way, and loads only when the caller says so.
    policy.save(str(folder / "policy.pt"))
    with pytest.raises(UnsafePolicyError):
        load_policy(folder)
    old, _, _ = load_policy(folder, allow_unsafe_pickle=True)
    obs = {k: np.zeros((2, *v.shape), np.float32) for k, v in policy.observation_space.spaces.items()}
    np.testing.assert_array_equal(old.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0])


def test_scene_mismatch_names_each_field():
    from pvr_gym.baselines.bc import scene_mismatch
    from pvr_gym.pvr_env.config import PVREnvConfig

    trained = PVREnvConfig(render_profile="fast", camera="corner4", image_size=224)
    meta = {"env": trained.to_dict()}
    assert scene_mismatch(meta, trained) == []
    problems = scene_mismatch(meta, trained.replace(render_profile="benchmark", image_size=128))
    assert problems == [
        "render_profile: trained on 'fast', evaluated on 'benchmark'",
        "image_size: trained on 224, evaluated on 128",
    ]
    # The PVR is part of the scene; a policy that recorded none is a problem unless allowed.
    assert scene_mismatch(meta, trained.replace(pvr="efficientnet-lite0")) == [
        "pvr: trained on 'efficientnet-lite2', evaluated on 'efficientnet-lite0'"
    ]
    assert scene_mismatch({}, trained) == ["the policy records no scene (its policy.json has no 'env')"]
    assert scene_mismatch({}, trained, allow_unrecorded=True) == []


def test_evaluate_warns_when_given_the_policys_metadata_and_another_scene(monkeypatch):
    """evaluate() with the policy's policy.json warns before any episode runs; the episodes are not run
    here (the encoder is stubbed to fail at once)."""
    import importlib

    ev = importlib.import_module("pvr_gym.baselines.evaluate")
    from pvr_gym.pvr_env.config import PVREnvConfig

    trained = PVREnvConfig(render_profile="fast", camera="corner4", image_size=224)

    class Stop(Exception):
        pass

    def stop(*a, **k):
        raise Stop

    monkeypatch.setattr("pvr_gym.pvr_env.encoder_cache.encoder_for", stop)
    with pytest.warns(UserWarning, match="another scene than the policy's: camera: trained on 'corner4'"):
        with pytest.raises(Stop):
            ev.evaluate(object(), trained.replace(camera="corner3"), [0], meta={"env": trained.to_dict()})
    with pytest.warns(UserWarning, match="records no scene"):
        with pytest.raises(Stop):
            ev.evaluate(object(), trained, [0], meta={})
