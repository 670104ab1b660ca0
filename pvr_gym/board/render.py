"""The board's pages: Markdown (``leaderboard/README.md``) and a sortable HTML table
(``leaderboard/index.html``, generated from the one template ``board.html``, never committed), every string escaped; and the paper's reported numbers, checked before
they are rendered.

Example:
    >>> text = render_markdown(rows, load_paper_reported(data_file("paper_reported.json")), pairs, rankings)
"""

from __future__ import annotations

import html
import json
import math
import string
from importlib import resources
from pathlib import Path
from typing import Any

from pvr_gym.bench.forest import task_forest_name
from pvr_gym.board.files import md_cell
from pvr_gym.board.rows import is_refuted
from pvr_gym.board.validate import SubmissionError


def _verified(row: dict[str, Any]) -> str:
    """How the submission was verified: outcome, sample, date, machine kind, the record's nonce."""
    v = row["verification"]
    if not v:
        return "not verified (its record is stale)" if row.get("stale") else "not verified"
    from pvr_gym.bench.machine import describe

    m = v["machine"]
    return (
        f"{v['verdict']}: {len(v['jobs'])} job(s), {v['episodes']} episodes, {v['date'][:10]}, "
        f"{m.get('cpus', '?')}-core {describe(m, short=True)}, nonce {v['nonce'][:8]}"
    )


def _pct(ci) -> str:
    return "-" if ci is None else f"{100 * ci[0]:.1f}% [{100 * ci[1]:.1f}, {100 * ci[2]:.1f}]"


_md = md_cell


def _points(ci) -> str:
    return f"{100 * ci[0]:+.1f} [{100 * ci[1]:+.1f}, {100 * ci[2]:+.1f}]"


CONDITION_LABELS = {"all": "pooled (every condition)", "clean": "clean", "perturbed": "perturbed"}


def render_rankings_markdown(rankings: list[dict[str, Any]]) -> list[str]:
    """The board's ranking section: per suite version with three PVRs or more, the PVRs by pooled success
    with group letters, and every pair's difference with its verdict."""
    lines = [
        "## Ranking",
        "",
        "Per suite version, the PVRs ordered by pooled success of the compared method (every condition of the",
        "suite, clean and perturbed, on the same episodes). PVRs that share a letter are **not told apart**, two",
        "that share none are (Piepho's compact letter display; 95% per pair, hierarchical bootstrap, not",
        "corrected for the number of pairs). A pair is *resolved* only when its interval excludes 0. The first",
        "letters and the first interval are **on these tasks** (tasks fixed, seeds and starts resampled): a claim",
        "about the suite's tasks. *Across tasks* (the second letters and interval) treats the tasks as a sample,",
        "a claim about tasks like them: Student's t over the per-task differences (a percentile bootstrap over so",
        "few tasks is too narrow: it excluded 0 in 22% of simulated 3-task suites with no true difference). With",
        "3 tasks (t = 4.30) it is wide by design.",
        "The between-task SD is how much the difference moves from task to task (net of sampling noise).",
        "",
    ]
    if not rankings:
        return [*lines, "No suite version has three PVRs yet.", ""]
    for ranking in rankings:
        conds = ranking["conditions"]
        has_across_letters = all("letters_across_tasks" in r for r in ranking["rows"])
        name = ranking["suite"].rsplit(" v", 1)[0]
        retired = (
            [f"Retired: `{_md(name)}` v{ranking['current']} is the current version; these rows still validate.", ""]
            if ranking.get("current")
            else []
        )
        lines += [
            f"### {_md(ranking['suite'])} ({_md(ranking['method'])})",
            "",
            *retired,
            "| rank | PVR | groups on these tasks | "
            + ("groups across tasks | " if has_across_letters else "")
            + " | ".join(CONDITION_LABELS.get(c, c) for c in conds)
            + " | episodes |",
            "|---:|---|---|" + ("---|" if has_across_letters else "") + "---:|" * len(conds) + "---:|",
        ]
        for i, r in enumerate(ranking["rows"], 1):
            lines.append(
                f"| {i} | {_md(r['pvr'])} | {r['letters']} | "
                + (f"{r['letters_across_tasks']} | " if has_across_letters else "")
                + " | ".join(_pct(r[c]) for c in conds)
                + f" | {r['episodes']} |"
            )
        if any(d.get("across_tasks") for d in ranking["pairs"]):
            lines += [
                "",
                f"Per-task forest, pooled: each orange dot is one task's A - B, the bar the across-task interval "
                f"([{task_forest_name(ranking['suite'])}]({task_forest_name(ranking['suite'])})).",
                "",
                f"![{_md(ranking['suite'])}: per-task forest]({task_forest_name(ranking['suite'])})",
            ]
        lines += [
            "",
            "| A | B | condition | A - B on these tasks (points) | resolved on these tasks | A - B across tasks "
            "| resolved across tasks | between-task SD | tasks A / B ahead |",
            "|---|---|---|---:|---|---:|---|---:|---:|",
        ]
        for d in ranking["pairs"]:
            x = d.get("across_tasks")
            across = (
                f"{_points(x['mean_diff'])} | {'yes' if x['resolved'] else 'no'} | "
                + (_points(x["between_task_sd"]).replace("+", "") if x["between_task_sd"] else "-")
                + f" | {x['wins']['a']} / {x['wins']['b']}"
                if x
                else "- | - (one task) | - | -"
            )
            lines.append(
                f"| {_md(d['a'])} | {_md(d['b'])} | {CONDITION_LABELS.get(d['condition'], d['condition'])} "
                f"| {_points(d['mean_diff'])} | {'yes' if d['resolved'] else 'no'} | {across} |"
            )
        lines.append("")
    return lines


