"""Demo sets exported as Minari datasets: what Minari loads is what the env gives, and imitation trains on it."""

import numpy as np
import pytest

from pvr_gym.data import collect_demos

minari = pytest.importorskip("minari", reason="pip install 'pvr-gym[minari]'")
pytest.importorskip("imitation", reason="install with scripts/setup.sh")


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Two of the quick suite's demos: its task, camera, image size and render profile (it keeps 25)."""
    from pvr_gym.bench import get_suite

    quick = get_suite("quick")
    return collect_demos(
        quick.tasks[0],
        n=2,
        camera=quick.camera,
        image_size=quick.image_size,
        render_profile=quick.render_profile,
        root=tmp_path_factory.mktemp("demos"),
    )


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def test_feature_dataset_is_what_the_recovered_env_observes_and_rewards(demos, datasets):
    from pvr_gym.data.minari_export import export_minari

    export_minari(demos, "pvr-gym/quick-TE-test-v0", pvr="efficientnet-lite2", temporal="te")
    ds = minari.load_dataset("pvr-gym/quick-TE-test-v0")
    assert ds.total_episodes == 2 and ds.spec.env_spec.id == f"PVR-{demos.config['task']}-TE-v0"
    env = ds.recover_environment()
    assert ds.observation_space == env.observation_space
    assert sorted(ds.observation_space.spaces) == ["proprio", "pvr", "te"]
    seeds = [m["seed"] for m in ds.storage.get_episode_metadata(ds.episode_indices)]
    for i, ep in enumerate(ds.iterate_episodes()):
        stored = demos.episode(i, ("actions", "seed"))
        assert ep.id == i and seeds[i] == int(stored["seed"])
        np.testing.assert_array_equal(ep.actions, stored["actions"])
        # The env, independently: reset at the episode's seed, step its actions, compare what it returns.
        obs, _ = env.reset(seed=seeds[i])
        rows = [obs]
        rewards, terminated, truncated = [], [], []
        for a in ep.actions:
            obs, r, term, trunc, _ = env.step(a)
            rows.append(obs)
            rewards.append(r)
            terminated.append(term)
            truncated.append(trunc)
        for key in ("proprio", "te"):
            np.testing.assert_array_equal(ep.observations[key], np.stack([o[key] for o in rows]), err_msg=key)
        live = np.stack([o["pvr"] for o in rows])
        # The dataset's features come from the fp16 feature cache, the env's are encoded live in fp32.
        np.testing.assert_allclose(ep.observations["pvr"], live, rtol=2e-3, atol=2e-3)
        np.testing.assert_array_equal(ep.rewards, np.array(rewards))
        assert not any(terminated) and not ep.terminations.any()
        # Demos stop at the first success, before the horizon: the last step is a truncation.
        assert ep.truncations[-1] and not ep.truncations[:-1].any()
        assert ep.infos["success"][-1] and not ep.infos["success"][0]
    env.close()


def test_pixel_dataset_from_the_cli_trains_imitation_bc(demos, datasets, capsys):
    import gymnasium as gym
    from imitation.algorithms import bc
    from imitation.data.types import DictObs, Trajectory

    from pvr_gym.cli import main

    root = str(demos.folder.parents[2])
    c = demos.config
    args = ["demos", "export", "--task", c["task"], "--n", "2", "--size", str(c["image_size"])]
    args += ["--camera", c["camera"], "--render-profile", c["render_profile"]]
    assert main([*args, "--root", root, "--dataset-id", "pvr-gym/quick-pixels-test-v0"]) in (0, None)
    assert "2 episodes" in capsys.readouterr().out
    ds = minari.load_dataset("pvr-gym/quick-pixels-test-v0")
    ep = next(ds.iterate_episodes())
    frames = demos.episode(0, ("frames",))["frames"]
    np.testing.assert_array_equal(ep.observations["image"], frames)  # lossless: no JPEG
    assert ds.spec.env_spec.entry_point == "pvr_gym.envs.pixel_env:MetaWorldPixelEnv"
    env = ds.recover_environment(render_mode=None)
    assert env.observation_space == ds.observation_space
    env.close()

    # imitation's BC on the dataset as users load it (proprio only: a policy on frames needs an encoder).
    trajs = [
        Trajectory(obs=DictObs({"proprio": e.observations["proprio"]}), acts=e.actions, infos=None, terminal=True)
        for e in ds.iterate_episodes()
    ]
    space = gym.spaces.Dict({"proprio": ds.observation_space["proprio"]})
    trainer = bc.BC(
        observation_space=space,
        action_space=ds.action_space,
        demonstrations=trajs,
        rng=np.random.default_rng(0),
        batch_size=16,
    )
    before = trainer.policy.predict({"proprio": trajs[0].obs.get("proprio")[:1]}, deterministic=True)[0]
    trainer.train(n_batches=20)
    after = trainer.policy.predict({"proprio": trajs[0].obs.get("proprio")[:1]}, deterministic=True)[0]
    assert after.shape == (1, 4) and not np.array_equal(before, after)

    assert main([*args, "--root", root, "--temporal", "te"]) != 0
    assert "--temporal te needs --pvr" in capsys.readouterr().err


def test_demos_from_other_physics_are_refused(demos, datasets, monkeypatch):
    from pvr_gym.data.minari_export import export_minari
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    replay = MetaWorldPixelEnv.replay
    # As if this install's physics differed from the one that recorded the demos (a wrong start here).
    monkeypatch.setattr(MetaWorldPixelEnv, "replay", lambda self, seed, actions: replay(self, seed + 1, actions))
    with pytest.raises(ValueError, match=r"episode 0 \(seed \d+\) of .* does not replay"):
        export_minari(demos, "pvr-gym/quick-refused-v0")


def test_a_dataset_whose_env_is_not_pvr_gyms_is_never_opened(demos, datasets, tmp_path, capsys):
    """A dataset someone sends names its env by an entry point that minari.load_dataset would run;
    load_minari (and pvr-gym demos load) reads the metadata first and refuses it, running nothing."""
    import json

    from pvr_gym.cli import main
    from pvr_gym.data.minari_export import UntrustedDatasetError, export_minari, load_minari

    export_minari(demos, "pvr-gym/quick-trust-test-v0", pvr="efficientnet-lite2", temporal="te")
    ds = load_minari("pvr-gym/quick-trust-test-v0")  # its own export opens
    assert ds.total_episodes == 2
    assert main(["demos", "load", "pvr-gym/quick-trust-test-v0"]) in (0, None)
    assert "2 episodes" in capsys.readouterr().out
    meta_file = datasets / "pvr-gym" / "quick-trust-test-v0" / "data" / "metadata.json"
    meta = json.loads(meta_file.read_text())
    marker = tmp_path / "ran"
    spec = json.loads(meta["env_spec"])
    for tamper, reason in [
        (dict(entry_point="os:system", kwargs={"command": f"touch {marker}"}), "has entry point 'os:system'"),
        (dict(id="Evil-v0", entry_point="os:system"), "is not an env pvr-gym registers"),
        (dict(additional_wrappers=[{"name": "W", "entry_point": "os:system", "kwargs": {}}]), "adds wrappers"),
    ]:
        meta_file.write_text(
            json.dumps({**meta, "observation_space": None, "env_spec": json.dumps({**spec, **tamper})})
        )
        with pytest.raises(UntrustedDatasetError, match=reason):
            load_minari("pvr-gym/quick-trust-test-v0")
        assert main(["demos", "load", "pvr-gym/quick-trust-test-v0"]) == 2
        assert "not opened" in capsys.readouterr().err
    assert not marker.exists()
