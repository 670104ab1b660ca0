"""Every bad number or name on the command line is one line that names the value and what is valid,
before any work starts (no traceback, no NaN written, nothing trained first)."""

from __future__ import annotations

import pytest

from pvr_gym.cli import main

CASES = [
    (["throughput", "--seconds", "nan"], "--seconds: nan is out of range: valid 0.1 .. 3,600"),
    (["throughput", "--num-envs", "0"], "--num-envs: 0 is out of range: valid 1 .. 64"),
    (["train", "--batches", "0"], "n_batches must be in 1 .. 10,000,000, got 0"),  # the config's own check
    (["train", "--batch-size", "0"], "batch_size must be in 1 .. 1,048,576, got 0"),
    (["train", "--head", "ct", "--lr", "0"], "lr must be in (0, 10], got 0.0"),
    (["train", "--num-envs", "-1"], "--num-envs: -1 is out of range: valid 1 .. 64"),
    (["demo", "--episodes", "-1"], "--episodes: -1 is out of range"),
    (["demo", "--env-id", "PVR-Nope-v0"], "unknown env id 'PVR-Nope-v0'"),
    (["probe", "--k", "0"], "--k: 0 is out of range: valid 1 .. 1,000"),
    (["gallery", "--size", "100000"], "--size: 100000 is out of range: valid 16 .. 512"),
    (["features", "extract", "--size", "100000"], "--size: 100000 is out of range: valid 16 .. 1,024"),
    (["bench", "--suite", "smoke", "--out", "/etc/passwd"], "--out /etc/passwd: a file is there"),
    (["power", "--q", "0.3", "--d", "nan"], "--d: nan is out of range: valid 0.1 .. 100"),
    (["leaderboard", "verify", "x.json", "--jobs", "0"], "--jobs: 0 is out of range"),
    # Seeds are unsigned 32-bit (numpy's and MetaWorld's).
    (["demo", "--seed", "-1"], "--seed: -1 is out of range: valid 0 .. 4,294,967,295"),
    (["gallery", "--seed", "-1"], "--seed: -1 is out of range"),
    (["train", "--eval-seed", "-1"], "--eval-seed: -1 is out of range"),
    (["attention", "--episode-seed", "-1"], "--episode-seed: -1 is out of range"),
    (["leaderboard", "verify", "x.json", "--seed", "-5"], "--seed: -5 is out of range"),
    # A file where a folder is wanted, a folder where a file is wanted, an empty path.
    (["train", "--root", "/etc/passwd"], "--root: /etc/passwd: a file is there; give a folder"),
    (["train", "--out", "/etc/passwd"], "--out: /etc/passwd: a file is there; give a folder"),
    (["attention", "--policy", "/etc/passwd"], "--policy: /etc/passwd: a file is there; give a folder"),
    (["leaderboard", "verify", "x.json", "--workdir", "/etc/passwd"], "--workdir: /etc/passwd: a file is there"),
    (["doctor", "--json", "/etc"], "--json: /etc: a folder is there; give a file name"),
    (["attention", "--metrics", "--json", "/etc"], "--json: /etc: a folder is there"),
    (["gallery", "--out", ""], "--out: an empty path is no file name"),
    (["gallery", "--out", "/etc/passwd/x.png"], "/etc/passwd is a file, so no file can be written under it"),
    (["leaderboard", "build", "--board", ""], "--board: an empty path is no folder"),
    (["train", "--camera", " "], "--camera: an empty value is not allowed here"),
    # Numbers that would hang, overflow or print nonsense.
    (["throughput", "--simulate-encoder-ms", "inf"], "--simulate-encoder-ms: inf is out of range: valid 0 .. 60,000"),
    (["throughput", "--simulate-encoder-ms", "1e12"], "--simulate-encoder-ms: 1e12 is out of range"),
    (["power", "--q", "1e-300", "--d", "1e-300"], "--q: 1e-300 is out of range: valid 0.0001 .. 1"),
    (["power", "--q", "0.3", "--d", "1e-300"], "--d: 1e-300 is out of range: valid 0.1 .. 100"),
    (["power", "--q", "0.3", "--alpha", "1e-300"], "--alpha: 1e-300 is out of range: valid 1e-06 .. 0.5"),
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
        ({"history": -1}, "history -1 is out of range"),
        ({"horizon": 2**70}, "is out of range: valid 1 .. 100,000 steps"),
        ({"te_frequencies": 1100}, r"te_frequencies \(T\) must be an integer in 1 .. 64"),
        ({"te_scale": float("inf")}, r"te_scale \(s\) must be in \(0, 1000\]"),
        ({"camera": ""}, "unknown camera ''"),
    ],
)
def test_env_options_have_machine_bounds(kwargs, message):
    import gymnasium as gym

    import pvr_gym  # noqa: F401

    with pytest.raises(ValueError, match=message):
        gym.make("PVR-BinPicking-TE-v0" if "te_" in next(iter(kwargs)) else "PVR-BinPicking-FLARE-v0", **kwargs)


def test_a_closed_pipe_ends_the_cli_quietly():
    """`pvr-gym envs | true` (a reader that leaves at once, like `head`): no BrokenPipeError traceback."""
    import shlex
    import subprocess
    import sys

    cli = f"{shlex.quote(sys.executable)} -c 'import sys; from pvr_gym.cli import main; sys.exit(main())'"
    for _ in range(3):  # the reader wins the race most times; any traceback fails
        done = subprocess.run(["sh", "-c", f"{cli} envs | true"], capture_output=True, text=True, timeout=120)
        assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr, done.stderr


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path):
    """A killed ONNX export (or any atomic write) leaves ``<name>.<pid>.partial<suffix>``; the next write of
    the same file removes it when that process is gone, and leaves a live process's alone."""
    import os
    import subprocess
    import sys

    from pvr_gym.atomic import atomic_path

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    target = tmp_path / "model.onnx"
    orphan = tmp_path / f"model.onnx.{int(dead.stdout)}.partial.onnx"
    live = tmp_path / f"model.onnx.{os.getppid()}.partial.onnx"
    orphan.write_bytes(b"x" * 1000)
    live.write_bytes(b"y")
    with atomic_path(target, suffix=".onnx") as tmp:
        tmp.write_bytes(b"graph")
    assert target.read_bytes() == b"graph" and not orphan.exists() and live.exists()
