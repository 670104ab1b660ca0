"""The across-task suite's task pool, chosen from the task survey blind to which pretrained PVR wins.

A task joins the pool when, on dev starts only:

* the scripted expert is reliable: success on at least ``expert_min`` of its physics-only starts, and the
  demo collector kept at least ``keep_min`` of the seeds it tried;
* the default PVR's ``global+te`` policy is off the floor and the ceiling: it succeeds on more than
  ``floor`` and fewer than ``ceiling`` of its starts (a task every policy solves, or none does, cannot
  tell PVRs apart);
* the default PVR is above its random-weight floor on the same starts: an exact one-sided sign test on
  the starts where exactly one of the two succeeds, at ``alpha`` (vision must matter on the task).

Only the default PVR and its floor are read: the rows of other PVRs are ignored, so the pool cannot
favour one of them.

Examples:
    >>> pool = select_pool(json.load(open("docs/task-survey-50.json")))
    >>> pool.tasks            # ['Assembly', ...]
    >>> pool.reasons["Reach"] # 'default PVR at the ceiling: 20/20'
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..defaults import DEFAULT_PVR

DEFAULT_FLOOR = f"random-{DEFAULT_PVR}"


@dataclasses.dataclass(frozen=True)
class Pool:
    tasks: list[str]  # in the pool, in survey order
    reasons: dict[str, str]  # why each other task is out ("" never appears: pooled tasks have none)
    pending: list[str]  # tasks whose survey rows are not all there yet


def sign_test_p(wins: int, losses: int) -> float:
    """One-sided exact sign test: P(at least ``wins`` of ``wins + losses`` fair coin flips).

    >>> round(sign_test_p(5, 0), 4)
    0.0312
    """
    n = wins + losses
    if n == 0:
        return 1.0
    return sum(math.comb(n, k) for k in range(wins, n + 1)) / 2**n


def select_pool(
    rows: list[dict[str, Any]],
    pvr: str = DEFAULT_PVR,
    floor_pvr: str = DEFAULT_FLOOR,
    demos: int = 25,
    expert_min: float = 0.9,
    keep_min: float = 0.9,
    floor: float = 0.05,
    ceiling: float = 0.95,
    alpha: float = 0.05,
) -> Pool:
    """The pool from task-survey rows (``scripts/task_survey.py``'s output), by the rules of the module."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    expert = {r["task"]: r for r in rows if r["kind"] == "expert"}

    def bc(task: str, name: str) -> dict[str, Any] | None:
        return next(
            (
                r
                for r in rows
                if r["kind"] == "bc"
                and r["task"] == task
                and r.get("pvr") == name
                and r.get("demos") == demos
                and r.get("condition", "clean") == "clean"
            ),
            None,
        )

    pool, reasons, pending = [], {}, []
    for task in tasks:
        e = expert.get(task)
        if e is None:
            pending.append(task)
            continue
        if e["success"] < expert_min:
            reasons[task] = f"expert unreliable: {e['success']:.0%} of {e['starts']} starts (< {expert_min:.0%})"
            continue
        mine, base = bc(task, pvr), bc(task, floor_pvr)
        if mine is None or base is None:
            pending.append(task)
            continue
        if mine["keep_rate"] < keep_min:
            reasons[task] = f"demo keep rate {mine['keep_rate']:.0%} (< {keep_min:.0%})"
            continue
        succ = [bool(s) for s in mine["per_episode"]]
        n, k = len(succ), sum(succ)
        if k <= floor * n:
            reasons[task] = f"default PVR at the floor: {k}/{n}"
            continue
        if k >= ceiling * n:
            reasons[task] = f"default PVR at the ceiling: {k}/{n}"
            continue
        if mine["episode_seeds"] != base["episode_seeds"]:
            raise ValueError(f"{task}: the default PVR and its floor were evaluated on different starts")
        floor_succ = [bool(s) for s in base["per_episode"]]
        wins = sum(a and not b for a, b in zip(succ, floor_succ, strict=True))
        losses = sum(b and not a for a, b in zip(succ, floor_succ, strict=True))
        p = sign_test_p(wins, losses)
        if p > alpha:
            reasons[task] = f"not above its random floor: {k}/{n} vs {sum(floor_succ)}/{n} (sign test p = {p:.2f})"
            continue
        pool.append(task)
    return Pool(pool, reasons, pending)


def format_pool(pool: Pool) -> list[str]:
    """The pool and each left-out task's reason, as Markdown lines."""
    lines = [f"pool ({len(pool.tasks)} tasks): {', '.join(pool.tasks) or 'none yet'}"]
    lines += [f"- {task}: {why}" for task, why in pool.reasons.items()]
    if pool.pending:
        lines.append(f"not surveyed yet ({len(pool.pending)}): {', '.join(pool.pending)}")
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
