"""docs/paper.md: the paper's claims beside the board's rows. Its verdicts are recomputed from the committed
submissions (the page is current), the verdict rule does what its words say, and the README says the same."""

from __future__ import annotations

from pathlib import Path

import pytest

from pvr_gym.board.paper import PAGE, build_paper, page_and_readme_lines, verdict

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("interval", "effect", "word"),
    [
        ((0.10, 0.02, 0.18), 0.08, "replicates"),  # excludes 0 on the paper's side, holds its effect
        ((0.30, 0.20, 0.40), 0.08, "replicates"),  # larger than the paper's, same side: still replicates
        ((-0.05, -0.12, 0.02), 0.08, "contradicts"),  # excludes the paper's +8
        ((-0.20, -0.30, -0.10), 0.08, "contradicts"),  # the other sign, resolved
        ((0.05, -0.02, 0.12), 0.08, "not resolved"),  # holds both 0 and +8
        ((-0.05, -0.10, 0.00), -0.02, "not resolved"),  # a negative paper effect, not excluded, 0 not excluded
        ((-0.08, -0.12, -0.04), -0.02, "replicates"),  # negative effect resolved on its side (larger)
    ],
)
def test_the_verdict_says_what_the_interval_shows(interval, effect, word) -> None:
    assert verdict(interval, effect).word == word


def test_the_power_of_an_unresolved_measurement_is_read_off_its_interval() -> None:
    # SE = 0.144 / 3.92 = 0.0367: the power to find +8.8 is Phi(0.088 / 0.0367 - 1.96) = Phi(0.44) = 0.67.
    v = verdict((0.051, -0.022, 0.122), 0.088)
    assert v.word == "not resolved" and v.power == pytest.approx(0.668, abs=0.002)
    assert verdict((0.0, -0.5, 0.5), 0.05).power < 0.05  # a wide interval had no chance


def test_the_committed_page_is_what_the_submissions_give_and_the_readme_says_the_same(tmp_path) -> None:
    from pvr_gym.board.validate import SubmissionError

    text, lines = page_and_readme_lines()  # every interval and verdict recomputed from leaderboard/submissions/
    assert PAGE.read_text() == text, "docs/paper.md is out of date: run `pvr-gym leaderboard paper`"
    from pvr_gym.board.paper import readme_with

    readme = (REPO / "README.md").read_text()
    assert readme_with(readme, lines) == readme, (
        "README.md's paper lines are out of date: run `pvr-gym leaderboard paper`"
    )
    stale = tmp_path / "paper.md"  # and --check catches a page whose verdict was edited
    stale.write_text(text.replace("contradicts", "replicates", 1))
    with pytest.raises(SubmissionError, match="out of date"):
        build_paper(check=True, out=stale)
