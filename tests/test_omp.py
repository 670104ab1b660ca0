"""OpenMP's wait policy is chosen before torch loads, whichever pvr_gym module a user imports first."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

# Records OMP_WAIT_POLICY at the moment torch is first imported (what its OpenMP runtime reads).
_PROBE = """
import importlib.abc, json, os, sys
seen = {}
class Probe(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "torch" and "at_torch" not in seen:
            seen["at_torch"] = os.environ.get("OMP_WAIT_POLICY")
        return None
sys.meta_path.insert(0, Probe())
exec(sys.argv[1])
import torch
print(json.dumps(seen))
"""


def _policy_when_torch_loads(code: str, env_policy: str | None = None) -> str | None:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env_policy is not None:
        env["OMP_WAIT_POLICY"] = env_policy
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, code], env=env, capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])["at_torch"]


@pytest.mark.parametrize(
    "first_import",
    [
        "import pvr_gym",
        "from pvr_gym.baselines import train_bc",
        "from pvr_gym import encoders; encoders.get_spec('efficientnet-lite2')",
        "from pvr_gym.cli import main",
    ],
)
def test_torch_loads_with_passive_wait_whatever_is_imported_first(first_import):
    assert _policy_when_torch_loads(first_import) == "PASSIVE"


def test_a_policy_the_user_set_is_kept():
    assert _policy_when_torch_loads("import pvr_gym", env_policy="ACTIVE") == "ACTIVE"


def test_doctor_warns_when_torch_came_first(monkeypatch):
    from pvr_gym.perf import doctor, omp

    monkeypatch.setattr(omp, "torch_was_loaded_first", True)
    assert doctor._omp_check().status == doctor.WARN
    monkeypatch.setattr(omp, "torch_was_loaded_first", False)
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert doctor._omp_check().status == doctor.WARN
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    assert doctor._omp_check().status == doctor.OK