def te_across_tasks_lines(rows: list[dict]) -> list[str]:
    """The TE gain with tasks as the sample, one line per row that has it (a companion's row repeats its
    base's, so it is left out): the interval is Student's t over the per-task gains."""
    have = [r for r in rows if r.get("te_gain_across_tasks") and not r.get("companion_of")]
    if not have:
        return []
    lines = [
        "",
        "## TE gain across tasks",
        "",
        "`global+te` minus `global`, clean scenes, paired on the same starts. *On these tasks*: tasks fixed "
        "(the column above); *across tasks*: tasks as the sample (Student's t over the per-task gains), a claim "
        "about tasks like these. Between-task SD: the spread of the true per-task gain (sampling noise taken out).",
        "",
        "| PVR | suite | TE gain on these tasks (points) | TE gain across tasks (points) | resolved across tasks "
        "| between-task SD | tasks TE ahead / behind |",
        "|---|---|---:|---:|---|---:|---:|",
    ]
    for r in have:
        x = r["te_gain_across_tasks"]
        lo, hi = x["mean_diff"][1:]
        sd = _points(x["between_task_sd"]).replace("+", "") if x["between_task_sd"] else "-"
        lines.append(
            f"| {_md(r['pvr'])} | {_md(r['suite'])} | {_points(r['te_gain'])} | {_points(x['mean_diff'])} "
            f"| {'yes' if lo > 0 or hi < 0 else 'no'} | {sd} | {x['wins']['a']} / {x['wins']['b']} |"
        )
    return lines


def _ranked(rows: list[dict]) -> list[tuple[str, dict]]:
    """(rank, row) in board order: ranks restart per suite; a refuted row gets ``-``."""
    out, rank, last_suite = [], 0, None
    for r in rows:
        rank = 0 if r["suite"] != last_suite else rank
        last_suite = r["suite"]
        if is_refuted(r) or r.get("companion_of"):
            out.append(("-", r))
        else:
            rank += 1
            out.append((str(rank), r))
    return out


