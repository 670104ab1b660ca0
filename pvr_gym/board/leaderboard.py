"""The leaderboard: validate submissions (:mod:`~pvr_gym.board.validate`), compute their rows
(:mod:`~pvr_gym.board.rows`), render the pages (:mod:`~pvr_gym.board.render`) and :func:`build` them.

Examples:
    >>> validate("results/quick-efficientnet-lite2/summary.json")    # [] when valid
    >>> submit("results/quick-efficientnet-lite2/summary.json")      # -> leaderboard/submissions/...
    >>> build(check=True)                                            # the pages are current
"""

from __future__ import annotations

from pathlib import Path

from pvr_gym.atomic import atomic_write_text
from pvr_gym.board.files import ROOT, data_file, verifications_file
from pvr_gym.board.readme_ranking import readme_with_ranking
from pvr_gym.board.render import load_paper_reported, render_html, render_markdown
from pvr_gym.board.rows import board_rows, is_refuted, pvr_pairs
from pvr_gym.board.validate import SubmissionError, load_submissions, row_key, submit, validate

__all__ = ["SubmissionError", "build", "leaderboard_dir", "load_submissions", "row_key", "submit", "validate"]


def leaderboard_dir() -> Path:
    return ROOT


def build(root: Path | None = None, check: bool = False) -> list[Path]:
    """Write ``README.md``, ``forest.svg``, a per-task forest per ranked suite version
    (``forest-tasks-<suite>-v<N>.svg``), the project README's rank-table block (when it has one) and the
    HTML page ``index.html`` from the submissions; with
    ``check``, only verify that the committed files are current and that the page renders.

    ``index.html`` is generated, never committed: its one source is the template
    ``pvr_gym/board/board.html`` filled from the same rows."""
    root = root or ROOT
    paper = load_paper_reported(data_file("paper_reported.json"))
    submissions = load_submissions(root)
    rows = board_rows(submissions)
    from pvr_gym.bench.forest import forest_svg, task_forest_name, task_forest_svg
    from pvr_gym.bench.ranking import rankings_by_suite

    refuted = {r["file"] for r in rows if is_refuted(r)}
    pairs = pvr_pairs(submissions, refuted=refuted)
    rankings = rankings_by_suite([data for path, data in submissions if path.name not in refuted])
    forest = forest_svg(pairs)
    committed = {root / "README.md": render_markdown(rows, paper, pairs, rankings), root / "forest.svg": forest}
    readme = root.parent / "README.md"  # the project's README, when its rank-table block is there
    text = readme_with_ranking(readme.read_text(), rankings) if readme.exists() else None
    if text is not None:
        committed[readme] = text
    for ranking in rankings:  # one per-task forest per suite version with tasks to compare across
        if any(d.get("across_tasks") for d in ranking["pairs"]):
            committed[root / task_forest_name(ranking["suite"])] = task_forest_svg(ranking)
    page = {root / "index.html": render_html(rows, paper, rankings, forest)}
    if check:
        problems = [
            f"{verifications_file(Path(r['file']).stem, root)}: stale, {r['stale']} (or remove the record: the row "
            "then shows as not verified)"
            for r in rows
            if r["stale"]
        ]
        problems += [
            f"{p} is out of date; run `pvr-gym leaderboard build`"
            for p, text in committed.items()
            if not p.exists() or p.read_text() != text
        ]
        if problems:
            raise SubmissionError(root, problems)
        return list(committed)
    outputs = {**committed, **page}
    for p, text in outputs.items():
        atomic_write_text(p, text)
    return list(outputs)
