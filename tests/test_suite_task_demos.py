"""A suite may train a task on its own demo count (the pool rule's demo ladder): recorded in the protocol,
used where the demos are collected, and absent from the hashes of suites that do not use it."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pvr_gym.bench import jobs
from pvr_gym.bench.suites import RANK_V1, RANK_V2


def _recorded(definition: dict) -> dict:
    return json.loads(json.dumps(definition))


def test_a_task_demo_count_is_part_of_the_protocol_and_leaves_other_suites_hashes_alone() -> None:
    rank = RANK_V1
    assert "task_demos" not in rank.to_dict()  # every committed rank v1 record keeps its hash
    assert rank.same_protocol(_recorded(rank.to_dict()))
    fewer = dataclasses.replace(rank, task_demos=(("CoffeePull", 10),))
    assert fewer.demos_for("CoffeePull") == 10 and fewer.demos_for("Disassemble") == 25
    assert fewer.hash != rank.hash
    assert not rank.same_protocol(_recorded(fewer.to_dict()))
    assert fewer.same_protocol(_recorded(fewer.to_dict()))


def test_a_task_demo_count_for_a_task_the_suite_lacks_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"task_demos names \['Reach'\], not among its tasks"):
        dataclasses.replace(RANK_V1, task_demos=(("Reach", 10),))
    with pytest.raises(ValueError, match="at least 1"):
        dataclasses.replace(RANK_V1, task_demos=(("CoffeePull", 0),))


def test_the_demos_collected_for_a_task_are_its_own_count(monkeypatch) -> None:
    asked: dict[str, int] = {}

    class Demos:
        manifest = {"episodes": []}

        def __len__(self) -> int:
            return 0

    def fake_collect(task, n, **kwargs):
        asked[task] = n
        return Demos()

    class Cache:
        index = {"frames": 0}

    import pvr_gym.data as data

    monkeypatch.setattr(data, "collect_demos", fake_collect)
    monkeypatch.setattr(data, "extract_features", lambda *a, **k: Cache())
    suite = dataclasses.replace(RANK_V1, task_demos=(("PegInsertSide", 5),))
    for task in suite.tasks:
        jobs.prepare_task(suite, task, encoder=None)
    assert asked == {"CoffeePull": 25, "PegInsertSide": 5, "Disassemble": 25}
    asked.clear()
    for task in RANK_V2.tasks:  # v2 trains the tasks the survey's demo ladder took down on their own count
        jobs.prepare_task(RANK_V2, task, encoder=None)
    assert asked == {t: dict(RANK_V2.task_demos).get(t, 25) for t in RANK_V2.tasks}
    assert sorted(set(asked.values())) == [5, 10, 25]


def test_a_few_short_demos_train_with_a_batch_no_larger_than_what_the_split_keeps() -> None:

    from pvr_gym.baselines.bc import fitting_batch_size, split_episodes

    demos = type("Demos", (), {"__len__": lambda self: 5, "manifest": {"episodes": [{"steps": 60}] * 5}})()
    kept, held = split_episodes(5, 0.1, 0)
    assert len(held) == 1  # five demos: one held out for the validation loss
    assert fitting_batch_size(demos, 256, 0.1, seed=0) == 4 * 60
    many = type("Demos", (), {"__len__": lambda self: 25, "manifest": {"episodes": [{"steps": 100}] * 25}})()
    assert fitting_batch_size(many, 256, 0.1, seed=0) == 256  # the suites' usual case: unchanged