def render_markdown(
    rows: list[dict], paper: dict, pairs: list[dict] | None = None, rankings: list[dict] | None = None
) -> str:
    lines = [
        "# pvr-gym leaderboard",
        "",
        "Built by `pvr-gym leaderboard build` from the validated files in `submissions/`; every number is",
        "recomputed from the per-episode records (95% stratified bootstrap intervals). Do not edit by hand.",
        "Each column names its method. `global+te`: clean scenes, the suite's perturbed scenes, and the drop",
        "(its own clean minus perturbed); TE gain = `global+te` minus `global` (clean, paired); `afa+te`",
        "perturbed, and AFA gain = `afa+te` minus `global+te` (perturbed, paired). `-`: not in the suite.",
        "",
        "Verified: the latest `pvr-gym leaderboard verify` of the file (a rerun of a random sample of its",
        "episodes, drawn from its content and a fresh nonce), and CI reruns a fresh draw of every verified row",
        "at every landing; a refuted submission is listed last and not ranked.",
        "",
        "| rank | PVR | suite | global+te clean | global+te perturbed | global+te drop | TE gain (clean) "
        "| afa+te perturbed | AFA gain (perturbed) | episodes | weights | device, runtime | verified |",
        "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    if not rows:
        lines.append("| - | no submissions yet | | | | | | | | | | | |")
    for rank, r in _ranked(rows):
        lines.append(
            f"| {rank} | {_md(r['pvr'])} | {_md(r['suite'])} | {_pct(r['clean'])} | {_pct(r['perturbed'])} "
            f"| {_pct(r['drop'])} | {_pct(r['te_gain'])} | {_pct(r['afa_perturbed'])} | {_pct(r['afa_gain'])} "
            f"| {r['episodes']} | `{_md(r['weights'])}` | {_md(r['device'])} | {_md(_verified(r))} |"
        )
    factor_rows = [(r, f) for r in rows for f in r["factors"]]
    if factor_rows:
        lines += [
            "",
            "## Per perturbation factor",
            "",
            "Each factor's severities pooled (the suite's conditions named); retained = perturbed / clean success of",
            "the same method; AFA gain = `afa+te` minus `global+te` on the same episodes.",
            "",
            "| PVR | suite | factor (conditions) | global+te | global+te retained | afa+te | AFA gain |",
            "|---|---|---|---:|---:|---:|---:|",
        ]
        for r, f in factor_rows:
            lines.append(
                f"| {_md(r['pvr'])} | {_md(r['suite'])} | {_md(f['factor'])} ({_md(', '.join(f['conditions']))}) | {_pct(f['te'])} "
                f"| {_pct(f['te_retained'])} | {_pct(f['afa'])} | {_pct(f['afa_gain'])} |"
            )
    lines += te_across_tasks_lines(rows)
    lines += ["", *render_rankings_markdown(rankings or [])]
    lines += [
        "## Paired PVR differences",
        "",
        "Each PVR minus its random-weight floor (`random-<pvr>` where the suite has it, else the first",
        "`random-*`) and minus the default (`efficientnet-lite2`), on the same episodes of the same suite",
        "version (`global+te`; perturbed = the suite's perturbed conditions pooled), with the hierarchical",
        "bootstrap; *resolved* = the interval excludes 0. The forest plot (`forest.svg`) draws the same rows.",
        "",
        "![PVR differences, forest plot](forest.svg)",
        "",
    ]
    if pairs:
        from pvr_gym.bench.compare_pvrs import format_pairs

        lines += format_pairs(pairs)
    else:
        lines.append("No suite version has two PVRs with one of them a reference yet.")
    lines += [
        "",
        "## Reported by the paper (not reproduced here)",
        "",
        " ".join(html.escape(paper["note"]).split()),
        "",
        "| PVR | clean, plain | clean, FLARE | clean, TE | perturbed, TE | perturbed, TE + AFA |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for p in paper["rows"]:
        lines.append(f"| {_md(p['pvr'])} | " + " | ".join(f"{p[k]}%" for k in PAPER_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


PAPER_COLUMNS = ("clean_plain", "clean_flare", "clean_te", "perturbed_te", "perturbed_te_afa")


def load_paper_reported(path: Path) -> dict[str, Any]:
    """``paper_reported.json``, checked before any of it is rendered: a note, the five column labels, and
    rows of a PVR name (one line of printable text) with a success rate in [0, 100] per column. Anything
    else is refused, naming the row and field (it is someone's edit, rendered into the board's pages)."""

    where = path.name
    try:
        paper = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SubmissionError(path, [f"{where}: not readable JSON: {exc}"]) from None
    problems = []
    if not isinstance(paper, dict) or set(paper) != {"note", "columns", "rows"}:
        keys = sorted(paper) if isinstance(paper, dict) else type(paper).__name__
        raise SubmissionError(path, [f"{where}: needs exactly the keys note, columns, rows; got {keys}"])
    if not isinstance(paper["note"], str):
        problems.append(f"{where}: note must be text")
    columns = paper["columns"]
    if (
        not isinstance(columns, dict)
        or tuple(columns) != PAPER_COLUMNS
        or not all(isinstance(v, str) for v in columns.values())
    ):
        problems.append(f"{where}: columns must label exactly {', '.join(PAPER_COLUMNS)}, in that order")
    rows = paper["rows"] if isinstance(paper["rows"], list) else []
    if not isinstance(paper["rows"], list):
        problems.append(f"{where}: rows must be a list")
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or set(row) != {"pvr", *PAPER_COLUMNS}:
            problems.append(f"{where}: row {i} needs exactly the keys pvr, {', '.join(PAPER_COLUMNS)}")
            continue
        name = row["pvr"]
        if not isinstance(name, str) or not name.strip() or not name.isprintable() or len(name) > 80:
            problems.append(
                f"{where}: row {i}: pvr must be one line of printable text (<= 80 characters), got {name!r}"
            )
        for k in PAPER_COLUMNS:
            v = row[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 <= v <= 100:
                problems.append(f"{where}: row {i} ({name!r}): {k} must be a success rate in [0, 100], got {v!r}")
    if problems:
        raise SubmissionError(path, problems)
    return paper


def render_rankings_html(rankings: list[dict[str, Any]]) -> str:
    """The ranking tables of :func:`render_rankings_markdown` as HTML."""
    parts = []
    for ranking in rankings:
        conds = ranking["conditions"]
        head = "".join(f"<th>{html.escape(CONDITION_LABELS.get(c, c))}</th>" for c in conds)
        body = "".join(
            f"<tr><td>{i}</td><td>{html.escape(r['pvr'])}</td><td>{html.escape(r['letters'])}</td>"
            + "".join(f"<td>{html.escape(_pct(r[c]))}</td>" for c in conds)
            + f"<td>{r['episodes']}</td></tr>"
            for i, r in enumerate(ranking["rows"], 1)
        )
        parts.append(
            f"<h3>{html.escape(ranking['suite'])} ({html.escape(ranking['method'])})</h3>"
            + (
                f"<p>Retired: {html.escape(ranking['suite'].rsplit(' v', 1)[0])} v{ranking['current']} is the "
                "current version; these rows still validate.</p>"
                if ranking.get("current")
                else ""
            )
            + f'<table class="ranking"><thead><tr><th>rank</th><th>PVR</th><th>groups</th>{head}<th>episodes</th>'
            f"</tr></thead><tbody>{body}</tbody></table>"
            + (
                f'<p><img src="{html.escape(task_forest_name(ranking["suite"]))}" alt="per-task forest of '
                f'{html.escape(ranking["suite"])}"></p>'
                if any(d.get("across_tasks") for d in ranking["pairs"])
                else ""
            )
        )
    return "".join(parts) or "<p>No suite version has three PVRs yet.</p>"


# The page's one template (pvr_gym/board/board.html): its $fields are filled with escaped HTML only.
BOARD_TEMPLATE = string.Template(resources.files("pvr_gym.board").joinpath("board.html").read_text(encoding="utf-8"))


def render_html(rows: list[dict], paper: dict, rankings: list[dict] | None = None, forest: str = "") -> str:
    """The sortable HTML board from :data:`BOARD_TEMPLATE`."""

    def cell(ci):
        if ci is None:
            return '<td data-v="-1">-</td>'
        return f'<td data-v="{ci[0]:.6f}">{html.escape(_pct(ci))}</td>'

    body = []
    for i, (rank, r) in enumerate(_ranked(rows), 1):
        body.append(
            "<tr>"
            f'<td data-v="{i}">{rank}</td><td>{html.escape(r["pvr"])}</td><td>{html.escape(r["suite"])}</td>'
            + cell(r["clean"])
            + cell(r["perturbed"])
            + cell(r["drop"])
            + cell(r["te_gain"])
            + cell(r["afa_perturbed"])
            + cell(r["afa_gain"])
            + f'<td data-v="{r["episodes"]}">{r["episodes"]}</td><td><code>{html.escape(r["weights"])}</code></td>'
            f"<td>{html.escape(r['device'])}</td><td>{html.escape(_verified(r))}</td></tr>"
        )
    paper_rows = "".join(
        f"<tr><td>{html.escape(p['pvr'])}</td>"
        + "".join(f"<td>{html.escape(str(p[k]))}%</td>" for k in PAPER_COLUMNS)
        + "</tr>"
        for p in paper["rows"]
    )
    return BOARD_TEMPLATE.substitute(
        board_rows="".join(body) or '<tr><td colspan="13">no submissions yet</td></tr>',
        rankings=render_rankings_html(rankings or []),
        forest=forest,
        paper_note=html.escape(paper["note"]),
        paper_head="".join(f"<th>{html.escape(v)}</th>" for v in paper["columns"].values()),
        paper_rows=paper_rows,
    )
