"""The temporal-entanglement probe separates entangled from disentangled features, and TE fixes the former."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvr_gym.analysis.probe import format_table, pca_2d, plot_pca, probe_scores


def _episodes(kind: str, n: int = 8, seed: int = 0):
    """Bin-Picking-like episodes: the arm goes down then up. ``entangled`` features see only the height
    (descent and ascent look alike); ``monotonic`` ones also see the phase. The action is the direction."""
    rng = np.random.default_rng(seed)
    feats, acts = [], []
    for _ in range(n):
        T = int(rng.integers(40, 60))
        ph = np.arange(T + 1) / T
        height = np.abs(ph - 0.5)
        cols = [height, height**2] if kind == "entangled" else [height, ph]
        mix = np.random.default_rng(99).normal(size=(2, 8))  # the same 8-dim "PVR" for every episode
        f = (np.stack(cols, 1) @ mix + rng.normal(0, 0.005, (T + 1, 8))) * 30 + 5  # any scale
        feats.append(f.astype(np.float32))
        acts.append(np.where(ph[:T] < 0.5, -1.0, 1.0)[:, None].repeat(4, 1).astype(np.float32))
    return feats, acts


def test_entangled_features_score_worse_on_every_probe_and_te_repairs_the_action_estimate():
    ent = probe_scores(*_episodes("entangled"), held_out=2)
    mono = probe_scores(*_episodes("monotonic"), held_out=2)
    assert mono["nn_phase_error"] < 0.03 < 0.15 < ent["nn_phase_error"]
    assert mono["phase_r2"] > 0.95 and ent["phase_r2"] < 0.2
    assert ent["knn_action_mse"] > 0.5  # half the frames borrow the other stage's direction
    assert ent["knn_action_mse_te"] < 0.25 * ent["knn_action_mse"]  # the step tells the stages apart
    assert mono["knn_action_mse"] < 0.2
    assert ent["held_out_episodes"] == 2 and ent["train_episodes"] == 6


def test_probe_rejects_bad_splits():
    feats, acts = _episodes("monotonic", n=3)
    with pytest.raises(ValueError, match=r"held_out must be in 1..2, got 3"):
        probe_scores(feats, acts, held_out=3)
    with pytest.raises(ValueError, match="need >= 2 episodes"):
        probe_scores(feats[:1], acts[:1])


def test_pca_picture_and_table(tmp_path):
    feats, _ = _episodes("entangled", n=4)
    proj, var = pca_2d(feats)
    assert proj[0].shape == (len(feats[0]), 2) and 0 < var[1] <= var[0] <= 1
    path = plot_pca({"entangled": feats, "monotonic": _episodes("monotonic", n=4)[0]}, tmp_path / "pca.png", "Toy")
    assert path.stat().st_size > 10_000
    table = format_table({"toy": probe_scores(*_episodes("monotonic"), held_out=2)})
    assert table.startswith("| PVR | NN phase error") and "| toy |" in table


def test_probe_command_on_real_demos_and_random_weights(tmp_path, capsys):
    from pvr_gym.cli import main

    out = tmp_path / "probe"
    args = [
        "probe",
        "--task",
        "DrawerOpen",
        "--pvr",
        "efficientnet-lite2,random-efficientnet-lite2",
        "--demos",
        "3",
        "--held-out",
        "1",
        "--out",
        str(out),
        "--image-size",
        "64",
    ]
    assert main(args) == 0
    result = json.loads((out / "probe.json").read_text())
    assert set(result["scores"]) == {"efficientnet-lite2", "random-efficientnet-lite2"}
    assert (out / "pca.png").stat().st_size > 10_000
    assert "| random-efficientnet-lite2 |" in capsys.readouterr().out
    assert main(["probe", "--pvr", "no-such-pvr", "--out", str(out)]) == 2


def test_probe_beside_success_joins_by_pvr_with_hand_checked_numbers(tmp_path):
    from pvr_gym.analysis import probe_success

    from conftest import smoke_submission

    def scores(nn):
        return {"nn_phase_error": nn, "phase_r2": 1 - nn, "knn_action_mse": nn / 2, "knn_action_mse_te": nn / 4}

    probe_result = {
        "task": "DrawerOpen",
        "scores": {"a": scores(0.30), "b": scores(0.20), "c": scores(0.10), "unsubmitted": scores(0.5)},
    }
    # Smoke suite: 2 episodes per run. a: nothing succeeds; b: global+te only; c: everything.
    docs = [
        smoke_submission(lambda m, c, e: False, pvr="a"),
        smoke_submission(lambda m, c, e: m == "global+te", pvr="b"),
        smoke_submission(lambda m, c, e: True, pvr="c"),
    ]
    rows = {r["pvr"]: r for r in probe_success.join(probe_result, docs, reps=200)}
    assert sorted(rows) == ["a", "b", "c"]  # a probed PVR without a document is left out
    assert rows["a"]["success"] == (0.0, 0.0, 0.0) and rows["c"]["success_te"] == (1.0, 1.0, 1.0)
    assert rows["b"]["success"][0] == 0.0 and rows["b"]["success_te"][0] == 1.0
    assert rows["b"]["te_gain"] == (1.0, 1.0, 1.0) and rows["c"]["te_gain"] == (0.0, 0.0, 0.0)
    table = probe_success.format_table(list(rows.values()), "DrawerOpen")
    # Success 0, 0, 1 against NN error 0.3, 0.2, 0.1: ranks (1.5, 1.5, 3) vs (3, 2, 1) -> rho = -1.5 / sqrt(1.5 * 2) = -0.87.
    assert "| NN phase error (entanglement) | -0.87 |" in table and "over 3 PVRs" in table
    assert probe_success.plot(list(rows.values()), tmp_path / "p.png", "DrawerOpen").stat().st_size > 10_000

    other = smoke_submission(lambda m, c, e: True, pvr="d")
    other["suite"] = {**other["suite"], "version": 99, "hash": "f" * 64}
    with pytest.raises(ValueError, match="one suite version.*v99"):
        probe_success.join(probe_result, [*docs, other])
    no_te = smoke_submission(lambda m, c, e: True, pvr="a")
    no_te["records"] = [r for r in no_te["records"] if r["method"] != "global+te"]
    with pytest.raises(ValueError, match="no clean global and global\\+te"):
        probe_success.join(probe_result, [no_te])
