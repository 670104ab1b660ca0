"""The layout tools read: the built wheel (non-editable) runs the CLI outside a checkout, ships the
files it reads and a py.typed marker; suite hashes cover the protocol, not prose."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pvr_gym.bench import get_suite

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed_wheel(tmp_path_factory):
    """The wheel built from this checkout, installed with --no-deps into a folder of its own (the
    dependencies come from the test interpreter's environment: no second torch)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    for name in files:  # build from a copy: no build/ or egg-info left in the checkout
        if name.startswith(("leaderboard/submissions/", "docs/")) or not (REPO / name).is_file():
            continue
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_bytes((REPO / name).read_bytes())
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", str(src), "-w", str(tmp / "dist")], check=True)
    (wheel,) = (tmp / "dist").glob("pvr_gym-*.whl")
    site = tmp / "site"
    subprocess.run([*pip, "install", "--no-deps", "--no-compile", "--target", str(site), str(wheel)], check=True)
    return wheel, site


def _run_installed(site: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, str(site / "bin" / "pvr-gym"), *args], cwd=site.parent, env=env, capture_output=True, text=True
    )


def test_wheel_ships_what_the_cli_reads_and_py_typed(installed_wheel):
    wheel, _ = installed_wheel
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {
        "pvr_gym/py.typed",
        "pvr_gym/leaderboard_data/schema.json",
        "pvr_gym/leaderboard_data/paper_reported.json",
        "pvr_gym/requirements/cpu.lock",  # so an installed wheel can say whether it matches the lock
        "pvr_gym/requirements/gpu.lock",
    } <= names
    assert {"pvr_gym/envs/pixel_env.py", "pvr_gym/baselines/bc.py", "pvr_gym/pvr_env/observation.py"} <= names
    assert not any(n.startswith(("envs/", "baselines/", "leaderboard/", "tests/")) for n in names)


def test_installed_wheel_runs_envs_and_validates_the_committed_submissions(installed_wheel):
    _, site = installed_wheel
    where = subprocess.run(
        [sys.executable, "-c", "import pvr_gym; print(pvr_gym.__file__)"],
        cwd=site.parent,
        env={**os.environ, "PYTHONPATH": str(site)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert where.startswith(str(site)), where  # the wheel, not the checkout
    envs = _run_installed(site, "envs")
    assert envs.returncode == 0 and "PVR-BinPicking-TE-v0" in envs.stdout, envs.stderr
    submissions = sorted((REPO / "leaderboard" / "submissions").glob("*.json"))
    assert submissions
    valid = _run_installed(site, "leaderboard", "validate", *map(str, submissions))
    assert valid.returncode == 0, valid.stderr
    assert valid.stdout.count(": valid") == len(submissions)
    # The wheel's own copy of the lock: this test environment was installed from it (scripts/setup.sh).
    lock = subprocess.run(
        [
            sys.executable,
            "-c",
            "from pvr_gym.lockfile import lock_path, lock_status; print(lock_path()); print(lock_status().label)",
        ],
        cwd=site.parent,
        env={**os.environ, "PYTHONPATH": str(site)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert lock[0].startswith(str(site)) and lock[0].endswith("pvr_gym/requirements/cpu.lock"), lock
    from pvr_gym.lockfile import lock_status

    assert lock[1] == lock_status().label  # the same lock file, so the same label as the checkout's


def test_suite_hash_covers_the_protocol_not_the_description():
    suite = get_suite("quick")
    reworded = dataclasses.replace(suite, description="a different sentence")
    assert reworded.hash == suite.hash
    assert dataclasses.replace(suite, episodes=suite.episodes + 1).hash != suite.hash
    assert dataclasses.replace(suite, tasks=(*suite.tasks, "PegInsertSide")).hash != suite.hash


def test_results_recorded_under_another_description_are_accepted(tmp_path):
    from pvr_gym.bench.runner import ResultsFolder

    suite = get_suite("smoke")
    ResultsFolder(tmp_path, dataclasses.replace(suite, description="old words"), "efficientnet-lite2", None, "cpu")
    ResultsFolder(tmp_path, suite, "efficientnet-lite2", None, "cpu")  # same protocol: reopened, not refused
    with pytest.raises(ValueError, match="holds results of suite"):
        ResultsFolder(tmp_path, dataclasses.replace(suite, episodes=3), "efficientnet-lite2", None, "cpu")
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["suite"]["hash"] == suite.hash
