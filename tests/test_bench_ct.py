"""The causal transformer's suite methods (ct, ct+te): one multitask model per seed. Apart from
test_bench.py, whose module fixture (the smoke run) keeps its tests on one worker, so that the two
xdist workers share the benchmark's slowest tests (``--dist loadfile``)."""

import json

import pytest

from pvr_gym.bench import get_suite

pytest.importorskip("imitation", reason="install with scripts/setup.sh")


def test_causal_transformer_methods_train_one_multitask_model_per_seed(tmp_path, monkeypatch):
    """ct / ct+te: one model per (method, seed) over all the suite's tasks, saved, reloaded by every
    task's job (never retrained), evaluated through the same evaluator and records."""
    import dataclasses

    import torch

    from pvr_gym.baselines.transformer import load_transformer
    from pvr_gym.bench import Job, run_job, run_suite
    from pvr_gym.bench.suites import Method

    monkeypatch.setenv("PVR_GYM_HOME", str(tmp_path / "home"))
    suite = dataclasses.replace(
        get_suite("ct"),
        tasks=("DrawerOpen", "ButtonPressWall"),
        demos=2,
        seeds=(0,),
        episodes=1,
        image_size=64,
        horizon=100,
        n_batches=15,
        num_envs=2,
    )
    out = tmp_path / "ct"
    summary = run_suite(suite, out)
    assert {(r["task"], r["method"]) for r in summary["records"]} == {
        (t, m) for t in suite.tasks for m in ("ct", "ct+te")
    }
    assert len(summary["records"]) == 2 * 2 and all(r["steps"] <= 100 for r in summary["records"])
    models = sorted(p.parent.relative_to(out).as_posix() for p in out.glob("policies/**/policy.json"))
    assert models == ["policies/_multitask/ct+te/seed0", "policies/_multitask/ct/seed0"]  # not one per task
    model, meta = load_transformer(out / models[0])
    assert meta["tasks"] == list(suite.tasks) and meta["stats"]["val_loss"] is None  # 2 demos: none held out
    assert model.cfg.temporal == "te" and model.obs_dim == 1280 + 4 + 2 * model.cfg.te_frequencies
    again, _ = load_transformer(out / models[0])
    x = torch.randn(1, 12, model.obs_dim)
    torch.testing.assert_close(model(x), again(x))
    stamp = (out / models[0] / "model.pt").stat().st_mtime_ns
    (out / "results.jsonl").write_text("")  # lose every record: the jobs re-evaluate, the models are reused
    assert run_job(Job(suite, "ButtonPressWall", Method("ct", "te"), 0, out)) == 1
    assert (out / models[0] / "model.pt").stat().st_mtime_ns == stamp
    (out / "bc").mkdir()
    (out / "bc" / "policy.json").write_text(json.dumps({"train": {}}))  # what save_policy writes for BC
    with pytest.raises(ValueError, match="holds a 'BC' policy, not a causal transformer"):
        load_transformer(out / "bc")
