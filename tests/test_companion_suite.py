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
