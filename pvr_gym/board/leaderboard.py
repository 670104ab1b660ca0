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
from pvr_gym.board.render import load_paper_reported, render_html, render_markdown
from pvr_gym.board.rows import board_rows, is_refuted, pvr_pairs
from pvr_gym.board.validate import SubmissionError, load_submissions, row_key, submit, validate

__all__ = ["SubmissionError", "build", "leaderboard_dir", "load_submissions", "row_key", "submit", "validate"]


def leaderboard_dir() -> Path:
    return ROOT


def build(root: Path | None = None, check: bool = False) -> list[Path]:
    """Write ``README.md`` and ``index.html`` from the submissions; with ``check``, only verify they are current."""
    root = root or ROOT
    paper = load_paper_reported(data_file("paper_reported.json"))
    submissions = load_submissions(root)
    rows = board_rows(submissions)
    from pvr_gym.bench.forest import forest_svg
    from pvr_gym.bench.ranking import rankings_by_suite

    refuted = {r["file"] for r in rows if is_refuted(r)}
    pairs = pvr_pairs(submissions, refuted=refuted)
    rankings = rankings_by_suite([data for path, data in submissions if path.name not in refuted])
    forest = forest_svg(pairs)
    outputs = {
        root / "README.md": render_markdown(rows, paper, pairs, rankings),
        root / "index.html": render_html(rows, paper, rankings, forest),
        root / "forest.svg": forest,
    }
    if check:
        problems = [
            f"{verifications_file(Path(r['file']).stem, root)}: stale, {r['stale']} (or remove the record: the row "
            "then shows as not verified)"
            for r in rows
            if r["stale"]
        ]
        problems += [
            f"{p} is out of date; run `pvr-gym leaderboard build`"
            for p, text in outputs.items()
            if not p.exists() or p.read_text() != text
        ]
        if problems:
            raise SubmissionError(root, problems)
        return list(outputs)
    for p, text in outputs.items():
        atomic_write_text(p, text)
    return list(outputs)
