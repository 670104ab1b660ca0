"""Entanglement against success over (PVR, task) cells: each view finds an association where the made-up
cells have one and not where they do not, and its interval resamples tasks."""

from __future__ import annotations

import numpy as np
import pytest

from pvr_gym.analysis.entanglement_cells import Cell, correlations, format_summary


def test_within_task_finds_the_less_entangled_pvr_winning_even_when_tasks_dominate_success() -> None:
    # Task difficulty sets success (0.2 .. 0.9) and raises every PVR's entanglement with it; within a task the
    # less entangled PVR always does a little better.
    rng = np.random.default_rng(0)
    cells = []
    for t in range(12):
        base = rng.uniform(0.2, 0.9)
        for p, extra in (("a", 0.0), ("b", 0.02), ("c", 0.04)):
            cells.append(Cell(f"t{t}", p, score=(1 - base) * 0.1 + extra, success=base - 5 * extra))
    s = correlations(cells, reps=300)
    assert s["within_task"]["rho"] == pytest.approx(-1.0)
    assert s["within_task"]["interval"][1] < 0
    assert s["all"]["rho"] < 0 and s["within_pvr"]["a"]["rho"] == pytest.approx(-1.0)
    assert s["cells"] == 36 and s["tasks"] == 12


def test_no_association_gives_intervals_that_hold_zero() -> None:
    rng = np.random.default_rng(1)
    cells = [Cell(f"t{t}", p, rng.uniform(), rng.uniform()) for t in range(30) for p in ("a", "b", "c")]
    s = correlations(cells, reps=400)
    for view in (s["all"], s["within_task"], *s["within_pvr"].values()):
        lo, hi = view["interval"]
        assert lo < 0 < hi, view


def test_two_pvr_tasks_count_sign_agreement_and_tied_tasks_are_left_out_and_counted() -> None:
    cells = [
        Cell("A", "x", 0.1, 0.9),
        Cell("A", "y", 0.3, 0.2),  # less entangled wins: -1
        Cell("B", "x", 0.1, 0.5),
        Cell("B", "y", 0.3, 0.6),  # more entangled wins: +1
        Cell("C", "x", 0.1, 0.7),
        Cell("C", "y", 0.3, 0.7),  # tied success: no information
    ]
    s = correlations(cells, reps=200)
    assert s["within_task"]["rho"] == 0.0 and s["within_task"]["tasks"] == 2 and s["within_task"]["tied_tasks"] == 1
    text = "\n".join(format_summary(s, "nn_phase_error", "made up"))
    assert "2 tasks (1 with every PVR tied left out)" in text


def test_the_interval_moves_with_tasks_not_cells() -> None:
    # One task with many PVRs carries a strong within-task trend; the other tasks have none. Resampling tasks
    # must give a wide all-cells interval (resampling cells would not).
    cells = [Cell("big", f"p{i}", i / 20, 1 - i / 20) for i in range(20)]
    rng = np.random.default_rng(2)
    cells += [Cell(f"t{t}", "p0", rng.uniform(), rng.uniform()) for t in range(6)]
    s = correlations(cells, reps=400)
    lo, hi = s["all"]["interval"]
    assert hi - lo > 0.5
