"""The across-task suite's task pool, chosen from the task survey blind to which pretrained PVR wins.

A task joins the pool when, on dev starts only:

* the scripted expert is reliable: success on at least ``expert_min`` of its physics-only starts, and the
  demo collector kept at least ``keep_min`` of the seeds it tried;
* the default PVR's ``global+te`` policy is off the floor and the ceiling: it succeeds on more than
  ``floor`` and fewer than ``ceiling`` of its starts (a task every policy solves, or none does, cannot
  tell PVRs apart);
* the default PVR is above its random-weight floor on the same starts: an exact one-sided sign test on
  the starts where exactly one of the two succeeds, at ``alpha`` (vision must matter on the task).

Two stages make the rule measure before it rejects (2026-12-22, decided on the default PVR's and its
floor's rows of the first 21 tasks, before any pretrained pair was compared on them):

* **the demo ladder** (``DEMO_LADDER``: 25, 10, 5). A task where the default PVR is at the ceiling and its
  random floor is not is tried again with fewer demos (the first ``d`` of the same 25: same cache); the
  task's demo count is the first rung where the default PVR is off the ceiling. Where the random floor is
  at the ceiling too, random features plus the time encoding solve the task: vision does not matter, the
  task is out without a second rung.
* **more dev starts** for the floor test: where the default PVR beats its floor on more starts than it
  loses but the sign test on ``STARTS`` (20) starts is not significant, ``MORE_STARTS`` (another 20) are
  evaluated and the test is made once on all 40. One extension only, so the test is a two-look test; its
  size is at most twice ``alpha`` (a screening rule, not a reported claim).

Only the default PVR and its floor are read: the rows of other PVRs are ignored, so the pool cannot
favour one of them.

Example (from the repository root; the functions below carry doctests on made-up rows)::

    pool = select_pool(json.load(open("docs/task-survey-50.json")))
    pool.tasks                 # ['Assembly', 'BinPicking', ...]
    pool.demos["Assembly"]     # 10: at the ceiling with 25 demos, off it with 10
    pool.reasons["DrawerOpen"] # 'random features solve it too: 20/20 and its floor 20/20 at 25 demos'
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..defaults import DEFAULT_PVR

DEFAULT_FLOOR = f"random-{DEFAULT_PVR}"
DEMO_LADDER = (25, 10, 5)
STARTS = 20  # the survey's dev starts per BC cell
MORE_STARTS = 20  # the one extension the floor test may ask for


@dataclasses.dataclass(frozen=True)
class Pool:
    tasks: list[str]  # in the pool, in survey order
    reasons: dict[str, str]  # why each other task is out ("" never appears: pooled tasks have none)
    pending: list[str]  # tasks whose survey rows are not all there yet
    demos: dict[str, int] = dataclasses.field(default_factory=dict)  # each pooled task's demo count


@dataclasses.dataclass(frozen=True)
class SurveyStep:
    """A BC cell the rule needs before it can decide a task: ``demos`` demos, dev starts
    ``first_start .. first_start + starts - 1``, for the default PVR and its floor."""

    task: str
    demos: int
    first_start: int
    starts: int


def sign_test_p(wins: int, losses: int) -> float:
    """One-sided exact sign test: P(at least ``wins`` of ``wins + losses`` fair coin flips).

    >>> round(sign_test_p(5, 0), 4)
    0.0312
    """
    n = wins + losses
    if n == 0:
        return 1.0
    return sum(math.comb(n, k) for k in range(wins, n + 1)) / 2**n


@dataclasses.dataclass(frozen=True)
class _Rules:
    pvr: str = DEFAULT_PVR
    floor_pvr: str = DEFAULT_FLOOR
    ladder: tuple[int, ...] = DEMO_LADDER
    expert_min: float = 0.9
    keep_min: float = 0.9
    floor: float = 0.05
    ceiling: float = 0.95
    alpha: float = 0.05


def survey_cell(rows: list[dict[str, Any]], task: str, pvr: str, demos: int) -> dict[str, Any] | None:
    """The clean BC rows of (task, PVR, demos) merged over their start ranges, in start order."""
    parts = sorted(
        (
            r
            for r in rows
            if r["kind"] == "bc"
            and r["task"] == task
            and r.get("pvr") == pvr
            and r.get("demos") == demos
            and r.get("condition", "clean") == "clean"
        ),
        key=lambda r: r.get("first_start", 0),
    )
    if not parts:
        return None
    return {
        **parts[0],
        "per_episode": [bool(s) for r in parts for s in r["per_episode"]],
        "episode_seeds": [s for r in parts for s in r["episode_seeds"]],
        "next_start": max(r.get("first_start", 0) + len(r["per_episode"]) for r in parts),
    }


def _decide(rows: list[dict[str, Any]], task: str, rules: _Rules) -> tuple[str, Any]:
    """("pool", demos) | ("out", reason) | ("need", SurveyStep) for one task."""
    e = next((r for r in rows if r["kind"] == "expert" and r["task"] == task), None)
    if e is None:
        return "need", None  # the survey measures every expert first
    if e["success"] < rules.expert_min:
        return "out", f"expert unreliable: {e['success']:.0%} of {e['starts']} starts (< {rules.expert_min:.0%})"
    for rung, demos in enumerate(rules.ladder):
        mine, base = survey_cell(rows, task, rules.pvr, demos), survey_cell(rows, task, rules.floor_pvr, demos)
        if mine is None or base is None:
            return "need", SurveyStep(task, demos, 0, STARTS)
        at = "" if rung == 0 else f" at {demos} demos"
        if mine["keep_rate"] < rules.keep_min:
            return "out", f"demo keep rate {mine['keep_rate']:.0%} (< {rules.keep_min:.0%})"
        succ, floor_succ = mine["per_episode"], base["per_episode"]
        n, k, kf = len(succ), sum(succ), sum(base["per_episode"])
        if mine["episode_seeds"] != base["episode_seeds"]:
            raise ValueError(f"{task}: the default PVR and its floor were evaluated on different starts")
        if k <= rules.floor * n:
            return "out", f"default PVR at the floor{at}: {k}/{n}"
        if k >= rules.ceiling * n:
            if kf >= rules.ceiling * n:
                return "out", f"random features solve it too: {k}/{n} and its floor {kf}/{n} at {demos} demos"
            if rung + 1 < len(rules.ladder):
                continue
            return "out", f"default PVR at the ceiling at every demo count (to {demos}): {k}/{n}"
        wins = sum(a and not b for a, b in zip(succ, floor_succ, strict=True))
        losses = sum(b and not a for a, b in zip(succ, floor_succ, strict=True))
        p = sign_test_p(wins, losses)
        if p <= rules.alpha:
            return "pool", demos
        if wins > losses and mine["next_start"] < STARTS + MORE_STARTS:
            return "need", SurveyStep(task, demos, mine["next_start"], STARTS + MORE_STARTS - mine["next_start"])
        return "out", f"not above its random floor{at}: {k}/{n} vs {kf}/{n} (sign test p = {p:.2f})"
    raise AssertionError("unreachable: the last rung decides")


def select_pool(
    rows: list[dict[str, Any]],
    pvr: str = DEFAULT_PVR,
    floor_pvr: str = DEFAULT_FLOOR,
    ladder: tuple[int, ...] = DEMO_LADDER,
    expert_min: float = 0.9,
    keep_min: float = 0.9,
    floor: float = 0.05,
    ceiling: float = 0.95,
    alpha: float = 0.05,
) -> Pool:
    """The pool from task-survey rows (``scripts/task_survey.py``'s output), by the rules of the module."""
    rules = _Rules(pvr, floor_pvr, tuple(ladder), expert_min, keep_min, floor, ceiling, alpha)
    pool, reasons, pending, demos = [], {}, [], {}
    for task in dict.fromkeys(r["task"] for r in rows):
        verdict, value = _decide(rows, task, rules)
        if verdict == "pool":
            pool.append(task)
            demos[task] = value
        elif verdict == "out":
            reasons[task] = value
        else:
            pending.append(task)
    return Pool(pool, reasons, pending, demos)


def next_survey_step(
    rows: list[dict[str, Any]], task: str, pvr: str = DEFAULT_PVR, floor_pvr: str = DEFAULT_FLOOR, **rules: Any
) -> SurveyStep | None:
    """The BC cell the pool rule needs next for ``task`` (None: decided, or its expert not measured yet).

    >>> next_survey_step([], "Reach") is None  # no expert row yet: the survey measures experts first
    True
    """
    verdict, value = _decide(rows, task, _Rules(pvr, floor_pvr, **rules))
    return value if verdict == "need" else None


def suite_fields(pool: Pool, demos: int = DEMO_LADDER[0]) -> dict[str, Any]:
    """The fields a suite over ``pool`` takes from it: its tasks, sorted (the order cannot depend on the
    survey's), and ``task_demos`` for the tasks whose demo count is not ``demos``. A pool with undecided
    tasks is refused: a suite's tasks are frozen once, when the survey has decided every task.

    >>> suite_fields(Pool(["DoorLock", "Assembly"], {}, [], {"DoorLock": 25, "Assembly": 10}))
    {'tasks': ('Assembly', 'DoorLock'), 'task_demos': (('Assembly', 10),)}
    """
    if pool.pending:
        raise ValueError(
            f"the survey has not decided {len(pool.pending)} task(s) yet ({', '.join(pool.pending)}); "
            "finish it (scripts/task_survey.py resumes) before freezing a suite's tasks"
        )
    if not pool.tasks:
        raise ValueError("the pool is empty: no task meets the rule, so there is no suite to define")
    tasks = tuple(sorted(pool.tasks))
    return {"tasks": tasks, "task_demos": tuple((t, pool.demos[t]) for t in tasks if pool.demos[t] != demos)}


def format_pool(pool: Pool) -> list[str]:
    """The pool and each left-out task's reason, as Markdown lines."""
    named = [
        f"{t} ({pool.demos[t]} demos)" if pool.demos.get(t, DEMO_LADDER[0]) != DEMO_LADDER[0] else t for t in pool.tasks
    ]
    lines = [f"pool ({len(pool.tasks)} tasks): {', '.join(named) or 'none yet'}"]
    lines += [f"- {task}: {why}" for task, why in pool.reasons.items()]
    if pool.pending:
        lines.append(f"not decided yet ({len(pool.pending)}: survey rows to come): {', '.join(pool.pending)}")
    return lines


SURVEY_HORIZON_BEFORE_2026_12_22 = 175  # every non-paper task's horizon when rows carried none


def _made_at(row: dict[str, Any]) -> int:
    """The horizon a survey row was measured at: its own record, else the task table's before 2026-12-22
    (the paper's horizon for its 10 tasks, 175 for every other)."""
    if "horizon" in row:
        return int(row["horizon"])
    from ..envs.tasks import PAPER_TASKS

    return next((t.horizon for t in PAPER_TASKS if t.display_name == row.get("task")), SURVEY_HORIZON_BEFORE_2026_12_22)


def at_horizon(row: dict[str, Any], horizon: int) -> dict[str, Any] | None:
    """A survey row as it would read at ``horizon`` (the task table's horizon now), or None when it must
    be measured again. A row made at a longer horizon reads exactly at a shorter one when its demos all
    ended within it: the demos, so the policy, are the same; every episode runs identically up to
    ``horizon`` (outcomes do not depend on the schedule: the fixed-size policy batch), so an episode
    succeeds there iff it succeeded by step ``horizon``, and one that did not is cut there. Expert rows
    are measured again (physics only, seconds); a longer horizon is measured again.

    >>> row = {"kind": "bc", "per_episode": [True, True, False], "steps": [60, 150, 175], "demo_steps": [70, 80]}
    >>> at_horizon(row, 100)["per_episode"], at_horizon(row, 100)["steps"]
    ([True, False, False], [60, 100, 100])
    """
    made_at = _made_at(row)
    if made_at == horizon:
        return {**row, "horizon": horizon}
    if row["kind"] != "bc" or horizon > made_at or max(row["demo_steps"]) > horizon:
        return None
    success = [bool(ok and steps <= horizon) for ok, steps in zip(row["per_episode"], row["steps"], strict=True)]
    steps = [s if ok else horizon for ok, s in zip(success, row["steps"], strict=True)]
    return {
        **row,
        "per_episode": success,
        "steps": steps,
        "success": sum(success) / len(success),
        "horizon": horizon,
        "derived_from_horizon": made_at,
    }


SEVERITY_CHECKS = ("texture-3", "light-2")  # the perturbed conditions the survey evaluates on a pooled task


def severity_rows(
    rows: list[dict[str, Any]],
    task: str,
    demos: int,
    pvr: str = DEFAULT_PVR,
    conditions: tuple[str, ...] = SEVERITY_CHECKS,
) -> dict[str, dict[str, Any] | None]:
    """The survey's perturbed BC row of ``pvr`` on ``task`` at ``demos`` demos for each condition (None:
    not measured yet): the check that a pooled task's severities grade (below clean, off the floor)."""
    return {
        c: next(
            (
                r
                for r in rows
                if r["kind"] == "bc"
                and r["task"] == task
                and r.get("pvr") == pvr
                and r.get("demos") == demos
                and r.get("condition") == c
                and not r.get("first_start")
            ),
            None,
        )
        for c in conditions
    }


def survey_table(rows: list[dict[str, Any]], pvr: str = DEFAULT_PVR, floor_pvr: str = DEFAULT_FLOOR) -> list[str]:
    """Markdown: one line per task, the expert, the keep rate, the default PVR against its floor at each
    demo count measured (successes / starts), the severities of a pooled task, and the rule's verdict."""
    pool = select_pool(rows, pvr, floor_pvr)
    lines = [
        "| task | expert | keep | "
        + " | ".join(f"{d} demos: PVR vs floor" for d in DEMO_LADDER)
        + " | texture-3, light-2 | verdict |",
        "|---|---:|---:|" + "---:|" * len(DEMO_LADDER) + "---|---|",
    ]
    for task in sorted({r["task"] for r in rows}):
        e = next((r for r in rows if r["kind"] == "expert" and r["task"] == task), None)
        cells, keep = [], "-"
        for d in DEMO_LADDER:
            mine, base = survey_cell(rows, task, pvr, d), survey_cell(rows, task, floor_pvr, d)
            if mine is None or base is None:
                cells.append("-")
                continue
            keep = f"{mine['keep_rate']:.0%}"
            n = len(mine["per_episode"])
            cells.append(f"{sum(mine['per_episode'])}/{n} vs {sum(base['per_episode'])}/{n}")
        severities = "-"
        if task in pool.tasks:
            found = severity_rows(rows, task, pool.demos[task], pvr)
            severities = ", ".join(
                "-" if r is None else f"{sum(r['per_episode'])}/{len(r['per_episode'])}" for r in found.values()
            )
        verdict = (
            f"**pool** ({pool.demos[task]} demos)" if task in pool.tasks else pool.reasons.get(task, "not decided yet")
        )
        expert = "-" if e is None else f"{e['success']:.0%}"
        lines.append(f"| {task} | {expert} | {keep} | " + " | ".join(cells) + f" | {severities} | {verdict} |")
    return lines


TABLE_START = "<!-- survey-table: python -m pvr_gym.bench.task_pool docs/task-survey-50.json --table --doc docs/benchmark.md -->\n"
TABLE_END = "\n<!-- /survey-table -->"


def doc_with_table(doc: str, lines: list[str]) -> str:
    """``doc`` (Markdown) with the block between its survey-table markers holding ``lines``."""
    if TABLE_START not in doc or TABLE_END not in doc:
        raise ValueError(f"no survey-table block: the markers {TABLE_START.strip()} and {TABLE_END.strip()}")
    from .markdown import with_block

    # Blank lines around the table: Markdown would read a table right after a comment as part of its HTML block.
    return with_block(doc, TABLE_START, TABLE_END, "\n" + "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    """``python -m pvr_gym.bench.task_pool docs/task-survey-50.json``: the pool and every other task's reason."""
    import argparse
    import json
    from pathlib import Path

    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("survey", help="the task survey's JSON (scripts/task_survey.py --out)")
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--table", action="store_true", help="a Markdown table of every task instead")
    shown.add_argument(
        "--suite",
        action="store_true",
        help="the suite fields the pool fixes (tasks, task_demos), once every task is decided",
    )
    p.add_argument("--doc", help="with --table: write it into this Markdown file, between its survey-table markers")
    p.add_argument("--check", action="store_true", help="with --doc: only check that the file's table is current")
    args = p.parse_args(argv)
    rows = json.loads(Path(args.survey).read_text())
    if args.check and not args.doc:
        p.error("--check checks a doc's table: give --table --doc FILE too")
    if args.doc:
        if not args.table:
            p.error("--doc writes the table: give --table too")
        doc = Path(args.doc)
        current = doc.read_text()
        try:
            text = doc_with_table(current, survey_table(rows))
        except ValueError as e:
            raise SystemExit(f"{doc}: {e}") from None
        if args.check:
            if text != current:
                raise SystemExit(
                    f"{doc}: its survey table is out of date; run python -m pvr_gym.bench.task_pool {args.survey} --table --doc {doc}"
                )
            return
        from ..atomic import atomic_write_text

        atomic_write_text(doc, text)
        return
    if args.suite:
        pool = select_pool(rows)
        unchecked = [t for t in pool.tasks if None in severity_rows(rows, t, pool.demos[t]).values()]
        try:
            if unchecked:
                raise ValueError(f"the severities of pooled task(s) {', '.join(unchecked)} are not measured yet")
            fields = suite_fields(pool)
        except ValueError as e:
            raise SystemExit(f"{args.survey}: {e}") from None
        print("\n".join(f"{name}={value!r}," for name, value in fields.items()))
        return
    print("\n".join(survey_table(rows) if args.table else format_pool(select_pool(rows))))


if __name__ == "__main__":
    main()
