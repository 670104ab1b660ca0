"""The docs site builds with no warning, and no example in it (or in the README) rots: every Python block
runs, every ``pvr-gym`` command line parses with the real CLI parser.

A Python block preceded by ``<!-- notest: reason -->`` is not run (it needs a download or a GPU); the
reason is shown as the skip reason. A page's blocks run in order in one fresh interpreter, as a reader
would paste them, so a block may use what an earlier block on the page defined.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"(?:<!-- notest: (?P<why>[^>]*) -->\n)?```(?P<lang>[a-z]*)\n(?P<body>.*?)```", re.S)


def blocks(page: Path) -> list[tuple[str, str, str | None]]:
    """(language, body, notest reason) of each fenced block."""
    return [(m["lang"], m["body"], m["why"]) for m in FENCE.finditer(page.read_text())]


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; the depth goes in docs/ (mkdocs.yml)"


def test_every_page_is_in_the_nav_and_the_site_builds_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").read_text().count("allowed_flips") > 0


PYTHON_PAGES = [p for p in PAGES if any(lang == "python" for lang, _, _ in blocks(p))]


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=[p.name for p in PYTHON_PAGES])
def test_the_python_blocks_of_a_page_run(page, tmp_path):
    runnable = [body for lang, body, why in blocks(page) if lang == "python" and why is None]
    skipped = [why for lang, _, why in blocks(page) if lang == "python" and why is not None]
    if not runnable:
        pytest.skip("; ".join(skipped))
    script = tmp_path / f"{page.stem}.py"
    script.write_text("\n\n".join(runnable))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600
    )
    assert done.returncode == 0, f"{page.name}'s examples fail:\n{done.stderr[-3000:]}"


def _command_lines(page: Path) -> list[str]:
    out = []
    for lang, body, _ in blocks(page):
        if lang not in ("", "bash", "sh", "console"):
            continue
        for raw in body.replace("\\\n", " ").splitlines():
            for part in raw.split("&&"):
                if re.match(r"\s*(\S*/)?pvr-gym(\s|$)", part):
                    out.append(shlex.join(shlex.split(part, comments=True)))
    return out


COMMANDS = [(p, line) for p in PAGES for line in _command_lines(p)]


def test_the_docs_show_commands():
    assert len(COMMANDS) > 25, "the command extraction found too few pvr-gym lines: is the fence pattern right?"


@pytest.mark.parametrize(("page", "line"), COMMANDS, ids=[f"{p.name}:{ln[:60]}" for p, ln in COMMANDS])
def test_every_command_line_in_the_docs_parses(page, line):
    """Parsing checks the subcommand, the option names and the validated values; nothing runs."""
    from pvr_gym.cli import build_parser

    words = shlex.split(line)[1:]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            build_parser().parse_args(words)
        except SystemExit as exc:
            if exc.code not in (0, None):  # 0: a --help line
                pytest.fail(f"{page.name}: `{line}` does not parse: {err.getvalue().strip()[-500:]}")


@pytest.mark.parametrize(
    "line",
    ["pvr-gym bench --suites quick", "pvr-gym leaderboard verify x.json --episodes 0", "pvr-gym benchmark"],
)
def test_a_renamed_option_or_a_bad_value_in_the_docs_fails_the_parse_check(line):
    with pytest.raises(pytest.fail.Exception, match="does not parse"):
        test_every_command_line_in_the_docs_parses(Path("page.md"), line)
