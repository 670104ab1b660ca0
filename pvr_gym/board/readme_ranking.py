"""The README's "which PVR is better" block, written by ``pvr-gym leaderboard build`` from the board's
ranking of the ``rank`` suite, so the README never quotes a number the board does not hold.

The block sits between two markers in the README; ``build --check`` fails when it is stale.

Examples:
    >>> text = readme_with_ranking(Path("README.md").read_text(), rankings_by_suite(documents))
"""

from __future__ import annotations

from typing import Any

from pvr_gym.bench.markdown import with_block
from pvr_gym.board.files import md_cell

START = "<!-- rank-table: written by `pvr-gym leaderboard build` -->\n"
END = "\n<!-- /rank-table -->"
SUITE = "rank"


def _pct(ci) -> str:
    return f"{100 * ci[0]:.1f}% [{100 * ci[1]:.1f}, {100 * ci[2]:.1f}]"


def _pts(ci) -> str:
    return f"{100 * ci[0]:+.1f} [{100 * ci[1]:+.1f}, {100 * ci[2]:+.1f}]"


def _is_floor(name: str) -> bool:
    from pvr_gym import encoders

    try:
        return encoders.get_spec(name).random_weights
    except ValueError:  # a plugin PVR no longer installed: its row still renders, as not a floor
        return name.startswith("random-")


def pick(rankings: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The ranking the README shows: the ``rank`` suite's current version when it has three PVRs, else its
    newest ranked version (then retired, and the block says so)."""
    ranked = [r for r in rankings if r["suite"].rsplit(" v", 1)[0] == SUITE]
    if not ranked:
        return None
    return max(ranked, key=lambda r: (r.get("current") is None, int(r["suite"].rsplit(" v", 1)[1])))


def render_block(rankings: list[dict[str, Any]]) -> str:
    """The block's Markdown: the PVRs with both sets of group letters and their success, then each pair
    of pretrained PVRs (pooled) read across tasks and on these tasks, and the between-task SD."""
    ranking = pick(rankings)
    if ranking is None:
        return "No `rank` suite version has three PVRs yet."
    conds = ranking["conditions"]
    rows = ranking["rows"]
    across = all("letters_across_tasks" in r for r in rows)
    head = "| PVR | " + ("groups across tasks | " if across else "") + "groups on these tasks | pooled success |"
    head += " clean |" + (" perturbed |" if "perturbed" in conds else "")
    lines = [
        f"`{ranking['suite']}`, `{ranking['method']}`, {rows[0]['episodes']} paired episodes per PVR"
        + (f" (retired: v{ranking['current']} is current and has fewer than three PVRs)" if ranking["current"] else "")
        + ":",
        "",
        head,
        "|---|" + ("---|" if across else "") + "---|---:|---:|" + ("---:|" if "perturbed" in conds else ""),
    ]
    for r in rows:
        name = md_cell(r["pvr"]) + (" (floor)" if _is_floor(r["pvr"]) else "")
        cells = [name, *([r["letters_across_tasks"]] if across else []), r["letters"], _pct(r["all"])]
        cells += [f"{100 * r['clean'][0]:.1f}%"] + ([f"{100 * r['perturbed'][0]:.1f}%"] if "perturbed" in conds else [])
        lines.append("| " + " | ".join(cells) + " |")
    pairs = [d for d in ranking["pairs"] if d["condition"] == "all" and not (_is_floor(d["a"]) or _is_floor(d["b"]))]
    if pairs:
        lines += [
            "",
            "| pretrained pair (pooled) | A - B across tasks | A - B on these tasks | tasks A / B ahead | between-task SD |",
            "|---|---:|---:|---:|---:|",
        ]
        for d in pairs:
            x = d.get("across_tasks")
            a_b = f"{md_cell(d['a'])} - {md_cell(d['b'])}"
            on = _pts(d["mean_diff"]) + (" **resolved**" if d["resolved"] else "")
            if x is None:
                lines.append(f"| {a_b} | - (one task) | {on} | - | - |")
                continue
            sd = x["between_task_sd"]
            lines.append(
                f"| {a_b} | {_pts(x['mean_diff'])}{' **resolved**' if x['resolved'] else ''} | {on} | "
                f"{x['wins']['a']} / {x['wins']['b']} | "
                + (f"{100 * sd[0]:.1f} [{100 * sd[1]:.1f}, {100 * sd[2]:.1f}]" if sd else "-")
                + " |"
            )
    return "\n".join(lines)


def readme_with_ranking(readme: str, rankings: list[dict[str, Any]]) -> str | None:
    """``readme`` with its rank-table block rewritten; None when the README has no such block."""
    if START not in readme or END not in readme:
        return None
    return with_block(readme, START, END, render_block(rankings))
