"""The across-task power simulation: its interval keeps its level when there is no difference, power grows
with tasks and starts, and bad designs are refused with the reason."""

from __future__ import annotations

import pytest

from pvr_gym.bench.task_power import format_grid, simulate_power


@pytest.mark.parametrize("tasks", [3, 10])
def test_t_interval_keeps_its_level_and_the_task_bootstrap_does_not(tasks: int) -> None:
    t = simulate_power(tasks, 36, q=0.4, d=0.0, between_sd=0.11, sims=4000, seed=1)["power"]
    assert 0.03 < t < 0.07, t  # nominal 5%: 4,000 suites give +-0.7 points of Monte Carlo error
    if tasks == 3:
        boot = simulate_power(tasks, 36, q=0.4, d=0.0, between_sd=0.11, sims=4000, seed=1, interval="bootstrap")
        assert boot["power"] > 0.15, boot  # percentile over 3 tasks: far too narrow


def test_power_grows_with_tasks_and_starts_and_falls_with_spread() -> None:
    p = {
        (t, n): simulate_power(t, n, q=0.4, d=0.10, between_sd=0.11, sims=1500)["power"]
        for t in (6, 20)
        for n in (18, 72)
    }
    assert p[(6, 18)] < p[(20, 18)] and p[(6, 18)] < p[(6, 72)] and p[(20, 72)] > 0.85
    flat = simulate_power(20, 72, q=0.4, d=0.10, between_sd=0.0, sims=1500)["power"]
    assert flat > p[(20, 72)]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(tasks=1), "at least 2 tasks"),
        (dict(pairs_per_task=0), "pairs per task"),
        (dict(q=0.0), "discordance q"),
        (dict(d=0.5), "|d| < q"),
        (dict(between_sd=float("nan")), "between-task SD"),
        (dict(interval="bca"), "valid: t, bootstrap"),
    ],
)
def test_bad_designs_are_refused(kwargs: dict, message: str) -> None:
    args = dict(tasks=10, pairs_per_task=36, q=0.4, d=0.1, between_sd=0.11, sims=100) | kwargs
    with pytest.raises(ValueError, match=message.replace("|", r"\|")):
        simulate_power(**args)


def test_grid_prints_the_cost_when_given() -> None:
    lines = format_grid(
        [10], [36], q=0.4, d=0.1, between_sd=0.11, sims=200, seconds_per_task=160, seconds_per_episode=4.5
    )
    assert lines[2].endswith("minutes per PVR |") and lines[-1].startswith("| 10 | 36 | 360 |")
    assert lines[-1].rstrip(" |").endswith(f"{10 * (160 + 36 * 4.5) / 60:.0f}")
