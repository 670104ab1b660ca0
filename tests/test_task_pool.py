"""The task pool is chosen by the survey's rules from the default PVR and its floor only."""

from __future__ import annotations

import pytest

from pvr_gym.bench.task_pool import (
    DEFAULT_FLOOR,
    SurveyStep,
    format_pool,
    next_survey_step,
    select_pool,
    sign_test_p,
    survey_table,
)
from pvr_gym.defaults import DEFAULT_PVR


def _bc(task: str, pvr: str, successes: list[int], keep: float = 1.0, demos: int = 25, first: int = 0) -> dict:
    return dict(
        task=task,
        kind="bc",
        demos=demos,
        pvr=pvr,
        condition="clean",
        per_episode=[bool(s) for s in successes],
        episode_seeds=list(range(first, first + len(successes))),
        keep_rate=keep,
        success=sum(successes) / len(successes),
        **({"first_start": first} if first else {}),
    )


def _task(task: str, expert: float, mine: list[int], floor: list[int], keep: float = 1.0) -> list[dict]:
    return [
        dict(task=task, kind="expert", success=expert, starts=50),
        _bc(task, DEFAULT_PVR, mine, keep),
        _bc(task, DEFAULT_FLOOR, floor, keep),
    ]


def test_each_rule_keeps_or_leaves_out_a_task_with_its_reason() -> None:
    half = [1, 0] * 10
    rows = (
        _task("Good", 1.0, half, [0] * 20)
        + _task("Shaky", 0.8, half, [0] * 20)
        + _task("Lossy", 1.0, half, [0] * 20, keep=0.5)
        + _task("Floor", 1.0, [1] + [0] * 19, [0] * 20)
        + _task("Ceiling", 1.0, [1] * 19 + [0], [1] * 20)  # the random floor solves it as well
        + _task("Blind", 1.0, half, half)  # the floor does as well: vision does not matter here
        + [dict(task="Later", kind="expert", success=1.0, starts=50)]
    )
    pool = select_pool(rows)
    assert pool.tasks == ["Good"]
    assert pool.reasons["Shaky"].startswith("expert unreliable: 80%")
    assert pool.reasons["Lossy"].startswith("demo keep rate 50%")
    assert pool.reasons["Floor"] == "default PVR at the floor: 1/20"
    assert pool.reasons["Ceiling"] == "random features solve it too: 19/20 and its floor 20/20 at 25 demos"
    assert pool.reasons["Blind"].startswith("not above its random floor: 10/20 vs 10/20")
    assert pool.pending == ["Later"]
    assert "pool (1 tasks): Good" in format_pool(pool)[0]


def test_other_pvrs_rows_cannot_change_the_pool() -> None:
    rows = _task("A", 1.0, [1, 0] * 10, [0] * 20) + _task("B", 1.0, [1, 0] * 10, [1, 0] * 10)
    with_others = rows + [_bc("A", "efficientnet-lite0", [0] * 20), _bc("B", "efficientnet-lite0", [1] * 20)]
    assert select_pool(with_others) == select_pool(rows)


def test_sign_test_by_hand() -> None:
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(5, 0) == pytest.approx(1 / 32)
    assert sign_test_p(3, 1) == pytest.approx(5 / 16)


def test_a_survey_row_reads_at_a_shorter_horizon_only_when_its_demos_fit():
    from pvr_gym.bench.task_pool import at_horizon

    row = {
        "kind": "bc",
        "success": 2 / 3,
        "per_episode": [True, True, False],
        "steps": [60, 150, 175],
        "demo_steps": [70, 80],
    }
    short = at_horizon(row, 100)
    assert short["per_episode"] == [True, False, False] and short["steps"] == [60, 100, 100]
    assert short["success"] == 1 / 3 and short["horizon"] == 100 and short["derived_from_horizon"] == 175
    assert at_horizon(row, 175) == {**row, "horizon": 175}  # unchanged: made at the table's horizon
    assert at_horizon(row, 225) is None  # longer: episodes cut at 175 may succeed later
    assert at_horizon({**row, "demo_steps": [70, 120]}, 100) is None  # a demo the collector would drop
    assert at_horizon({"kind": "expert", "success": 1.0}, 100) is None  # physics only: measured again
    # A paper task's row without a horizon was made at the paper's (DrawerOpen: 125), not at 175.
    expert = {"task": "DrawerOpen", "kind": "expert", "success": 1.0}
    assert at_horizon(expert, 125) == {**expert, "horizon": 125}


