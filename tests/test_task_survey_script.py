"""The task survey follows the pool rule by itself: on a task at the ceiling it trains on fewer demos, on an
unclear floor test it evaluates more starts, on a pooled task it checks the severities, and a rerun does
nothing twice. Collection, features, training and rollouts are replaced by made-up outcomes."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from pvr_gym.bench.task_pool import select_pool

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "task_survey.py"
LITE2, FLOOR = "efficientnet-lite2", "random-efficientnet-lite2"

# Made-up success per (task, PVR, demos): start e succeeds when e mod 20 < rate * 20 (perturbed: half the rate).
RATES = {
    ("Assembly", LITE2, 25): 1.0,  # at the ceiling with 25 demos, its floor is not: the ladder
    ("Assembly", FLOOR, 25): 0.1,
    ("Assembly", LITE2, 10): 0.6,
    ("Assembly", FLOOR, 10): 0.1,
    ("Reach", LITE2, 25): 1.0,  # random features solve it too: out at once
    ("Reach", FLOOR, 25): 1.0,
}


def _load_script():
    spec = importlib.util.spec_from_file_location("task_survey_under_test", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def fake_work(monkeypatch):
    """Every expensive step replaced; returns the log of (task, pvr, demos, condition, first start) evaluated."""
    import pvr_gym.baselines as baselines
    import pvr_gym.data as data
    import pvr_gym.data.demos as demos_module
    from pvr_gym import encoders

    evaluated: list[tuple] = []
    trained: list[tuple] = []

    class Demos:
        def __init__(self, folder, manifest):
            self.folder, self.manifest = folder, manifest

        def __len__(self) -> int:
            return len(self.manifest["episodes"])

    def collect(task, n, **kwargs):
        episodes = [{"seed": i, "steps": 60} for i in range(n)]  # 5 demos, one held out: 240, under a 256 batch
        return Demos(Path("/nowhere") / task, {"attempted": {str(i): "kept" for i in range(n)}, "episodes": episodes})

    def extract(demo_set, encoder, tokens=False):
        return SimpleNamespace(pvr=encoder)

    def train(demo_set, cache, cfg):
        from pvr_gym.baselines.bc import split_episodes

        kept, _ = split_episodes(len(demo_set.manifest["episodes"]), cfg.val_fraction, cfg.seed)
        steps = sum(demo_set.manifest["episodes"][i]["steps"] for i in kept)  # what train_bc trains on
        if cfg.batch_size > steps:  # what train_bc refuses
            raise ValueError(f"{steps} transitions are fewer than batch_size {cfg.batch_size}")
        trained.append((demo_set.folder.name, cache.pvr, len(demo_set.manifest["episodes"])))
        policy = SimpleNamespace(task=demo_set.folder.name, pvr=cache.pvr, demos=len(demo_set.manifest["episodes"]))
        return policy, {"train_loss": 0.01, "val_loss": 0.02, "train_seconds": 1.0}

    def evaluate(policy, env, seeds, num_envs=4):
        condition = "clean" if env.perturbation is None else f"{env.perturbation}-{env.level}"
        first = seeds[0] - 500_000
        evaluated.append((policy.task, policy.pvr, policy.demos, condition, first))
        rate = RATES[(policy.task, policy.pvr, policy.demos)] * (0.5 if condition != "clean" else 1.0)
        records = [SimpleNamespace(success=(s - 500_000) % 20 < round(rate * 20), steps=60) for s in seeds]
        return records, 1.0

    monkeypatch.setattr(data, "collect_demos", collect)
    monkeypatch.setattr(data, "extract_features", extract)
    monkeypatch.setattr(demos_module, "DemoSet", Demos)
    monkeypatch.setattr(baselines, "train_bc", train)
    monkeypatch.setattr(baselines, "evaluate", evaluate)
    monkeypatch.setattr(encoders, "load", lambda name, **kw: name)
    return SimpleNamespace(evaluated=evaluated, trained=trained)


def _run(module, out: Path, monkeypatch, *extra: str) -> None:
    monkeypatch.setattr(module, "expert_success", lambda task, seeds: (1.0, 0.1))
    argv = ["task_survey.py", "--tasks", "Assembly", "Reach", "--demos", "25", "--episodes", "20", *extra]
    argv += ["--pvrs", LITE2, FLOOR, "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    module.main()


def test_the_survey_climbs_the_ladder_checks_the_severities_and_does_nothing_twice(tmp_path, fake_work, monkeypatch):
    module = _load_script()
    out = tmp_path / "survey.json"
    _run(module, out, monkeypatch)
    assert fake_work.evaluated == [
        ("Assembly", LITE2, 25, "clean", 0),
        ("Assembly", FLOOR, 25, "clean", 0),
        ("Assembly", LITE2, 10, "clean", 0),  # the ladder: at the ceiling with 25
        ("Assembly", FLOOR, 10, "clean", 0),
        ("Assembly", LITE2, 10, "texture-3", 0),  # pooled at 10 demos: the suite's severities there
        ("Assembly", LITE2, 10, "light-2", 0),
        ("Reach", LITE2, 25, "clean", 0),
        ("Reach", FLOOR, 25, "clean", 0),  # random features solve it too: nothing more
    ]
    rows = json.loads(out.read_text())
    pool = select_pool(rows)
    assert pool.tasks == ["Assembly"] and pool.demos == {"Assembly": 10}
    assert pool.reasons["Reach"].startswith("random features solve it too")
    assert ("Assembly", LITE2, 10) in fake_work.trained  # the 10-demo policy trained on the first 10 demos
    # A rerun finds every cell it needs already measured.
    fake_work.evaluated.clear()
    _run(module, out, monkeypatch)
    assert fake_work.evaluated == []


def test_an_unclear_floor_test_is_given_twenty_more_starts(tmp_path, fake_work, monkeypatch):
    RATES_BEFORE = dict(RATES)
    try:
        RATES[("Assembly", LITE2, 25)] = 0.25  # 5/20 against 3/20: 2 wins, 0 losses, p = 0.25: unclear
        RATES[("Assembly", FLOOR, 25)] = 0.15
        module = _load_script()
        out = tmp_path / "survey.json"
        _run(module, out, monkeypatch)
    finally:
        RATES.clear()
        RATES.update(RATES_BEFORE)
    assembly = [e for e in fake_work.evaluated if e[0] == "Assembly"]
    assert assembly[:4] == [
        ("Assembly", LITE2, 25, "clean", 0),
        ("Assembly", FLOOR, 25, "clean", 0),
        ("Assembly", LITE2, 25, "clean", 20),  # one extension: starts 20-39
        ("Assembly", FLOOR, 25, "clean", 20),
    ]
    rows = json.loads(out.read_text())
    assert {r.get("first_start", 0) for r in rows if r["task"] == "Assembly" and r["kind"] == "bc"} == {0, 20}
    # 4 wins, 0 losses over the 40 starts: p = 1/16, still above 5%, and no second extension.
    assert select_pool(rows).reasons["Assembly"] == "not above its random floor: 10/40 vs 6/40 (sign test p = 0.06)"
    assert len(assembly) == 4


def test_a_survey_resumed_on_rows_made_before_the_ladder_climbs_it_on_those_tasks(tmp_path, fake_work, monkeypatch):
    module = _load_script()
    out = tmp_path / "survey.json"
    _run(module, out, monkeypatch, "--no-ladder")  # the 25-demo rows only, as an older survey made them
    assert [e[2] for e in fake_work.evaluated] == [25, 25, 25, 25]
    fake_work.evaluated.clear()
    _run(module, out, monkeypatch)
    assert [e for e in fake_work.evaluated if e[0] == "Assembly"] == [
        ("Assembly", LITE2, 10, "clean", 0),
        ("Assembly", FLOOR, 10, "clean", 0),
        ("Assembly", LITE2, 10, "texture-3", 0),
        ("Assembly", LITE2, 10, "light-2", 0),
    ]


def test_the_fewest_demos_train_with_a_batch_no_larger_than_their_transitions(tmp_path, fake_work, monkeypatch):
    before = dict(RATES)
    try:  # at the ceiling with 25 and 10 demos: the 5-demo rung trains on 4 x 60 = 240 transitions
        RATES[("Assembly", LITE2, 10)] = 1.0
        RATES[("Assembly", LITE2, 5)] = 0.5
        RATES[("Assembly", FLOOR, 5)] = 0.0
        module = _load_script()
        monkeypatch.setattr(module, "expert_success", lambda task, seeds: (1.0, 0.1))
        _run(module, tmp_path / "survey.json", monkeypatch)
    finally:
        RATES.clear()
        RATES.update(before)
    assert ("Assembly", LITE2, 5) in fake_work.trained


def test_a_sweep_row_reads_its_episodes_and_a_fit_without_validation():
    """The row shape both sweep scripts write: its rate is its episodes', and ``val -`` when unsplit."""
    from pvr_gym.bench.sweep_row import outcome_fields, outcome_text

    row = outcome_fields([True, False, False, True], {"train_loss": 0.01, "val_loss": None})
    assert row == {"success": 0.5, "per_episode": [True, False, False, True], "train_loss": 0.01, "val_loss": None}
    assert outcome_text([True, False, False, True], {"train_loss": 0.01, "val_loss": None}) == (
        "50% (2/4), train 0.0100 val -"
    )
    with pytest.raises(ValueError, match="at least one episode"):
        outcome_fields([], {"train_loss": 0.01, "val_loss": 0.02})
