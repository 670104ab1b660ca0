"""Every bad number or name on the command line is one line that names the value and what is valid,
before any work starts (no traceback, no NaN written, nothing trained first)."""

from __future__ import annotations

import pytest

from pvr_gym.cli import main

CASES = [
    (["throughput", "--seconds", "nan"], "--seconds: nan is out of range: valid 0.1 .. 3,600"),
    (["throughput", "--num-envs", "0"], "--num-envs: 0 is out of range: valid 1 .. 64"),
    (["train", "--batches", "0"], "--batches: 0 is out of range: valid 1 .. 10,000,000"),
    (["train", "--batch-size", "0"], "--batch-size: 0 is out of range"),
    (["train", "--num-envs", "-1"], "--num-envs: -1 is out of range: valid 1 .. 64"),
    (["demo", "--episodes", "-1"], "--episodes: -1 is out of range"),
    (["demo", "--env-id", "PVR-Nope-v0"], "unknown env id 'PVR-Nope-v0'"),
    (["probe", "--k", "0"], "--k: 0 is out of range: valid 1 .. 1,000"),
    (["gallery", "--size", "100000"], "--size: 100000 is out of range: valid 16 .. 512"),
    (["features", "extract", "--size", "100000"], "--size: 100000 is out of range: valid 16 .. 1,024"),
    (["bench", "--suite", "smoke", "--out", "/etc/passwd"], "--out /etc/passwd: a file is there"),
    (["power", "--q", "0.3", "--d", "nan"], "--d must be in (0, 100] points, got nan"),
    (["leaderboard", "verify", "x.json", "--jobs", "0"], "--jobs: 0 is out of range"),
]


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_input_is_one_line_naming_the_value_and_the_range(argv, message, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusal (exit 2)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if "error" in line]) == 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"image_size": 100000}, "image_size 100000 is out of range"),
        ({"history": 10**7}, "history 10000000 is out of range"),
    ],
)
def test_env_options_have_machine_bounds(kwargs, message):
    import gymnasium as gym

    import pvr_gym  # noqa: F401

    with pytest.raises(ValueError, match=message):
        gym.make("PVR-BinPicking-FLARE-v0", **kwargs)


def test_a_closed_pipe_ends_the_cli_quietly():
    """`pvr-gym envs | true` (a reader that leaves at once, like `head`): no BrokenPipeError traceback."""
    import shlex
    import subprocess
    import sys

    cli = f"{shlex.quote(sys.executable)} -c 'import sys; from pvr_gym.cli import main; sys.exit(main())'"
    for _ in range(3):  # the reader wins the race most times; any traceback fails
        done = subprocess.run(["sh", "-c", f"{cli} envs | true"], capture_output=True, text=True, timeout=120)
        assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr, done.stderr