def test_a_task_at_the_ceiling_climbs_down_the_demo_ladder_until_it_is_off_it() -> None:
    ceiling, half, none = [1] * 20, [1, 0] * 10, [0] * 20
    rows = _task("Easy", 1.0, ceiling, none)
    assert next_survey_step(rows, "Easy") == SurveyStep("Easy", 10, 0, 20)
    assert select_pool(rows).pending == ["Easy"]
    rows += [_bc("Easy", DEFAULT_PVR, ceiling, demos=10), _bc("Easy", DEFAULT_FLOOR, none, demos=10)]
    assert next_survey_step(rows, "Easy") == SurveyStep("Easy", 5, 0, 20)
    rows += [_bc("Easy", DEFAULT_PVR, half, demos=5), _bc("Easy", DEFAULT_FLOOR, none, demos=5)]
    pool = select_pool(rows)
    assert pool.tasks == ["Easy"] and pool.demos == {"Easy": 5}
    assert next_survey_step(rows, "Easy") is None
    assert "Easy (5 demos)" in format_pool(pool)[0]
    # Still at the ceiling with the fewest demos: out, saying so.
    stuck = _task("Stuck", 1.0, ceiling, none) + [
        _bc("Stuck", pvr, succ, demos=d)
        for d in (10, 5)
        for pvr, succ in ((DEFAULT_PVR, ceiling), (DEFAULT_FLOOR, none))
    ]
    assert select_pool(stuck).reasons["Stuck"] == "default PVR at the ceiling at every demo count (to 5): 20/20"
    # Falls to the floor on the next rung: out at that rung.
    falls = _task("Falls", 1.0, ceiling, none) + [_bc("Falls", p, none, demos=10) for p in (DEFAULT_PVR, DEFAULT_FLOOR)]
    assert select_pool(falls).reasons["Falls"] == "default PVR at the floor at 10 demos: 0/20"


def test_an_inconclusive_floor_test_gets_one_extension_of_dev_starts_and_is_decided_on_all_of_them() -> None:
    mine, floor = [1] * 12 + [0] * 8, [1] * 8 + [0] * 4 + [1] * 2 + [0] * 6  # 4 wins, 2 losses: p = 0.34
    rows = _task("Unclear", 1.0, mine, floor)
    assert select_pool(rows).pending == ["Unclear"]
    assert next_survey_step(rows, "Unclear") == SurveyStep("Unclear", 25, 20, 20)
    more = rows + [
        _bc("Unclear", DEFAULT_PVR, [1] * 15 + [0] * 5, first=20),
        _bc("Unclear", DEFAULT_FLOOR, [0] * 20, first=20),
    ]
    pool = select_pool(more)
    assert pool.tasks == ["Unclear"] and next_survey_step(more, "Unclear") is None
    # Still unclear on 40: out, with the 40-start counts (no second extension).
    worse = rows + [
        _bc("Unclear", DEFAULT_PVR, [1, 0] * 10, first=20),
        _bc("Unclear", DEFAULT_FLOOR, [0, 1] * 10, first=20),
    ]
    assert (
        select_pool(worse).reasons["Unclear"] == "not above its random floor: 22/40 vs 20/40 (sign test p = 0.42)"
    )  # 14 wins, 12 losses
    assert next_survey_step(worse, "Unclear") is None
    # A floor test the default PVR loses or ties is not extended.
    tie = _task("Tie", 1.0, [1, 0] * 10, [1, 0] * 10)
    assert next_survey_step(tie, "Tie") is None and "Tie" in select_pool(tie).reasons


def test_the_survey_table_has_a_line_per_task_with_the_rules_verdict() -> None:
    rows = _task("Good", 1.0, [1, 0] * 10, [0] * 20) + _task("Blind", 1.0, [1, 0] * 10, [1, 0] * 10)
    rows += [dict(task="Good", kind="bc", demos=25, pvr=DEFAULT_PVR, condition="texture-3", per_episode=[True, False])]
    table = survey_table(rows)
    assert len(table) == 2 + 2
    good = next(line for line in table if line.startswith("| Good |"))
    assert "10/20 vs 0/20" in good and "1/2, -" in good and "**pool** (25 demos)" in good
    blind = next(line for line in table if line.startswith("| Blind |"))
    assert "not above its random floor" in blind


