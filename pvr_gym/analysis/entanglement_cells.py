"""Temporal entanglement against success over (PVR, task) cells: the Temporal Trap's claim, tested across tasks.

"The Temporal Trap" (arXiv 2502.03270) claims that the more temporally entangled a PVR's features are, the
worse a policy on them does. One task and a handful of PVRs cannot resolve that (``probe_success``). Here
each cell is one (PVR, task): its probe score on that task's expert demos (:func:`~pvr_gym.analysis.probe.
probe_scores`, no rollouts) and its policy's success there (the task survey's dev starts, or a suite's test
starts). Three views, because tasks differ in difficulty far more than PVRs do:

* **over all cells**: Spearman's rho, with a bootstrap interval that resamples *tasks* (a task's cells move
  together: they share demos and difficulty);
* **within each PVR**, across tasks: does a task where this PVR is more entangled get less success?
* **within each task**, across PVRs: the mean over tasks of the within-task rho (with two PVRs a task, the
  sign agreement: +1 when the less entangled PVR succeeds more), with a task bootstrap; ties in success
  carry no information and tasks where every PVR ties are left out and counted.

The claim predicts negative values for ``nn_phase_error`` (higher = more entangled).

Examples:
    >>> cells = [Cell("A", "lite2", 0.10, 0.8), Cell("A", "random", 0.25, 0.1), ...]
    >>> summary = correlations(cells, score="nn_phase_error")
    >>> summary["all"]["rho"], summary["all"]["interval"]
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np


def spearman(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Spearman's rho (average ranks for ties); None for fewer than 3 points or no spread (as
    :func:`pvr_gym.analysis.probe_success.spearman`, without scipy's per-call overhead: the bootstrap calls
    it thousands of times)."""
    from scipy.stats import rankdata

    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return None
    return float(np.corrcoef(rankdata(x), rankdata(y))[0, 1])


@dataclasses.dataclass(frozen=True)
class Cell:
    task: str
    pvr: str
    score: float  # the probe score (nn_phase_error: higher = more entangled)
    success: float  # the policy's success share on this task
    episodes: int = 0  # how many episodes the success rests on


def _by_task(cells: Sequence[Cell]) -> dict[str, list[Cell]]:
    out: dict[str, list[Cell]] = defaultdict(list)
    for c in cells:
        out[c.task].append(c)
    return dict(out)


def _all_rho(groups: list[list[Cell]]) -> float | None:
    flat = [c for g in groups for c in g]
    return spearman([c.score for c in flat], [c.success for c in flat])


def _task_rho(group: list[Cell]) -> float | None:
    """A task's rho over its PVRs; with two, the sign agreement (+1 / -1, None when either is tied)."""
    if len(group) == 2:
        a, b = group
        sign = np.sign((a.score - b.score) * (a.success - b.success))
        return None if sign == 0 else float(sign)
    return spearman([c.score for c in group], [c.success for c in group])


def _within_task(groups: list[list[Cell]]) -> float | None:
    """Mean within-task rho over tasks whose success is not all tied (None if there is none)."""
    rhos = [r for r in (_task_rho(g) for g in groups) if r is not None]
    return float(np.mean(rhos)) if rhos else None


def _interval(stat, groups: list[list[Cell]], reps: int, rng: np.random.Generator) -> tuple[float, float] | None:
    """Percentile interval of ``stat`` over bootstrap resamples of the tasks."""
    values = []
    for _ in range(reps):
        pick = rng.integers(0, len(groups), len(groups))
        v = stat([groups[i] for i in pick])
        if v is not None:
            values.append(v)
    if len(values) < reps // 2:
        return None
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def correlations(cells: Sequence[Cell], reps: int = 2000, seed: int = 0) -> dict[str, Any]:
    """Spearman's rho of score against success over all cells, within each PVR and within tasks, each with
    a 95% task-bootstrap interval (see the module docstring).

    >>> cells = [Cell(t, p, s, 1 - s) for t in "ABCD" for p, s in (("x", 0.1), ("y", 0.3))]
    >>> correlations(cells, reps=200)["within_task"]["rho"]
    -1.0
    """
    rng = np.random.default_rng(seed)
    by_task = _by_task(cells)
    groups = list(by_task.values())
    informative = [g for g in groups if len({c.success for c in g}) > 1]
    out: dict[str, Any] = {
        "cells": len(cells),
        "tasks": len(groups),
        "pvrs": sorted({c.pvr for c in cells}),
        "all": {"rho": _all_rho(groups), "interval": _interval(_all_rho, groups, reps, rng), "n": len(cells)},
        "within_task": {
            "rho": _within_task(informative),
            "interval": _interval(_within_task, informative, reps, rng) if informative else None,
            "tasks": len(informative),
            "tied_tasks": len(groups) - len(informative),
        },
        "within_pvr": {},
    }
    for pvr in out["pvrs"]:
        mine = [[c for c in g if c.pvr == pvr] for g in groups]
        mine = [g for g in mine if g]
        out["within_pvr"][pvr] = {
            "rho": _all_rho(mine),
            "interval": _interval(_all_rho, mine, reps, rng),
            "tasks": len(mine),
        }
    return out


def format_summary(summary: dict[str, Any], score: str, where: str) -> list[str]:
    """Markdown lines: the three views with their intervals and counts."""

    def show(entry: dict[str, Any]) -> str:
        rho, iv = entry["rho"], entry["interval"]
        if rho is None:
            return "-"
        return f"{rho:+.2f}" + ("" if iv is None else f" [{iv[0]:+.2f}, {iv[1]:+.2f}]")

    few = summary["tasks"] < 5
    lines = [
        f"Spearman's rho of {score} against success ({where}; 95% intervals resample tasks"
        + (f"; with {summary['tasks']} tasks they are not meaningful" if few else "")
        + "):",
        "",
        "| view | rho [95% CI] | rests on |",
        "|---|---:|---|",
        f"| all cells | {show(summary['all'])} | {summary['cells']} cells, {summary['tasks']} tasks |",
        f"| within task (mean over tasks) | {show(summary['within_task'])} | {summary['within_task']['tasks']} tasks "
        f"({summary['within_task']['tied_tasks']} with every PVR tied left out) |",
    ]
    for pvr, entry in summary["within_pvr"].items():
        lines.append(f"| within {pvr}, across tasks | {show(entry)} | {entry['tasks']} tasks |")
    return lines


def plot(panels: dict[str, Sequence[Cell]], path, score_label: str = "NN phase error (entanglement)"):
    """One scatter per source of cells: score against success, a colour per PVR, a grey line joining each
    task's cells (the within-task view)."""
    import matplotlib

    matplotlib.use("Agg")

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(6.0 * len(panels), 4.6), squeeze=False)
    for ax, (title, cells) in zip(axes[0], panels.items(), strict=True):
        for group in _by_task(cells).values():
            g = sorted(group, key=lambda c: c.score)
            ax.plot([c.score for c in g], [100 * c.success for c in g], color="0.85", lw=0.8, zorder=1)
        for i, pvr in enumerate(sorted({c.pvr for c in cells})):
            mine = [c for c in cells if c.pvr == pvr]
            ax.scatter(
                [c.score for c in mine], [100 * c.success for c in mine], s=18, label=pvr, zorder=2, color=f"C{i}"
            )
        ax.set_xlabel(score_label)
        ax.set_ylabel("success (%)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    from pvr_gym.figures import save_figure

    return save_figure(fig, path)
