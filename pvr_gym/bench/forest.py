"""A forest plot of paired PVR differences as plain SVG (no plotting library: the same rows always give
the same bytes, so ``leaderboard build --check`` can compare it).

Examples:
    >>> svg = forest_svg(pairs_by_suite(submissions))    # rows: PVR minus reference, per condition
    >>> Path("leaderboard/forest.svg").write_text(svg)
"""

from __future__ import annotations

from html import escape
from typing import Any

WIDTH, LABEL_W, ROW_H, TOP, BOTTOM = 860, 430, 18, 34, 40
RESOLVED, UNRESOLVED = "#1f6fb4", "#999999"


def _frame(title: str, height: int, bottom: float, x) -> list[str]:
    """The SVG's opening, background, title and the -100..+100 point axis (gridlines and labels)."""
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" '
        f'viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="11">',
        f'<rect width="{WIDTH}" height="{height}" fill="white"/>',
        f'<text x="{WIDTH / 2:.0f}" y="18" text-anchor="middle" font-size="13">{escape(title)}</text>',
    ]
    for tick in range(-100, 101, 25):
        parts.append(
            f'<line x1="{x(tick):.1f}" y1="{TOP - 4}" x2="{x(tick):.1f}" y2="{bottom}" '
            f'stroke="{"#333" if tick == 0 else "#e4e4e4"}" stroke-width="{1.2 if tick == 0 else 1}"/>'
        )
        parts.append(f'<text x="{x(tick):.1f}" y="{bottom + 14}" text-anchor="middle">{tick:+d}</text>')
    return parts


def forest_svg(
    pairs: list[dict[str, Any]], title: str = "PVR minus reference (points of success, 95% interval)"
) -> str:
    """Rows of :func:`~pvr_gym.bench.compare_pvrs.pairs_by_suite` (``suite``, ``pvr``, ``reference``,
    ``condition``, ``mean_diff``, ``resolved``) drawn as estimate dots with interval bars on a -100..+100
    point axis; resolved rows (interval excludes 0) in blue, the others grey."""
    height = TOP + ROW_H * max(len(pairs), 1) + BOTTOM
    plot_w = WIDTH - LABEL_W - 20

    def x(points: float) -> float:
        return LABEL_W + (points + 100) / 200 * plot_w

    bottom = TOP + ROW_H * max(len(pairs), 1)
    parts = _frame(title, height, bottom, x)
    parts.append(
        f'<text x="{x(0):.1f}" y="{bottom + 30}" text-anchor="middle">difference (points); '
        "blue: resolved (interval excludes 0), grey: not resolved</text>"
    )
    if not pairs:
        parts.append(f'<text x="{LABEL_W}" y="{TOP + 12}">no paired PVR rows yet</text>')
    for i, d in enumerate(pairs):
        y = TOP + ROW_H * i + ROW_H / 2
        est, lo, hi = (100 * v for v in d["mean_diff"])
        color = RESOLVED if d["resolved"] else UNRESOLVED
        label = f"{d['suite']}: {d['pvr']} - {d['reference']}, {d['condition']}"
        parts += [
            f'<text x="{LABEL_W - 8}" y="{y + 4:.1f}" text-anchor="end">{escape(label)}</text>',
            f'<line x1="{x(lo):.1f}" y1="{y:.1f}" x2="{x(hi):.1f}" y2="{y:.1f}" stroke="{color}" stroke-width="2"/>',
            f'<circle cx="{x(est):.1f}" cy="{y:.1f}" r="3.5" fill="{color}"><title>{escape(label)}: '
            f"{est:+.1f} [{lo:+.1f}, {hi:+.1f}]</title></circle>",
        ]
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


TASK_DOT = "#d08a1a"


def task_forest_svg(ranking: dict[str, Any], condition: str = "all") -> str:
    """The per-task forest of one suite version's ranking (:func:`~pvr_gym.bench.ranking.rank_pvrs` with
    ``suite``): a row per pair of PVRs on ``condition``, each task's paired difference as a small orange
    dot (hover names the task), and the across-task mean with its interval (tasks as a sample) as a bar:
    blue when it excludes 0. A ranking that holds across tasks shows the dots on one side of 0; one that is
    task-specific shows them spread over both.

    Examples:
        >>> svg = task_forest_svg(rankings_by_suite(submissions)[0])
        >>> Path("leaderboard/forest-tasks-rank-v2.svg").write_text(svg)
    """
    pairs = [d for d in ranking["pairs"] if d["condition"] == condition and d.get("across_tasks")]
    height = TOP + ROW_H * max(len(pairs), 1) + BOTTOM + 14
    plot_w = WIDTH - LABEL_W - 20

    def x(points: float) -> float:
        return LABEL_W + (max(-100.0, min(100.0, points)) + 100) / 200 * plot_w

    title = f"{ranking['suite']} ({ranking['method']}, {condition if condition != 'all' else 'pooled'}): A - B per task"
    bottom = TOP + ROW_H * max(len(pairs), 1)
    parts = _frame(title, height, bottom, x)
    parts += [
        f'<text x="{x(0):.1f}" y="{bottom + 30}" text-anchor="middle">difference (points); orange: one task; '
        "bar: across tasks (t interval over tasks),</text>",
        f'<text x="{x(0):.1f}" y="{bottom + 44}" text-anchor="middle">blue when it excludes 0, grey when not; '
        "label: tasks A / B ahead, between-task SD</text>",
    ]
    if not pairs:
        parts.append(f'<text x="{LABEL_W}" y="{TOP + 12}">no pair with two tasks or more</text>')
    for i, d in enumerate(pairs):
        y = TOP + ROW_H * i + ROW_H / 2
        xt = d["across_tasks"]
        est, lo, hi = (100 * v for v in xt["mean_diff"])
        color = RESOLVED if xt["resolved"] else UNRESOLVED
        sd = xt["between_task_sd"]
        label = f"{d['a']} - {d['b']} ({xt['wins']['a']} / {xt['wins']['b']}" + (
            f", SD {100 * sd[0]:.1f})" if sd else ")"
        )
        parts.append(f'<text x="{LABEL_W - 8}" y="{y + 4:.1f}" text-anchor="end">{escape(label)}</text>')
        parts.append(
            f'<line x1="{x(lo):.1f}" y1="{y:.1f}" x2="{x(hi):.1f}" y2="{y:.1f}" stroke="{color}" stroke-width="3" '
            'stroke-opacity="0.8"/>'
        )
        for task, diff in sorted(xt["per_task"].items()):
            parts.append(
                f'<circle cx="{x(100 * diff):.1f}" cy="{y:.1f}" r="2.2" fill="{TASK_DOT}" fill-opacity="0.6">'
                f"<title>{escape(task)}: {100 * diff:+.1f}</title></circle>"
            )
        parts += [
            f'<circle cx="{x(est):.1f}" cy="{y:.1f}" r="3.5" fill="{color}"><title>{escape(d["a"])} - '
            f"{escape(d['b'])} across tasks: {est:+.1f} [{lo:+.1f}, {hi:+.1f}]</title></circle>",
        ]
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def task_forest_name(suite: str) -> str:
    """The board's file name for a suite version's per-task forest: ``"rank v2"`` -> ``forest-tasks-rank-v2.svg``."""
    return "forest-tasks-" + "-".join(suite.split()) + ".svg"
