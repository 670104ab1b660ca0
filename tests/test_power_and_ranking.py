"""The power formula against hand arithmetic, `pvr-gym power`, group letters and the PVR ranking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pvr_gym.bench import power
from pvr_gym.bench.compare_pvrs import floor_for
from pvr_gym.bench.forest import forest_svg, task_forest_name, task_forest_svg
from pvr_gym.bench.ranking import group_letters, rank_pvrs, rankings_by_suite
from pvr_gym.bench.suites import SUITES
from pvr_gym.board.render import render_rankings_markdown
from pvr_gym.cli import main


def test_pairs_needed_matches_the_formula_by_hand():
    # (1.959964 + 0.841621)^2 = 7.848879; q = 0.3, d = 0.15: 7.848879 * (0.3 - 0.0225) / 0.0225 = 96.80 -> 97
    assert power.pairs_needed(0.3, 0.15) == 97
    # The standard suite's sizing in docs/benchmark.md: q = 0.275, d = 0.07 -> 433
    assert power.pairs_needed(0.275, 0.07) == 433
    # 90% power: (1.959964 + 1.281552)^2 = 10.5074; q = 0.4, d = 0.1: 10.5074 * 0.39 / 0.01 = 409.79 -> 410
    assert power.pairs_needed(0.4, 0.1, power=0.9) == 410
    # Power at the needed n is at least the wanted power, one pair fewer falls below it.
    n = power.pairs_needed(0.35, 0.15)
    assert power.power_at(n, 0.35, 0.15) >= 0.8 > power.power_at(n - 1, 0.35, 0.15)
    # power_at by hand: n = 450, q = 0.275, d = 0.07: se = sqrt(0.2701 / 450) = 0.024500; 0.07 / se - 1.96 = 0.8971
    assert power.power_at(450, 0.275, 0.07) == pytest.approx(0.8152, abs=1e-3)
    assert power.half_width(12, 0.275) == pytest.approx(1.959964 * math.sqrt(0.275 / 12), rel=1e-6)


@pytest.mark.parametrize("q, d", [(0.0, 0.1), (0.01, 0.15), (0.3, 0.0), (float("nan"), 0.1), (0.3, 1.5)])
def test_impossible_inputs_are_refused_with_the_reason(q, d):
    with pytest.raises(ValueError, match="discordance|difference"):
        power.pairs_needed(q, d)


def _records(pvr_success: dict[str, list[int]], task="T", condition="clean", seed=0):
    return {
        pvr: [
            dict(task=task, seed=seed, condition=condition, method="global+te", episode_seed=e, success=float(s))
            for e, s in enumerate(outcomes)
        ]
        for pvr, outcomes in pvr_success.items()
    }


def test_discordance_counts_the_starts_where_exactly_one_succeeds():
    recs = _records({"a": [1, 1, 0, 0, 1], "b": [1, 0, 1, 0, 0]})
    m = power.discordance(recs["a"], recs["b"])
    assert (m["n"], m["only_a"], m["only_b"]) == (5, 2, 1)
    assert m["q"] == pytest.approx(0.6) and m["d"] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="share no episode"):
        power.discordance(recs["a"], _records({"c": [1]}, task="other")["c"])


def test_power_command_prints_the_arithmetic(capsys):
    assert main(["power", "--q", "0.3", "--d", "15"]) == 0
    out = capsys.readouterr().out
    assert "= 97 paired episodes" in out and "| 97 |" in out
    with pytest.raises(SystemExit) as exc:
        main(["power", "--q", "0.3", "--d", "0"])
    assert exc.value.code == 2 and "--d: 0 is out of range: valid 0.1 .. 100" in capsys.readouterr().err


def test_group_letters_by_hand():
    # a > b > c > d; resolved: a-c, a-d, b-d. Runs: {a, b}, {b, c}, {c, d}.
    resolved = {frozenset(p) for p in [("a", "c"), ("a", "d"), ("b", "d")]}
    assert group_letters(["a", "b", "c", "d"], resolved) == {"a": "a", "b": "ab", "c": "bc", "d": "c"}
    assert group_letters(["a", "b", "c"], set()) == {"a": "a", "b": "a", "c": "a"}
    everything = {frozenset(p) for p in [("a", "b"), ("a", "c"), ("b", "c")]}
    assert group_letters(["a", "b", "c"], everything) == {"a": "a", "b": "b", "c": "c"}
    # Where runs of neighbours mislead: b and d are not resolved, but c, between them, is resolved
    # against d. Runs would give b "a" and d "b"; every unresolved pair must share a letter.
    order = ["a", "b", "c", "d"]
    resolved = {frozenset(p) for p in [("a", "d"), ("c", "d")]}
    letters = group_letters(order, resolved)
    assert letters == {"a": "a", "b": "ab", "c": "a", "d": "b"}
    for i, x in enumerate(order):
        for y in order[i + 1 :]:
            assert bool(set(letters[x]) & set(letters[y])) == (frozenset((x, y)) not in resolved)


def test_rank_orders_by_pooled_success_and_resolves_only_clear_gaps():
    rng = np.random.default_rng(0)
    n = 120
    strong = (rng.random(n) < 0.8).astype(int)
    close = strong.copy()  # differs from strong on 8 starts, 4 each way: a true difference of 0
    close[np.flatnonzero(strong == 1)[:4]] = 0
    close[np.flatnonzero(strong == 0)[:4]] = 1
    floor = (rng.random(n) < 0.1).astype(int)
    recs = _records({"strong": strong.tolist(), "close": close.tolist(), "random-x": floor.tolist()})
    ranking = rank_pvrs(list(recs.items()), reps=500)
    names = [r["pvr"] for r in ranking["rows"]]
    assert names[-1] == "random-x"
    letters = {r["pvr"]: r["letters"] for r in ranking["rows"]}
    assert set(letters["strong"]) & set(letters["close"])  # not told apart
    assert not set(letters["random-x"]) & set(letters["strong"])  # 70 points apart: resolved
    pooled = {frozenset((d["a"], d["b"])): d for d in ranking["pairs"] if d["condition"] == "all"}
    assert pooled[frozenset(("strong", "random-x"))]["resolved"]


def test_rankings_need_three_pvrs_of_one_suite_version_and_own_floors_are_preferred():
    suite = {"name": "rank", "version": 1, "hash": "h"}
    recs = _records({"p": [1, 1, 0, 1], "q": [1, 0, 0, 1], "random-p": [0, 0, 0, 1]})
    docs = [{"suite": suite, "pvr": {"name": k}, "records": v, "created": "x"} for k, v in recs.items()]
    assert rankings_by_suite(docs[:2]) == []
    (ranking,) = rankings_by_suite(docs, reps=200)
    assert ranking["suite"] == "rank v1" and len(ranking["rows"]) == 3
    # rank v1 is retired: the board says which version is current above its rows
    assert ranking["current"] == SUITES["rank"].version != 1
    assert f"Retired: `rank` v{ranking['current']} is the current version" in "\n".join(
        render_rankings_markdown([ranking])
    )
    assert floor_for("p", ["p", "random-q", "random-p"]) == "random-p"
    assert floor_for("q", ["q", "random-p"]) == "random-p" and floor_for("random-p", ["random-p"]) is None


def test_forest_svg_escapes_names_and_is_deterministic():
    pair = dict(
        suite="s v1", pvr="<evil>", reference="ref", condition="clean", mean_diff=(0.2, 0.05, 0.35), resolved=True
    )
    svg = forest_svg([pair])
    assert "<evil>" not in svg and "&lt;evil&gt;" in svg and svg == forest_svg([pair])
    assert svg.startswith("<svg") and svg.rstrip().endswith("</svg>")


def test_task_forest_draws_one_dot_per_task_and_the_across_task_bar():
    # A wins big on T0 and loses a little on T1-T3: every task has its own dot, on both sides of 0.
    outcomes = {"T0": ([1] * 10, [0] * 10), "T1": ([0] * 10, [1] * 2 + [0] * 8)}
    outcomes |= {"T2": outcomes["T1"], "T3": outcomes["T1"]}
    recs = {"a<": [], "b": [], "c": []}
    for task, (a, b) in outcomes.items():
        for name, o in (("a<", a), ("b", b), ("c", [0] * 10)):
            recs[name] += _records({name: o}, task=task)[name]
    ranking = {"suite": "rank v9", **rank_pvrs(list(recs.items()), reps=200)}
    svg = task_forest_svg(ranking)
    assert svg == task_forest_svg(ranking) and "a&lt;" in svg and "a<" not in svg
    pooled = [d for d in ranking["pairs"] if d["condition"] == "all"]
    assert svg.count('r="2.2"') == 4 * len(pooled)  # a dot per task and pair
    ab = next(d for d in pooled if {d["a"], d["b"]} == {"a<", "b"})
    assert ab["across_tasks"]["wins"] == (
        {"a": 1, "b": 3, "ties": 0} if ab["a"] == "a<" else {"a": 3, "b": 1, "ties": 0}
    )
    assert "T0: +100.0" in svg or "T0: -100.0" in svg
    assert task_forest_name("rank v2") == "forest-tasks-rank-v2.svg"
    assert f"]({task_forest_name('rank v9')})" in "\n".join(render_rankings_markdown([ranking]))


def test_the_readme_block_shows_the_current_rank_version_and_its_pretrained_pairs():
    from pvr_gym.board.readme_ranking import END, START, pick, readme_with_ranking, render_block

    outcomes = {"T0": ([1] * 10, [0] * 10), "T1": ([0] * 10, [1] * 2 + [0] * 8)}
    recs = {"efficientnet-lite0": [], "efficientnet-lite2": [], "random-efficientnet-lite2": []}
    for task, (a, b) in outcomes.items():
        for name, o in zip(recs, (a, b, [0] * 10), strict=True):
            recs[name] += _records({name: o}, task=task)[name]
    current = {"suite": "rank v2", "current": None, **rank_pvrs(list(recs.items()), reps=200)}
    retired = {**current, "suite": "rank v1", "current": 2}
    other = {**current, "suite": "quick v6"}
    assert pick([retired, current, other]) is current and pick([retired, other]) is retired and pick([other]) is None
    block = render_block([retired, current])
    assert block.startswith("`rank v2`, `global+te`, 20 paired episodes per PVR:")
    assert "random-efficientnet-lite2 (floor)" in block and "groups across tasks" in block
    pair_rows = [line for line in block.splitlines() if " - " in line and line.startswith("| efficientnet")]
    assert len(pair_rows) == 1 and "1 / 1" in pair_rows[0]  # the floor's pairs are left out; one win each side
    assert "retired: v2 is current" in render_block([retired])
    readme = f"# x\n\n{START}\nold numbers{END}\n\ntail\n"
    new = readme_with_ranking(readme, [current])
    assert "old numbers" not in new and block in new and new.endswith("tail\n")
    assert readme_with_ranking("# no block\n", [current]) is None
