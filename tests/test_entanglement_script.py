"""scripts/entanglement_vs_success.py's cells: a suite's global+te success per (task, PVR), and the TE gain of
a base submission paired with its companion's global on the same starts."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from pvr_gym.bench.suites import CLEAN, Method, get_suite

from conftest import smoke_submission

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "entanglement_vs_success.py"
TASKS = ("DrawerOpen", "Reach", "DoorOpen")
BASE = dataclasses.replace(
    get_suite("smoke"), name="ent-base", tasks=TASKS, methods=(Method("global", "te"),), episodes=8
)
COMPANION = dataclasses.replace(
    BASE, name="ent-te", methods=(Method("global", "none"),), conditions=(CLEAN,), pairs_with=("ent-base", 1)
)


def _script():
    spec = importlib.util.spec_from_file_location("entanglement_vs_success", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _with_wins(data: dict, wins: dict[str, int]) -> dict:
    for r in data["records"]:
        r["success"] = r["episode_seed"] % 8 < wins[r["task"]]
    return data


def test_te_gain_cells_pair_a_base_with_its_own_pvrs_companion() -> None:
    script = _script()
    base = _with_wins(
        smoke_submission(pvr="efficientnet-lite0", suite=BASE), {"DrawerOpen": 6, "Reach": 2, "DoorOpen": 8}
    )
    companion = _with_wins(
        smoke_submission(pvr="efficientnet-lite0", suite=COMPANION), {"DrawerOpen": 2, "Reach": 3, "DoorOpen": 8}
    )
    # Another PVR's base on the same suite must not pair with this companion.
    other = _with_wins(smoke_submission(pvr="efficientnet-lite1", suite=BASE), {t: 0 for t in TASKS})
    success = {(t, p): (s, n) for t, p, s, n in script.submission_cells([base])}
    assert success[("DrawerOpen", "efficientnet-lite0")] == (pytest.approx(0.75), 8)  # clean global+te only
    cells = {(t, p): (g, n) for t, p, g, n in script.te_gain_cells([other, base], [companion])}
    assert cells == {
        ("DrawerOpen", "efficientnet-lite0"): (pytest.approx(0.5), 8),
        ("Reach", "efficientnet-lite0"): (pytest.approx(-0.125), 8),
        ("DoorOpen", "efficientnet-lite0"): (pytest.approx(0.0), 8),
    }
    assert script.te_gain_cells([other], [companion]) == []  # no base of its PVR: no cells


def test_te_gain_by_quartile_cuts_cells_by_entanglement_and_reads_each_quarter() -> None:
    script = _script()
    te_cells = [{"task": f"T{i}", "pvr": "p", "nn_phase_error": 0.1 * (8 - i), "te_gain": float(i)} for i in range(8)]
    success = [{"task": f"T{i}", "pvr": "p", "success": i / 10} for i in range(8)]
    quarters = script.te_gain_by_quartile(te_cells, success)
    assert [q["cells"] for q in quarters] == [2, 2, 2, 2]
    # The least entangled quarter is T7 and T6 (errors 0.1, 0.2): their gains 7 and 6, successes 0.7, 0.6.
    assert quarters[0]["nn_phase_error"] == pytest.approx(0.15)
    assert quarters[0]["te_gain"] == pytest.approx(6.5) and quarters[0]["success_te"] == pytest.approx(0.65)
    assert quarters[-1]["te_gain"] == pytest.approx(0.5)
