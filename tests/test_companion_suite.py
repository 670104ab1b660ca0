"""A companion suite (``pairs_with``) adds a method to another suite's runs without rerunning them: its
records pair with the base suite's on the same starts, and the board's TE gain column comes from the pair."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pvr_gym.bench.suites import CLEAN, SUITES, Method, companion_problems, get_suite

from conftest import smoke_submission

BASE = dataclasses.replace(get_suite("smoke"), name="pair-base", methods=(Method("global", "te"),), episodes=8)
COMPANION = dataclasses.replace(
    BASE, name="pair-te", methods=(Method("global", "none"),), conditions=(CLEAN,), pairs_with=("pair-base", 1)
)


def test_every_companion_suite_pairs_with_its_base() -> None:
    for suite in SUITES.values():
        if suite.pairs_with:
            assert companion_problems(suite, get_suite(*suite.pairs_with)) == [], suite.name
    assert companion_problems(COMPANION, BASE) == []


def test_a_companion_that_would_not_share_the_starts_is_refused_naming_the_field() -> None:
    (problem,) = companion_problems(dataclasses.replace(COMPANION, episodes=4), BASE)
    assert problem.startswith("episodes: 4 here, 8 in pair-base v1")
    other = dataclasses.replace(COMPANION, conditions=(dataclasses.replace(CLEAN, name="dusk", perturbation="light"),))
    assert "conditions ['dusk'] are not among pair-base v1's" in companion_problems(other, BASE)


def _write(board, data) -> tuple:
    path = board / "submissions" / f"{data['pvr']['name']}-{data['suite']['name']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))
    return path, data


def test_the_te_gain_of_a_base_row_comes_from_its_companion_on_the_same_starts(tmp_path) -> None:
    from pvr_gym.board.rows import board_rows
    from pvr_gym.board.validate import SubmissionError

    # global+te succeeds on even starts and on start 1; global only on even starts: +1 of 8 starts
    base = smoke_submission(lambda m, c, e: e % 2 == 0 or e == 1, suite=BASE)
    companion = smoke_submission(lambda m, c, e: e % 2 == 0, suite=COMPANION)
    board = tmp_path / "board"
    rows = {r["suite"]: r for r in board_rows([_write(board, base), _write(board, companion)])}
    est, lo, hi = rows["pair-base v1"]["te_gain"]
    assert est == pytest.approx(1 / 8) and lo <= est <= hi
    assert rows["pair-te v1"]["te_gain"] == rows["pair-base v1"]["te_gain"]  # the companion's row shows the same
    assert rows["pair-te v1"]["clean"] is None  # its global is not the global+te the columns name
    from pvr_gym.board.render import render_html, render_markdown

    paper = {"note": "n", "columns": {}, "rows": []}
    page = render_markdown(list(rows.values()), paper)
    line = next(x for x in page.splitlines() if "pair-te v1" in x)
    assert (
        line.startswith("| - | my-pvr | pair-te v1 | - |") and "| 12.5% [0.0, 37.5] |" in line
    )  # unranked, its TE gain
    assert "pair-te v1" in render_html(list(rows.values()), paper)
    # Without the companion the column is empty; a companion of another PVR does not pair.
    alone = board_rows([_write(tmp_path / "b2", base)])
    assert alone[0]["te_gain"] is None
    stranger = {**companion, "pvr": {"name": "other-pvr", "weights_sha256": companion["pvr"]["weights_sha256"]}}
    rows = {r["pvr"]: r for r in board_rows([_write(tmp_path / "b3", base), _write(tmp_path / "b3", stranger)])}
    assert rows["my-pvr"]["te_gain"] is None
    # A companion on other starts cannot pair: refused, naming the file.
    shifted = json.loads(json.dumps(companion))
    for r in shifted["records"]:
        r["episode_seed"] += 100
    with pytest.raises(SubmissionError, match="cannot pair"):
        board_rows([_write(tmp_path / "b4", base), _write(tmp_path / "b4", shifted)])


def test_a_companion_definition_keeps_older_suites_hashes_and_round_trips() -> None:
    d = json.loads(json.dumps(COMPANION.to_dict()))
    assert d["pairs_with"] == ["pair-base", 1] and "pairs_with" not in get_suite("rank").to_dict()
    assert COMPANION.same_protocol(d) and not BASE.same_protocol(d)


TASKS6 = ("DrawerOpen", "DrawerClose", "ButtonPress", "DoorOpen", "WindowOpen", "Reach")
BASE6 = dataclasses.replace(BASE, name="pair-base6", tasks=TASKS6)
COMPANION6 = dataclasses.replace(COMPANION, name="pair-te6", tasks=TASKS6, pairs_with=("pair-base6", 1))
# Per task, how many of the 8 starts succeed: global+te (base) and global (companion).
TE_WINS = dict(zip(TASKS6, (6, 5, 8, 2, 4, 3), strict=True))
PLAIN_WINS = dict(zip(TASKS6, (3, 5, 4, 2, 1, 4), strict=True))


def _per_task(data: dict, wins: dict[str, int]) -> dict:
    for r in data["records"]:
        r["success"] = r["episode_seed"] % 8 < wins[r["task"]]
    return data


def test_a_suite_of_many_tasks_reads_the_te_gain_with_tasks_as_the_sample(tmp_path) -> None:
    import numpy as np
    from scipy import stats

    from pvr_gym.board.paper import pooled_across_tasks
    from pvr_gym.board.render import te_across_tasks_lines
    from pvr_gym.board.rows import board_rows

    board = tmp_path / "board"
    subs = []
    for pvr, te_wins in (("efficientnet-lite0", TE_WINS), ("efficientnet-lite1", PLAIN_WINS)):
        base = _per_task(smoke_submission(pvr=pvr, suite=BASE6), te_wins)
        companion = _per_task(smoke_submission(pvr=pvr, suite=COMPANION6), PLAIN_WINS)
        subs += [_write(board, base), _write(board, companion)]
    rows = board_rows(subs)
    lite0 = next(r for r in rows if r["pvr"] == "efficientnet-lite0" and r["suite"] == "pair-base6 v1")
    x = lite0["te_gain_across_tasks"]
    gains = np.array([(TE_WINS[t] - PLAIN_WINS[t]) / 8 for t in TASKS6])
    assert x["per_task"] == pytest.approx(dict(zip(TASKS6, gains, strict=True)))
    # The interval is Student's t over the six per-task gains: scipy's, not ours.
    ci = stats.ttest_1samp(gains, 0).confidence_interval(0.95)
    assert x["mean_diff"] == pytest.approx((gains.mean(), ci.low, ci.high))
    assert x["wins"]["a"] == 3 and x["wins"]["b"] == 1  # gains 3, 0, 4, 0, 3, -1 of 8
    assert lite0["te_gain"][0] == pytest.approx(gains.mean())  # tasks fixed: the same estimate
    # The board lists each base row once (the companion repeats it), with its verdict across tasks.
    lines = te_across_tasks_lines(rows)
    assert sum("pair-base6 v1" in line for line in lines) == 2 and not any("pair-te6" in line for line in lines)
    lite1 = next(r for r in rows if r["pvr"] == "efficientnet-lite1" and r["suite"] == "pair-base6 v1")
    assert lite1["te_gain_across_tasks"]["mean_diff"] == (0.0, 0.0, 0.0)
    # Pooled over the two PVRs: each task's gain averaged over them, then t over the tasks.
    (pooled,) = pooled_across_tasks(rows, "te_gain_across_tasks")
    ci = stats.ttest_1samp(gains / 2, 0).confidence_interval(0.95)
    assert pooled["te_gain_across_tasks"]["mean_diff"] == pytest.approx((gains.mean() / 2, ci.low, ci.high))
    assert pooled["pvr"].startswith("pooled (2 PVRs") and pooled["kind"] == ("supervised", "CNN")
    # And the two PVRs' gains against each other: Lite1's gain is 0 on every task, so Lite0 - Lite1 is Lite0's.
    from pvr_gym.board.paper import _pairwise_gain_lines

    judged = [r for r in rows if r["suite"] == "pair-base6 v1"] + [pooled]
    (line,) = [x for x in _pairwise_gain_lines(judged, "te_gain_across_tasks", "TE gain") if "lite0 | " in x]
    lo, hi = stats.ttest_1samp(gains, 0).confidence_interval(0.95)
    assert f"| {100 * gains.mean():+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] |" in line
    # A suite of fewer than five tasks is read on its tasks only.
    short = [
        _write(tmp_path / "b5", smoke_submission(suite=BASE)),
        _write(tmp_path / "b5", smoke_submission(suite=COMPANION)),
    ]
    assert all(r["te_gain_across_tasks"] is None for r in board_rows(short))
