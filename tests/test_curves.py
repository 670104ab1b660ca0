"""Training curves: the fit writes per-batch and held-out losses (CSV + TensorBoard) without changing
the policy it trains, and ``pvr-gym report`` draws them."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from pvr_gym.baselines import TrainConfig, load_policy, train_bc
from pvr_gym.baselines.curves import CURVES_CSV, read_curves, write_curves
from pvr_gym.baselines.fit import fit_bc, fit_transformer
from pvr_gym.baselines.transformer import CTConfig, load_transformer, train_transformer
from pvr_gym.data import collect_demos, extract_features

DEMO = dict(task="DrawerOpen", render_profile="fast", image_size=64)


@pytest.fixture(scope="module")
def data(tmp_path_factory, encoder):
    demos = collect_demos(n=5, root=tmp_path_factory.mktemp("demos"), **DEMO)  # 5: one episode is held out
    return demos, extract_features(demos, encoder, tokens=False, root=tmp_path_factory.mktemp("features"))


def test_curves_round_trip_and_replace_an_older_curve(tmp_path):
    write_curves(tmp_path, [0.9, 0.5, 0.4], [(1, 1.0)])
    write_curves(tmp_path, [0.5, 0.4, 0.3, 0.2], [(1, 0.6), (4, 0.45)])
    c = read_curves(tmp_path)
    assert c == {"batch": [1, 2, 3, 4], "train": [0.5, 0.4, 0.3, 0.2], "val": [(1, 0.6), (4, 0.45)]}
    assert len(list(tmp_path.glob("events.out.tfevents.*"))) == 1
    assert read_curves(tmp_path / "nothing") is None


def test_fit_bc_writes_curves_and_trains_the_same_policy_as_train_bc(data, tmp_path):
    demos, cache = data
    cfg = TrainConfig(temporal="te", n_batches=120, batch_size=32, horizon=12, net_arch=(32,))
    env = cfg.env_config(**DEMO, pvr="efficientnet-lite2")
    policy, stats = fit_bc(demos, cache, cfg, tmp_path / "p", env)
    plain, plain_stats = train_bc(demos, cache, cfg)  # no held-out evaluations during training
    for (k, a), b in zip(policy.state_dict().items(), plain.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    assert stats["val_loss"] == plain_stats["val_loss"] and stats["val_episodes"]

    curves = read_curves(tmp_path / "p")
    assert curves["batch"] == list(range(1, 121)) and len(curves["train"]) == 120
    assert [b for b, _ in curves["val"]] == [1, 100]  # batch 1, then every VAL_EVERY
    assert curves["val"][0][1] > curves["val"][1][1]  # the held-out loss falls as it learns
    assert np.isclose(np.mean(curves["train"][-20:]), stats["loss_last"])
    with (tmp_path / "p" / CURVES_CSV).open() as f:
        assert {"train/batch", "train/loss", "val/loss"} <= set(next(csv.reader(f)))
    assert list((tmp_path / "p").glob("events.out.tfevents.*"))
    loaded, _, meta = load_policy(tmp_path / "p")
    assert meta["env"]["task"] == "DrawerOpen" and meta["stats"]["batches"] == 120


def test_fit_transformer_writes_curves_and_trains_the_same_model(data, tmp_path):
    demos, cache = data
    cfg = CTConfig(n_batches=101, batch_size=8, context=4, chunk=2, d_model=32, depth=1, heads=2)
    model, _ = fit_transformer([(demos, cache, 12)], cfg, tmp_path / "ct", {"tasks": ["DrawerOpen"]})
    plain, _ = train_transformer([(demos, cache, 12)], cfg)
    for a, b in zip(model.state_dict().values(), plain.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert [b for b, _ in read_curves(tmp_path / "ct")["val"]] == [1, 100]
    assert load_transformer(tmp_path / "ct")[1]["tasks"] == ["DrawerOpen"]


def test_loss_curves_are_drawn_for_a_results_folders_policies(tmp_path):
    from pvr_gym.bench.loss_curves import plot_loss_curves, policy_curves

    assert plot_loss_curves(tmp_path) is None  # no policies with curves: nothing drawn
    rng = np.random.default_rng(0)
    for task in ("BinPicking", "PegInsertSide"):
        for method in ("global", "global+te"):
            train = list(np.exp(-np.arange(300) / 80) + 0.01 * rng.random(300))
            write_curves(tmp_path / "policies" / task / method / "seed0", train, [(1, 1.2), (100, 0.5), (200, 0.4)])
    assert set(policy_curves(tmp_path)) == {
        (t, m, "seed0") for t in ("BinPicking", "PegInsertSide") for m in ("global", "global+te")
    }
    path = plot_loss_curves(tmp_path)
    assert path.name == "loss_curves.png" and path.stat().st_size > 10_000
