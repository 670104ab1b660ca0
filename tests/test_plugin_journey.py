"""A new PVR from outside pvr_gym reaches a board: the example plugin is installed (not imported from
the checkout), benchmarked, submitted, verified and built, at smoke size, as the README's four commands."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PLUGIN = REPO / "examples" / "pvr-gym-example-plugin"
NAME = "efficientnet-lite0-s16"


def _cli(site: Path, home: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site), "PVR_GYM_HOME": str(home)}
    cmd = [sys.executable, "-c", "import sys; from pvr_gym.cli import main; sys.exit(main())", *args]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=home)
    assert out.returncode in (0,), f"pvr-gym {' '.join(args)} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}"
    return out


def test_example_plugin_from_install_to_a_verified_board_row(tmp_path):
    site, home, board = tmp_path / "site", tmp_path / "home", tmp_path / "board"
    home.mkdir()
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run(
        [*pip, "install", "--no-deps", "--no-build-isolation", "--target", str(site), str(PLUGIN)],
        check=True,
        capture_output=True,
    )
    listing = _cli(site, home, "pvr", "list").stdout
    assert NAME in listing  # registered through the entry point of an installed distribution

    results = tmp_path / "results"
    _cli(site, home, "bench", "--suite", "smoke", "--pvr", NAME, "--out", str(results))
    summary = json.loads((results / "summary.json").read_text())
    assert summary["pvr"]["name"] == NAME
    lite0_sha = "579344248a93e23026e6b78f1f6faf0bc1d282386f6c881cdbaacd49cabf77db"
    assert summary["pvr"]["weights_sha256"] == lite0_sha  # pvr-gym's verified Lite0 file, read at stride 16

    _cli(site, home, "leaderboard", "submit", str(results / "summary.json"), "--board", str(board))
    (submission,) = (board / "submissions").glob(f"{NAME}-smoke-*.json")
    verified = _cli(
        site,
        home,
        "leaderboard",
        "verify",
        str(submission),
        "--jobs",
        "1",
        "--episodes",
        "1",
        "--board",
        str(board),
    )
    assert "identical" in verified.stdout and "nonce " in verified.stdout
    assert (board / "verifications" / f"{submission.stem}.json").exists()  # a fresh nonce: recorded

    _cli(site, home, "leaderboard", "build", "--board", str(board))
    page = (board / "README.md").read_text()
    row = next(line for line in page.splitlines() if line.startswith("| 1 |"))
    assert NAME in row and "identical" in row
    _cli(site, home, "leaderboard", "build", "--board", str(board), "--check")
