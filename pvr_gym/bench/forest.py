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

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" '
        f'viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="11">',
        f'<rect width="{WIDTH}" height="{height}" fill="white"/>',
        f'<text x="{WIDTH / 2:.0f}" y="18" text-anchor="middle" font-size="13">{escape(title)}</text>',
    ]
    bottom = TOP + ROW_H * max(len(pairs), 1)
    for tick in range(-100, 101, 25):
        parts.append(
            f'<line x1="{x(tick):.1f}" y1="{TOP - 4}" x2="{x(tick):.1f}" y2="{bottom}" '
            f'stroke="{"#333" if tick == 0 else "#e4e4e4"}" stroke-width="{1.2 if tick == 0 else 1}"/>'
        )
        parts.append(f'<text x="{x(tick):.1f}" y="{bottom + 14}" text-anchor="middle">{tick:+d}</text>')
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
