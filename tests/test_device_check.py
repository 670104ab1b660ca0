"""The prepared device check runs to completion on a CPU machine in its dry-run mode."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_device_check_dry_run_completes_and_writes_one_folder(tmp_path):
    out = tmp_path / "dc"
    venv = Path(sys.executable).parent.parent
    proc = subprocess.run(
        ["bash", str(ROOT / "scripts" / "device-check.sh"), "--dry-run", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env={"PATH": "/usr/bin:/bin", "PVR_GYM_VENV": str(venv), "HOME": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = (out / "summary.md").read_text()
    steps = [line.split("\t") for line in (out / "steps.tsv").read_text().splitlines()]
    assert [s[0] for s in steps] == ["lock", "doctor", "gpu-tests", "throughput-efficientnet-lite2", "paper-slice"]
    # The venv the tests run in was installed from the CPU lock (scripts/setup.sh): the check names it.
    assert steps[0][1] in ("0 (cpu.lock)", "0 (gpu.lock)") or steps[0][1].startswith("0 (none")
    assert "## lock" in summary
    steps = steps[1:]
    assert steps[0][1] == steps[2][1] == "0" and steps[3][1].startswith("skipped")
    # No GPU test can run here: the dry run records that as skipped, with the reason, never as a pass.
    assert steps[1][1].startswith("skipped (dry run, no GPU test ran: torch ")
    assert "CPU-only build" in steps[1][1] or "sees no usable GPU" in steps[1][1]
    assert "overlapped pipeline, 2 envs in groups of 1 + 1" in summary and "of min(R, E)" in summary
    assert "llvmpipe" in summary or "cuda:0" in summary


def test_device_check_rejects_an_unknown_argument():
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "device-check.sh"), "--fast"], capture_output=True, text=True)
    assert proc.returncode == 2 and "unknown argument '--fast' (valid: --out DIR, --dry-run)" in proc.stderr
