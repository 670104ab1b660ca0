"""Power of an across-task comparison: how many tasks, and how many paired starts per task, a suite needs
for its across-task interval to exclude 0, by simulation.

A suite whose tasks are a sample makes a claim about tasks, so two sources of spread count: each task's
true difference ``delta_t`` varies around the across-task difference ``d`` with the *between-task SD*
``sd_b``, and each task's measured difference has its sampling noise (``n`` paired starts with discordance
``q``, as in :mod:`pvr_gym.bench.power`). One simulated suite draws ``delta_t ~ N(d, sd_b^2)`` for each of
``T`` tasks, then each task's paired outcomes (+1 with probability ``(q + delta_t) / 2``, -1 with
``(q - delta_t) / 2``, else 0), then the across-task interval of the per-task means. Power is the share
of simulated suites whose interval excludes 0.

The interval is Student's t over tasks (``interval="t"``), the one
:meth:`~pvr_gym.bench.stats.ScoreTable.across_tasks` reports. The percentile bootstrap over tasks
(``interval="bootstrap"``) is too narrow with few tasks: at d = 0 (between-task SD 11 points, q 0.4,
36 starts per task, 4,000 suites) it excluded 0 in 22% of suites with 3 tasks, 13.5% with 6, 9.9% with 10
and 8.2% with 16, against the nominal 5%; the t interval keeps 5% (``tests/test_task_power.py``).

Examples:
    >>> r = simulate_power(tasks=12, pairs_per_task=36, q=0.4, d=0.10, between_sd=0.11, sims=400)
    >>> 0.0 <= r["power"] <= 1.0
    True
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np


def t_interval(per_task: np.ndarray, alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Student's t interval of the mean over the last axis (tasks): ``mean +- t_{T-1} sd / sqrt(T)``."""
    from scipy.stats import t as student_t

    T = per_task.shape[-1]
    mean = per_task.mean(-1)
    half = student_t.ppf(1 - alpha / 2, T - 1) * per_task.std(-1, ddof=1) / math.sqrt(T)
    return mean - half, mean + half


def _check(tasks: int, pairs_per_task: int, q: float, d: float, between_sd: float) -> None:
    if tasks < 2:
        raise ValueError(f"an across-task interval needs at least 2 tasks, got {tasks!r}")
    if pairs_per_task < 1:
        raise ValueError(f"pairs per task must be at least 1, got {pairs_per_task!r}")
    if not (0.0 < q <= 1.0) or math.isnan(q):
        raise ValueError(f"discordance q must be in (0, 1], got {q!r}")
    if not (abs(d) < q) or math.isnan(d):
        raise ValueError(f"difference d must satisfy |d| < q = {q} (each task's discordant starts carry it), got {d!r}")
    if not (0.0 <= between_sd <= 1.0) or math.isnan(between_sd):
        raise ValueError(f"between-task SD must be in [0, 1] (0.11 = 11 points), got {between_sd!r}")


def simulate_power(
    tasks: int,
    pairs_per_task: int,
    q: float,
    d: float,
    between_sd: float,
    alpha: float = 0.05,
    sims: int = 2000,
    boots: int = 500,
    seed: int = 0,
    interval: str = "t",
) -> dict[str, Any]:
    """Power and mean half-width of the across-task interval for ``tasks`` x ``pairs_per_task`` paired
    episodes (see the module docstring for the model). A task's true difference is clipped to ``(-q, q)``.
    """
    _check(tasks, pairs_per_task, q, d, between_sd)
    rng = np.random.default_rng(seed)
    delta = np.clip(d + between_sd * rng.standard_normal((sims, tasks)), -0.999 * q, 0.999 * q)
    p_plus, p_minus = (q + delta) / 2, (q - delta) / 2
    plus = rng.binomial(pairs_per_task, p_plus)
    minus = rng.binomial(pairs_per_task - plus, np.clip(p_minus / (1 - p_plus), 0, 1))
    per_task = (plus - minus) / pairs_per_task  # [sims, tasks]
    if interval == "t":
        lo, hi = t_interval(per_task, alpha)
    elif interval == "bootstrap":
        idx = rng.integers(tasks, size=(sims, boots, tasks))
        means = per_task[np.arange(sims)[:, None, None], idx].mean(-1)  # [sims, boots]
        lo, hi = np.percentile(means, [100 * alpha / 2, 100 * (1 - alpha / 2)], axis=1)
    else:
        raise ValueError(f"unknown interval {interval!r}; valid: t, bootstrap")
    return {
        "tasks": tasks,
        "pairs_per_task": pairs_per_task,
        "episodes": tasks * pairs_per_task,
        "power": float(np.mean((lo > 0) | (hi < 0))),
        "half_width": float(np.mean((hi - lo) / 2)),
    }


def format_grid(
    tasks: Iterable[int],
    pairs: Iterable[int],
    q: float,
    d: float,
    between_sd: float,
    alpha: float = 0.05,
    sims: int = 2000,
    seconds_per_task: float | None = None,
    seconds_per_episode: float | None = None,
) -> list[str]:
    """A markdown table: one row per (tasks, pairs per task), with the power, the mean half-width and, when
    both costs are given, the minutes per PVR (``tasks * (seconds_per_task + pairs * seconds_per_episode)``)."""
    cost = seconds_per_task is not None and seconds_per_episode is not None
    lines = [
        f"Across-task power at d = {100 * d:g} points, between-task SD {100 * between_sd:g} points, discordance "
        f"q = {q:g}, alpha = {alpha:g} ({sims} simulated suites each):",
        "",
        "| tasks | paired starts per task | episodes per PVR | power | 95% half-width (points) |"
        + (" minutes per PVR |" if cost else ""),
        "|---:|---:|---:|---:|---:|" + ("---:|" if cost else ""),
    ]
    for t in tasks:
        for n in pairs:
            r = simulate_power(t, n, q, d, between_sd, alpha=alpha, sims=sims)
            row = f"| {t} | {n} | {r['episodes']} | {100 * r['power']:.0f}% | +-{100 * r['half_width']:.1f} |"
            if cost:
                row += f" {t * (seconds_per_task + n * seconds_per_episode) / 60:.0f} |"  # type: ignore[operator]
            lines.append(row)
    return lines
