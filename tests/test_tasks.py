import pytest

from pvr_gym.envs.tasks import METAWORLD_V3_TASKS, PAPER_TASKS, all_tasks, camel_case, get_task


def test_paper_tasks_are_the_ten_with_their_horizons():
    names = {t.env_name: t.horizon for t in PAPER_TASKS}
    assert len(names) == 10
    assert names["button-press-wall-v3"] == 125 and names["drawer-open-v3"] == 125
    assert all(h == 175 for n, h in names.items() if n not in ("button-press-wall-v3", "drawer-open-v3"))


def test_static_task_list_matches_metaworld():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    assert set(METAWORLD_V3_TASKS) == set(ALL_V3_ENVIRONMENTS)
    assert len(all_tasks()) == len(ALL_V3_ENVIRONMENTS)


@pytest.mark.parametrize("name", ["BinPicking", "bin-picking-v3", "bin-picking", "binpicking"])
def test_lookup_by_any_spelling(name):
    assert get_task(name).env_name == "bin-picking-v3"


def test_non_paper_task_reachable():
    spec = get_task("SweepInto")
    assert spec.env_name == "sweep-into-v3" and not spec.paper
    assert camel_case("peg-insert-side-v3") == "PegInsertSide"


def test_unknown_task_lists_choices():
    with pytest.raises(ValueError, match="unknown task 'BinPickin'.*BinPicking.*SweepInto"):
        get_task("BinPickin")


def test_every_other_task_has_the_horizon_its_measurement_gives():
    """MEASURED_HORIZONS follows from docs/task-horizons.json by the rule the table states (1.47 x the
    expert's 95th-percentile steps, the paper's median ratio, rounded up to 25, within 100..500), and the
    scripted expert succeeds within it from at least 19 of the 20 measured dev starts where it succeeds at all."""
    import json
    import math
    from pathlib import Path

    import numpy as np

    from pvr_gym.envs.tasks import MEASURED_HORIZONS

    rows = json.loads((Path(__file__).resolve().parents[1] / "docs" / "task-horizons.json").read_text())
    assert {r["task"] for r in rows} == set(all_tasks()) and all(r["starts"] == 20 for r in rows)

    def p95(r):
        return float(np.percentile([s for s in r["steps"] if s is not None], 95))

    ratio = float(np.median([r["horizon"] / p95(r) for r in rows if r["paper"]]))
    assert round(ratio, 2) == 1.47
    others = {r["task"]: r for r in rows if not r["paper"]}
    assert set(MEASURED_HORIZONS) == set(others) and len(others) == 40
    for task, r in others.items():
        want = min(500, max(100, 25 * math.ceil(ratio * p95(r) / 25)))
        assert MEASURED_HORIZONS[task] == get_task(task).horizon == want, task
        solved = [s for s in r["steps"] if s is not None]
        assert sum(s <= want for s in solved) >= len(solved) - 1, task
