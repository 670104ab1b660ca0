"""Attention mass and entropy: hand-built cases, MuJoCo's segmentation as the mask, and the measurements
of a trained policy and of a whole results folder against its records."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import pvr_gym  # noqa: F401  (sets up headless GL before MuJoCo)
from pvr_gym.analysis.attention_metrics import (
    attention_mass,
    attention_vs_success,
    relative_entropy,
    task_relevant_geoms,
    token_coverage,
)
from pvr_gym.encoders.base import Preprocessing


def test_hand_built_heads_give_the_mass_and_entropy_by_definition():
    mask = np.zeros((4, 4), bool)
    mask[:2, :2] = True  # the top-left cell of a 2 x 2 grid, exactly
    mask[2, 2] = True  # a quarter of the bottom-right cell
    cover = token_coverage(mask, 2)
    np.testing.assert_allclose(cover, [1.0, 0.0, 0.0, 0.25])
    inside = np.array([1.0, 0.0, 0.0, 0.0])  # a head only on the cell inside the mask
    outside = np.array([0.0, 0.5, 0.5, 0.0])
    uniform = np.full(4, 0.25)
    np.testing.assert_allclose(attention_mass(np.stack([inside, outside, uniform]), cover), [1.0, 0.0, 1.25 / 4])
    np.testing.assert_allclose(relative_entropy(np.stack([inside, outside, uniform])), [0.0, 0.5, 1.0])


def test_the_mask_follows_the_encoders_resize_and_crop():
    # 256 x 256 frame, crop_pct 0.875: resized to 256, centre 224 cropped, a 16-pixel border dropped.
    mask = np.zeros((256, 256), bool)
    mask[16:240, 16:240] = True
    crop = Preprocessing(input_size=224, crop_pct=0.875)
    np.testing.assert_allclose(token_coverage(mask, 7, crop), 1.0)
    assert token_coverage(mask, 7).min() < 0.6  # without the crop the border cells are partly outside
    small = np.zeros((64, 64), bool)
    small[:, :32] = True  # left half of a 64 px frame, resized to 224 (crop_pct 1): left half of the grid
    cover = token_coverage(small, 2, Preprocessing()).reshape(2, 2)
    np.testing.assert_allclose(cover, [[1, 0], [1, 0]], atol=1e-6)


def test_the_mask_is_the_arm_and_the_task_objects_never_the_scene():
    import mujoco

    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    env = MetaWorldPixelEnv(task="BinPicking", image_size=64, render_profile="fast")
    try:
        env.reset(seed=0)
        model = env.unwrapped_metaworld.model
        groups = task_relevant_geoms(model)

        def bodies(ids):
            return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) for g in ids}

        assert {"hand", "rightpad", "leftpad", "right_l0"} <= bodies(groups["arm"])
        assert {"objA", "binA", "binB"} <= bodies(groups["objects"])
        scene = {"tablelink", "RetainingWall", "world", "pedestal", "controller_box", "torso"}
        assert not (bodies(groups["arm"]) | bodies(groups["objects"])) & scene
    finally:
        env.close()


@pytest.mark.parametrize("task", ["BinPicking", "DrawerOpen"])
def test_the_mask_lies_on_the_frame_where_the_objects_are(task):
    """Independent of the mask code: a texture perturbation repaints the table, not the robot or the task's
    objects, so the pixels it changes fall outside the mask (and inside it when the mask is flipped)."""
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    frames = {}
    for perturbation in (None, "texture"):
        env = MetaWorldPixelEnv(task=task, image_size=64, render_profile="fast", perturbation=perturbation)
        try:
            env.reset(seed=3)
            frames[perturbation] = env.render()
            if perturbation is None:
                seg = env.renderer.segmentation(env.unwrapped_metaworld.data)
                groups = task_relevant_geoms(env.unwrapped_metaworld.model)
                mask = np.isin(seg, np.concatenate([groups["arm"], groups["objects"]]))
        finally:
            env.close()
    changed = np.abs(frames[None].astype(int) - frames["texture"].astype(int)).sum(-1) > 30
    assert changed.mean() > 0.2 and 0.1 < mask.mean() < 0.5
    assert (changed & mask).sum() / changed.sum() < 0.05
    assert (changed & mask[::-1, ::-1]).sum() / changed.sum() > 0.2


def test_a_results_folder_is_measured_against_its_own_records(tmp_path, monkeypatch, capsys):
    """Every AFA policy of a (tiny) suite run in every condition, resumable; the rollouts' successes are the
    records' (single env against the vector env's evaluation); the CLI prints the correlation table."""
    from pvr_gym.bench import get_suite, run_suite, suites
    from pvr_gym.bench.suites import Method
    from pvr_gym.cli import main

    monkeypatch.setenv("PVR_GYM_HOME", str(tmp_path / "home"))
    suite = dataclasses.replace(
        get_suite("smoke"),
        methods=(Method("global", "te"), Method("afa", "te", options=(("embed_dim", 16), ("num_heads", 2)))),
        episodes=1,
        n_batches=5,
    )
    monkeypatch.setitem(suites.SUITES, "smoke", suite)
    out = tmp_path / "run"
    run_suite(suite, out)
    assert main(["attention", "--results", str(out), "--metrics", "--episodes", "1"]) == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "attention.json").read_text())
    assert [(e["method"], e["condition"]) for e in data["entries"]] == [("afa+te", "clean"), ("afa+te", "texture")]
    assert all(e["matches_records"] for e in data["entries"]) and "equal the folder's records in 2/2" in printed
    for e in data["entries"]:
        assert len(e["mass"]) == len(e["entropy"]) == 2 and 0 < e["uniform_mass"] < 1
        assert all(0 <= m <= 1 for m in e["mass"]) and all(0 < h <= 1 for h in e["entropy"])
        assert e["steps"] >= 1 and e["episodes"] == suite.episode_seeds(0)[:1]
        assert [(p["episode_seed"], p["success"]) for p in e["per_episode"]] == list(
            zip(e["episodes"], e["successes"], strict=True)
        )
    stamp = (out / "attention.json").stat().st_mtime_ns
    assert main(["attention", "--results", str(out), "--metrics", "--episodes", "1"]) == 0  # nothing left to do
    assert (out / "attention.json").stat().st_mtime_ns == stamp
    assert "| mass | perturbed success | policy | 1 |" in capsys.readouterr().out


def test_attention_against_success_ranks_units_by_hand(tmp_path):
    """Six policies whose perturbed mass rises with their perturbed success: rho = +1 per policy, -1 against
    the drop when clean success is equal; entropy falling with success gives -1; n and interval reported."""
    entries, records = [], []
    for seed in range(6):
        for condition, mass in (("clean", 0.5), ("texture-3", 0.2 + 0.05 * seed)):
            entries.append(
                {
                    "task": "T",
                    "method": "afa+te",
                    "seed": seed,
                    "condition": condition,
                    "mass": [mass, mass],
                    "uniform_mass": 0.2,
                    "entropy": [1 - mass / 2] * 2,
                    "per_episode": [
                        {"episode_seed": 0, "success": seed >= 3, "mass": mass, "uniform_mass": 0.2, "entropy": 0.9}
                    ],
                }
            )
        for episode in range(6):
            records.append(dict(task="T", method="afa+te", seed=seed, condition="clean", episode_seed=episode))
            records[-1]["success"] = episode < 5
            records.append(dict(task="T", method="afa+te", seed=seed, condition="texture-3", episode_seed=episode))
            records[-1]["success"] = episode < seed
    (tmp_path / "attention.json").write_text(json.dumps({"suite": "x", "entries": entries}))
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    rows = {(r["measure"], r["outcome"], r["unit"]): r for r in attention_vs_success(tmp_path)}
    mass = rows[("mass", "perturbed success", "policy")]
    assert mass["n"] == 6 and mass["rho"] == pytest.approx(1.0) and mass["interval"][1] == pytest.approx(1.0)
    assert rows[("mass", "drop (clean - perturbed)", "policy")]["rho"] == pytest.approx(-1.0)
    assert rows[("entropy", "perturbed success", "policy")]["rho"] == pytest.approx(-1.0)
    assert rows[("mass / uniform", "perturbed success", "policy x condition")]["n"] == 6
    episode = rows[("mass", "perturbed success", "episode")]  # six texture episodes, the last three successes
    assert episode["n"] == 6 and episode["rho"] == pytest.approx(
        np.corrcoef([0, 1, 2, 3, 4, 5], [1, 1, 1, 4, 4, 4])[0, 1]
    )
    assert rows[("entropy", "perturbed success", "episode")]["rho"] is None  # a constant measure has no rank order
