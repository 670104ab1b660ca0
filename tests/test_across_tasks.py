"""Tasks as the unit that generalises: a difference carried by one task is resolved "on these tasks" and
not across tasks; the between-task spread is found when it is there and not invented when it is not."""

from __future__ import annotations

import numpy as np
import pytest

from pvr_gym.bench.stats import ScoreTable


def _table(successes: dict[str, np.ndarray]) -> ScoreTable:
    """``successes[pvr]``: ``[tasks, seeds, episodes]`` 0/1 arrays, one condition."""
    shape = next(iter(successes.values())).shape
    return ScoreTable(
        [f"task{t:02d}" for t in range(shape[0])],
        list(range(shape[1])),
        shape[2],
        {(pvr, "clean"): arr.astype(float) for pvr, arr in successes.items()},
    )


def _rate(p: float, episodes: int) -> np.ndarray:
    """``episodes`` outcomes with success share exactly ``p`` (first ones succeed)."""
    return (np.arange(episodes) < round(p * episodes)).astype(float)


def test_one_task_winner_is_resolved_on_these_tasks_but_not_across_tasks() -> None:
    # A wins task 0 outright (1.0 vs 0.0) and loses every other task a little (0.95 vs 1.0).
    tasks, episodes = 10, 40
    a = np.stack([_rate(1.0 if t == 0 else 0.95, episodes)[None] for t in range(tasks)])
    b = np.stack([_rate(0.0 if t == 0 else 1.0, episodes)[None] for t in range(tasks)])
    r = _table({"A": a, "B": b}).across_tasks(("A", "clean"), ("B", "clean"), reps=4000)
    point, lo, hi = r["on_these_tasks"]
    assert point == pytest.approx((1.0 - 9 * 0.05) / 10)
    assert lo > 0, r["on_these_tasks"]  # stratified: about these ten tasks, A is ahead
    point2, lo2, hi2 = r["mean_diff"]
    assert point2 == pytest.approx(point)
    assert lo2 < 0 < hi2, r["mean_diff"]  # across tasks: one task carries it, so not resolved
    assert r["mean_diff_bootstrap"][1] < 0 < r["mean_diff_bootstrap"][2]
    assert r["wins"] == {"a": 1, "b": 9, "ties": 0}
    assert r["per_task"]["task00"] == pytest.approx(1.0) and r["per_task"]["task05"] == pytest.approx(-0.05)
    sd, sd_lo, sd_hi = r["between_task_sd"]
    assert sd > 0.25 and sd_hi > sd_lo  # the difference moves a lot from task to task


def test_a_consistent_difference_is_resolved_across_tasks_and_has_little_spread() -> None:
    tasks, episodes = 10, 40
    rng = np.random.default_rng(0)
    a = (rng.random((tasks, 1, episodes)) < 0.7).astype(float)
    b = (rng.random((tasks, 1, episodes)) < 0.4).astype(float)
    r = _table({"A": a, "B": b}).across_tasks(("A", "clean"), ("B", "clean"), reps=2000)
    assert r["mean_diff"][1] > 0 and r["on_these_tasks"][1] > 0
    # Every task has the same true difference: the spread left after the sampling noise is small.
    assert r["between_task_sd"][0] < 0.08 < r["observed_sd"] + 0.08


def test_the_task_draw_leaves_the_stratified_interval_unchanged() -> None:
    rng = np.random.default_rng(1)
    a = (rng.random((3, 3, 12)) < 0.6).astype(float)
    b = (rng.random((3, 3, 12)) < 0.5).astype(float)
    table = _table({"A": a, "B": b})
    stratified = table.difference(("A", "clean"), ("B", "clean"))["mean_diff"]
    assert table.across_tasks(("A", "clean"), ("B", "clean"))["on_these_tasks"] == pytest.approx(stratified)


def test_one_task_has_no_spread() -> None:
    a = np.ones((1, 2, 5))
    b = np.zeros((1, 2, 5))
    r = _table({"A": a, "B": b}).across_tasks(("A", "clean"), ("B", "clean"), reps=200)
    assert r["between_task_sd"] is None and r["observed_sd"] is None and r["tasks"] == 1
    assert r["mean_diff"] is None


def _records(rates: dict[str, float], episodes: int = 20) -> list[dict]:
    return [
        {
            "task": task,
            "seed": 0,
            "method": "global+te",
            "condition": "clean",
            "episode_seed": e,
            "success": e < rate * episodes,
        }
        for task, rate in rates.items()
        for e in range(episodes)
    ]


def test_the_board_reports_each_pair_on_these_tasks_and_across_tasks() -> None:
    from pvr_gym.bench.ranking import rank_pvrs
    from pvr_gym.board.render import render_rankings_markdown

    entries = [
        ("A", _records({"t1": 1.0, "t2": 0.5, "t3": 0.5})),
        ("B", _records({"t1": 0.0, "t2": 0.55, "t3": 0.55})),
        ("C", _records({"t1": 0.0, "t2": 0.0, "t3": 0.0})),
    ]
    ranking = rank_pvrs(entries, reps=500)
    ab = next(p for p in ranking["pairs"] if {p["a"], p["b"]} == {"A", "B"})
    assert ab["resolved"] and not ab["across_tasks"]["resolved"]  # one task carries A's lead
    assert ab["across_tasks"]["wins"] == {"a": 1, "b": 2, "ties": 0}
    text = "\n".join(render_rankings_markdown([{"suite": "made-up v1", **ranking}]))
    assert "| A | B | clean | +30.0 [" in text and "| 1 / 2 |" in text

    one_task = rank_pvrs([(n, [r for r in recs if r["task"] == "t1"]) for n, recs in entries], reps=200)
    assert all("across_tasks" not in p for p in one_task["pairs"])
    assert "- (one task)" in "\n".join(render_rankings_markdown([{"suite": "made-up v1", **one_task}]))
