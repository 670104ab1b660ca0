"""Machine kinds and the verification verdict: exact on the record's own kind, a sized tolerance elsewhere,
and CI's selection of the records a change brings."""

from __future__ import annotations

import pytest
from scipy.stats import binom

from pvr_gym.bench.machine import (
    CROSS_KIND_FLIP_RATE,
    FALSE_REFUTATION_RATE,
    allowed_flips,
    describe,
    machine_info,
    machine_kind,
    same_kind,
)
from pvr_gym.board.verification_record import record_problems
from pvr_gym.board.verify import judge

HERE = machine_info("cpu", "fp32", "onnx")
OLD = {"platform": "Linux-6.18.44-fc-v2771-x86_64-with-glibc2.36", "cpus": 2, "device": "cpu", "runtime": "onnx"}


@pytest.mark.parametrize("n", [1, 4, 8, 10, 12, 24, 48, 100])
def test_allowed_flips_is_the_binomial_quantile_scipy_gives(n):
    k = allowed_flips(n)
    # scipy's survival function: P(X > k). k is the smallest with that at most alpha.
    assert binom.sf(k, n, CROSS_KIND_FLIP_RATE) <= FALSE_REFUTATION_RATE + 1e-12
    if k > 0:
        assert binom.sf(k - 1, n, CROSS_KIND_FLIP_RATE) > FALSE_REFUTATION_RATE


def test_machine_kind_records_the_cpu_and_ignores_the_kernel_build():
    assert machine_kind(HERE) is not None and "isa" in HERE and HERE["cpu_model"]
    assert same_kind(HERE, dict(HERE, platform="Linux-9.9-other-kernel"))
    assert not same_kind(HERE, dict(HERE, isa=[f for f in HERE["isa"] if not f.startswith("avx512")] + ["x"]))
    assert not same_kind(HERE, dict(HERE, runtime="torch"))
    assert not same_kind(HERE, dict(HERE, cpus=HERE["cpus"] + 14))
    # A record made before the CPU was recorded has no kind: never the same kind, not even as itself.
    assert machine_kind(OLD) is None and not same_kind(OLD, OLD)
    assert "CPU not recorded" in describe(OLD) and "fc-v2771" in describe(OLD, short=True)


def _flip(success_from: bool, success_to: bool, steps_from=100, steps_to=100, episode=0) -> dict:
    return {
        "task": "T",
        "method": "m",
        "seed": 0,
        "condition": "clean",
        "episode_seed": episode,
        "submitted": {"success": success_from, "steps": steps_from},
        "rerun": {"success": success_to, "steps": steps_to},
    }


def test_judge_is_exact_on_the_submissions_kind_and_sized_elsewhere():
    one_step_change = [_flip(True, True, 109, 107)]
    # Same kind and versions: deterministic, so a step count that moves refutes.
    verdict, rule = judge(7, 8, one_step_change, HERE, HERE, {})
    assert verdict == "refuted" and "same machine kind" in rule
    # Other package versions, same kind: tolerance; steps alone are not flips.
    assert judge(7, 8, one_step_change, HERE, HERE, {"mujoco": ["3.1", "3.2"]})[0] == "within tolerance"
    # Another kind: up to allowed_flips(8) success flips stand; one more refutes.
    k = allowed_flips(8)
    flips = [_flip(True, False, episode=e) for e in range(k)]
    verdict, rule = judge(8 - k, 8, flips, OLD, HERE, {})
    assert verdict == "within tolerance" and f"at most {k} of 8" in rule and "CPU not recorded" in rule
    assert judge(8 - k - 1, 8, [*flips, _flip(False, True, episode=9)], OLD, HERE, {})[0] == "refuted"
    assert judge(8, 8, [], OLD, HERE, {}) == ("identical", "every drawn episode identical")
    # CI's audit of n rows shares the 1% among them (each draw is a new chance to refute an honest row).
    more = [*flips, _flip(False, True, episode=9)]
    assert allowed_flips(8, alpha=0.01 / 9) == k + 1
    assert judge(8 - k - 1, 8, more, OLD, HERE, {}, alpha=0.01 / 9)[0] == "within tolerance"


def test_a_within_tolerance_record_with_more_flips_than_allowed_is_refused():
    records = [{"task": "T", "method": "m", "seed": 0, "condition": "clean", "episode_seed": e} for e in range(4)]
    from pvr_gym.board.verification_record import draw

    jobs = draw(records, 1, 4, seed=1)
    flips = [_flip(True, False, episode=e) for e in jobs[0]["episode_seeds"]]
    base = {
        "submission": "s.json",
        "submission_sha256": "0" * 64,
        "seed": 1,
        "jobs": jobs,
        "episodes": 4,
        "date": "2026-12-18T00:00:00Z",
        "machine": HERE,
    }
    ok = dict(base, verdict="within tolerance", identical=4 - allowed_flips(4), differing=flips[: allowed_flips(4)])
    assert record_problems(ok, {"records": records}) == []
    bad = dict(base, verdict="within tolerance", identical=0, differing=flips)
    (problem,) = record_problems(bad, {"records": records})
    assert "4 success flips of 4" in problem and f"allows {allowed_flips(4)}" in problem
