"""``pvr-gym doctor`` reports this machine as it is (Mesa llvmpipe, no CUDA) and fails on what breaks the main job."""

from __future__ import annotations

import json

import pytest

from pvr_gym.cli import main
from pvr_gym.perf import doctor


def test_doctor_reports_this_cpu_machine_and_exits_zero(tmp_path, capsys):
    out = tmp_path / "doctor.json"
    assert main(["doctor", "--no-verify", "--render-profiles", "fast", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    checks = {c["name"]: c for c in json.loads(out.read_text())}
    import torch

    if torch.cuda.is_available():
        pytest.skip("a GPU machine: the CPU-machine expectations do not apply")
    assert "llvmpipe" in checks["GL renderer"]["found"].lower()
    assert checks["accelerator"]["found"].startswith("none")
    assert "ms per frame" in checks["render (fast), 224 px"]["found"]
    assert "efficientnet-lite2 (registered)" in checks["PVR weights here"]["found"]
    assert "all needed for the main job works" in text


def test_doctor_fails_when_the_default_pvr_weights_are_missing(monkeypatch):
    from pvr_gym.encoders import weights

    def missing(pvr, source, explicit=None):
        raise weights.WeightsNotFoundError(f"no weights for {pvr}")

    monkeypatch.setattr(weights, "resolve", missing)
    checks = doctor._weights_checks(verify=False)
    failed = [c for c in checks if c.status == doctor.FAIL]
    assert [c.name for c in failed] == ["weights efficientnet-lite2"] and "setup.sh" in failed[0].remedy
    assert doctor.exit_code(checks) == 1
    assert "FAILED: weights efficientnet-lite2" in doctor.format_checks(checks)


def test_doctor_reports_a_broken_renderer_with_a_remedy(monkeypatch):
    import pvr_gym.envs.pixel_env as pixel_env

    def broken(*args, **kwargs):
        raise RuntimeError("eglInitialize failed")

    monkeypatch.setattr(pixel_env, "MetaWorldPixelEnv", broken)
    checks = doctor._gl_checks(("fast",), 64, 1)
    (bad,) = [c for c in checks if c.status == doctor.FAIL]
    assert "eglInitialize failed" in bad.found and "MUJOCO_GL" in bad.remedy
