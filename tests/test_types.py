"""The type checker over the public API (``[tool.mypy]`` in pyproject.toml): the promise ``py.typed`` makes."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_is_clean():
    exe = shutil.which("mypy", path=str(Path(sys.executable).parent)) or shutil.which("mypy")
    if exe is None:
        assert not os.environ.get("CI"), "CI installs mypy with the dev extras; it is missing"
        pytest.skip("mypy is not installed (pip install -e '.[dev]')")
    result = subprocess.run([exe, "--no-incremental"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