def test_a_suite_takes_its_tasks_from_a_decided_pool_only(tmp_path, capsys) -> None:
    import json

    from pvr_gym.bench.task_pool import main, suite_fields

    ceiling, half, none = [1] * 20, [1, 0] * 10, [0] * 20
    rows = _task("Zeta", 1.0, half, none) + _task("Easy", 1.0, ceiling, none)
    rows += [_bc("Easy", DEFAULT_PVR, half, demos=10), _bc("Easy", DEFAULT_FLOOR, none, demos=10)]
    rows += [dict(task="Later", kind="expert", success=1.0, starts=50)]
    with pytest.raises(ValueError, match=r"not decided 1 task\(s\) yet \(Later\)"):
        suite_fields(select_pool(rows))
    decided = [r for r in rows if r["task"] != "Later"]
    # Sorted, whatever the survey's order; only the task off the suite's demo count is in task_demos.
    assert suite_fields(select_pool(decided)) == {"tasks": ("Easy", "Zeta"), "task_demos": (("Easy", 10),)}

    survey = tmp_path / "survey.json"
    survey.write_text(json.dumps(decided))
    with pytest.raises(SystemExit, match="severities of pooled task\\(s\\) Zeta, Easy are not measured"):
        main([str(survey), "--suite"])
    perturbed = [
        dict(task=t, kind="bc", demos=d, pvr=DEFAULT_PVR, condition=c, per_episode=[True, False])
        for t, d in (("Zeta", 25), ("Easy", 10))
        for c in ("texture-3", "light-2")
    ]
    survey.write_text(json.dumps(decided + perturbed))
    main([str(survey), "--suite"])
    assert capsys.readouterr().out.splitlines() == ["tasks=('Easy', 'Zeta'),", "task_demos=(('Easy', 10),),"]


def test_the_survey_table_in_the_docs_is_the_one_the_committed_survey_gives() -> None:
    from pathlib import Path

    from pvr_gym.bench.task_pool import main

    root = Path(__file__).resolve().parents[1]
    # Exits non-zero when docs/benchmark.md's block differs from the table of docs/task-survey-50.json.
    main([str(root / "docs/task-survey-50.json"), "--table", "--doc", str(root / "docs/benchmark.md"), "--check"])


def test_the_table_goes_between_its_markers_and_a_doc_without_them_is_refused(tmp_path) -> None:
    import json

    from pvr_gym.bench.task_pool import TABLE_END, TABLE_START, doc_with_table, main

    assert doc_with_table(f"intro\n{TABLE_START}old\n{TABLE_END}\nafter", ["| a |"]) == (
        f"intro\n{TABLE_START}\n| a |\n{TABLE_END}\nafter"
    )
    survey, doc = tmp_path / "s.json", tmp_path / "d.md"
    survey.write_text(json.dumps(_task("Good", 1.0, [1, 0] * 10, [0] * 20)))
    doc.write_text("no markers here\n")
    with pytest.raises(SystemExit, match="no survey-table block"):
        main([str(survey), "--table", "--doc", str(doc)])
    doc.write_text(f"# Survey\n{TABLE_START}{TABLE_END}\n")
    with pytest.raises(SystemExit, match="out of date"):
        main([str(survey), "--table", "--doc", str(doc), "--check"])
    main([str(survey), "--table", "--doc", str(doc)])
    assert "| Good | 100% |" in doc.read_text()
    main([str(survey), "--table", "--doc", str(doc), "--check"])


def test_rank_v2_is_the_committed_surveys_pool_under_the_severities_it_checked(capsys) -> None:
    """`rank` v2's tasks and demo counts are what the rule prints from docs/task-survey-50.json, and its
    perturbed conditions are the severities the survey checked on every pooled task."""
    from pathlib import Path

    from pvr_gym.bench.suites import get_suite
    from pvr_gym.bench.task_pool import SEVERITY_CHECKS, main

    v2 = get_suite("rank", 2)
    main([str(Path(__file__).resolve().parents[1] / "docs/task-survey-50.json"), "--suite"])
    assert capsys.readouterr().out.splitlines() == [f"tasks={v2.tasks!r},", f"task_demos={v2.task_demos!r},"]
    assert tuple(c.name for c in v2.conditions if c.perturbation) == SEVERITY_CHECKS
    assert len(v2.tasks) >= 10 and v2.seeds == (0,)
