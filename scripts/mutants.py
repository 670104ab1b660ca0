"""Seeded bugs every test run must catch: a curated list of plausible mutants of the core rules.

Each mutant replaces one snippet of one module (evaluation, vector resets, TE and FLARE, statistics,
leaderboard validation, the results folder's dedup) and runs the tests that target it; the mutant is
*killed* when those tests fail. The file is restored afterwards, also on Ctrl-C or SIGTERM, and a run
that finds a backup left by a killed run restores it first. ``.ci/run`` runs this; exit status 1 means
a mutant survived (or its tests failed unmutated), so the tests no longer guard that rule.

Usage:
    .venv/bin/python scripts/mutants.py            # all mutants, after running their tests unmutated
    .venv/bin/python scripts/mutants.py --list
    .venv/bin/python scripts/mutants.py te-clock-reset-every-step stats-ci-90
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BACKUP_SUFFIX = ".mutant-orig"
CORE = "tests/test_core_rules.py"


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    why: str


MUTANTS = [
    Mutant(
        "omp-spin-wait",
        "pvr_gym/perf/omp.py",
        'os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)',
        'os.environ.get("OMP_WAIT_POLICY", WAIT_POLICY)',
        ("tests/test_omp.py",),
        "torch loads with spinning idle threads, which take a core from ONNX Runtime and the render workers",
    ),
    Mutant(
        "success-on-truncation",
        "baselines/evaluate.py",
        "self.seeds[self.slot[i]], bool(terminated[i]), steps",
        "self.seeds[self.slot[i]], bool(terminated[i] or truncated[i]), steps",
        (f"{CORE}::test_success_is_the_success_flag_at_the_demos_own_step_and_a_still_arm_fails",),
        "an episode that runs out of time counts as a success (a still arm scores 100%)",
    ),
    Mutant(
        "steps-always-horizon",
        "baselines/evaluate.py",
        "steps = int(self.t[i]) if terminated[i] else self.cfg.resolved_horizon",
        "steps = self.cfg.resolved_horizon",
        (f"{CORE}::test_success_is_the_success_flag_at_the_demos_own_step_and_a_still_arm_fails",),
        "the success step is lost",
    ),
    Mutant(
        "partial-reset-unmasked",
        "pvr_gym/pvr_env/vector.py",
        "self.pipeline.reset(feats, mask)",
        "self.pipeline.reset(feats, None)",
        (f"{CORE}::test_te_after_staggered_partial_resets_is_the_formula_of_each_rows_own_step",),
        "restarting one sub-env zeroes every sub-env's TE clock and FLARE history",
    ),
    Mutant(
        "same-step-reset-unmasked",
        "pvr_gym/pvr_env/vector.py",
        "self.pipeline.reset(feats, done)",
        "self.pipeline.reset(feats, None)",
        ("tests/test_vector.py::test_same_step_autoreset_restarts_only_the_finished_sub_env",),
        "with SameStep autoreset, one sub-env's end restarts every sub-env's TE clock and history",
    ),
    Mutant(
        "stream-reset-ignores-mask",
        "pvr_gym/pvr_env/observation.py",
        "self.t[mask] = 0",
        "self.t[:] = 0",
        (f"{CORE}::test_te_after_staggered_partial_resets_is_the_formula_of_each_rows_own_step",),
        "a partial reset restarts every row's clock",
    ),
    Mutant(
        "te-clock-reset-every-step",
        "pvr_gym/pvr_env/observation.py",
        "self.t[mask] += 1",
        "self.t[mask] = 1",
        (f"{CORE}::test_te_after_staggered_partial_resets_is_the_formula_of_each_rows_own_step",),
        "the TE clock never passes 1",
    ),
    Mutant(
        "te-two-pi",
        "pvr_gym/pvr_env/temporal.py",
        "freq = (2.0**k) * np.pi / scale",
        "freq = (2.0**k) * 2 * np.pi / scale",
        (
            "tests/test_temporal.py",
            f"{CORE}::test_te_after_staggered_partial_resets_is_the_formula_of_each_rows_own_step",
        ),
        "the default TE runs twice as fast (periods halved)",
    ),
    Mutant(
        "flare-reset-unmasked",
        "pvr_gym/pvr_env/history.py",
        "self._buf[mask] = features[mask][:, None]",
        "self._buf[:] = features[:, None]",
        (f"{CORE}::test_flare_after_staggered_partial_resets_is_each_rows_own_window",),
        "a partial reset refills every row's FLARE window",
    ),
    Mutant(
        "stats-ci-90",
        "pvr_gym/bench/stats.py",
        "np.nanpercentile(boots, [2.5, 97.5])",
        "np.nanpercentile(boots, [5.0, 95.0])",
        (f"{CORE}::test_bootstrap_of_one_run_is_the_binomial_and_its_interval_is_95_percent",),
        "a 90% interval reported as 95%",
    ),
    Mutant(
        "stats-no-episode-resampling",
        "pvr_gym/bench/stats.py",
        "e_idx = rng.integers(E, size=(reps, T, S, E))",
        "e_idx = np.broadcast_to(np.arange(E), (reps, T, S, E))",
        (f"{CORE}::test_bootstrap_of_one_run_is_the_binomial_and_its_interval_is_95_percent",),
        "episodes within a seed are not resampled (intervals too narrow)",
    ),
    Mutant(
        "stats-no-seed-resampling",
        "pvr_gym/bench/stats.py",
        "s_idx = rng.integers(S, size=(reps, T, S))",
        "s_idx = np.broadcast_to(np.arange(S), (reps, T, S))",
        (f"{CORE}::test_bootstrap_intervals_agree_with_rliable_with_several_episodes_per_run",),
        "training seeds are not resampled (the between-seed variance is ignored)",
    ),
    Mutant(
        "prob-improvement-pooled-replicates",
        "pvr_gym/bench/stats.py",
        "gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-1, -2))",
        "gt = (x[..., :, None] > y[..., None, :]).mean(axis=None)",
        (f"{CORE}::test_paired_intervals_resample_each_replicate_not_the_pooled_point",),
        "P(A > B) pooled over all bootstrap replicates (its interval collapses)",
    ),
    Mutant(
        "difference-pooled-replicates",
        "pvr_gym/bench/stats.py",
        "lambda x, y: x.mean(axis=(-1, -2)) - y.mean(axis=(-1, -2))",
        "lambda x, y: x.mean(axis=(-1, -2)) - y.mean(axis=None)",
        (f"{CORE}::test_paired_intervals_resample_each_replicate_not_the_pooled_point",),
        "a paired difference's reference side pooled over all replicates (interval too narrow)",
    ),
    Mutant(
        "validation-skips-drops-and-differences",
        "pvr_gym/board/validate.py",
        '("tasks", "seeds", "episodes_per_run", "aggregates", "drops", "differences")',
        '("tasks", "seeds", "episodes_per_run", "aggregates")',
        (f"{CORE}::test_tampered_drops_differences_and_factors_are_refused",),
        "a submission's drops and method differences are never recomputed",
    ),
    Mutant(
        "validation-skips-factors",
        "pvr_gym/board/validate.py",
        '_compare(data["factors"], recomputed["factors"], "$.factors", problems)',
        "pass",
        (f"{CORE}::test_tampered_drops_differences_and_factors_are_refused",),
        "a submission's per-factor aggregates are never recomputed",
    ),
    Mutant(
        "board-te-gain-sign",
        "pvr_gym/board/rows.py",
        '"te_gain": table.difference((te, "clean"), ("global", "clean"))["mean_diff"],',
        '"te_gain": table.difference(("global", "clean"), (te, "clean"))["mean_diff"],',
        (
            f"{CORE}::test_summary_and_board_columns_equal_values_computed_by_hand",
            "tests/test_companion_suite.py::test_the_te_gain_of_a_base_row_comes_from_its_companion_on_the_same_starts",
        ),
        "the board's TE gain has its sign flipped",
    ),
    Mutant(
        "board-te-gain-across-tasks-sign",
        "pvr_gym/board/rows.py",
        'x = table.across_tasks((te, "clean"), ("global", "clean"))',
        'x = table.across_tasks(("global", "clean"), (te, "clean"))',
        ("tests/test_companion_suite.py::test_a_suite_of_many_tasks_reads_the_te_gain_with_tasks_as_the_sample",),
        "the board's across-task TE gain has its sign flipped",
    ),
    Mutant(
        "results-without-dedup",
        "pvr_gym/bench/jobs.py",
        "            if key in seen:\n",
        "            if False:\n",
        (f"{CORE}::test_results_folder_reads_each_episode_once_across_its_logs",),
        "an episode logged twice (a resumed or retried job) counts twice",
    ),
    Mutant(
        "pipeline-never-reuses",
        "baselines/pipeline.py",
        "policy = learner.load(out, envs) if reuse and is_saved_policy(out) else None",
        "policy = None",
        ("tests/test_learners.py::test_the_pipeline_trains_then_reuses_whatever_learner_the_config_names",),
        "a resumed benchmark retrains every policy it already saved (and a changed scene goes unnoticed)",
    ),
    Mutant(
        "policy-file-unpickled",
        "baselines/bc.py",
        'saved = torch.load(path, map_location="cpu", weights_only=True)',
        'saved = torch.load(path, map_location="cpu", weights_only=False)',
        ("tests/test_learning.py::test_policy_files_never_run_code",),
        "a policy.pt someone sent runs its payload when a results folder is loaded",
    ),
    Mutant(
        "weights-loaded-from-the-users-path",
        "pvr_gym/encoders/__init__.py",
        "backbone = spec.build(spec, path, arch_kwargs)",
        "backbone = spec.build(spec, user_path if path is not None else None, arch_kwargs)",
        ("tests/test_weights_trust.py::test_a_file_swapped_between_hash_and_load_is_never_loaded",),
        "the hash and the load read two opens of the file: a swap in between is loaded, trusted",
    ),
    Mutant(
        "onnx-cache-trusted-without-its-mac",
        "pvr_gym/encoders/runtime.py",
        'if session is not None and record.get("mac") != graph_mac(session.model, key):',
        "if False:",
        ("tests/test_runtime.py::test_a_planted_graph_that_knows_its_inputs_is_never_used",),
        "a graph planted in a shared home that fools the numeric check is used (features of frames x0.1)",
    ),
    Mutant(
        "onnx-cache-trusted-on-its-record",
        "pvr_gym/encoders/runtime.py",
        '            if worst <= ONNX_TOLERANCE:\n                return session, "cached"',
        '            if True:\n                return session, "cached"',
        ("tests/test_runtime.py::test_a_cached_numerically_wrong_graph_with_a_valid_mac_is_exported_again",),
        "a cached ONNX graph that no longer matches PyTorch is used silently",
    ),
    Mutant(
        "verification-draw-unchecked",
        "pvr_gym/board/verification_record.py",
        "    if jobs != expected:",
        "    if False:",
        ("tests/test_leaderboard.py::test_a_hand_written_verification_record_fails_the_build",),
        "a hand-picked verification sample shows as verified on the board",
    ),
    Mutant(
        "verification-seed-chosen",
        "pvr_gym/board/verification_record.py",
        '        if v["seed"] != derive_seed(canonical, nonce):',
        "        if False:",
        ("tests/test_leaderboard.py::test_a_chosen_seed_is_refused",),
        "a seed searched for a draw that misses the altered episodes is accepted",
    ),
    Mutant(
        "verification-unbound",
        "pvr_gym/board/verification_record.py",
        '    if v.get("submission_canonical_sha256") != canonical_sha256(submission):',
        "    if False:",
        ("tests/test_leaderboard.py::test_a_record_of_other_content_is_stale_and_the_row_not_verified",),
        "a record re-pointed at an edited submission still shows it verified",
    ),
    Mutant(
        "verify-tolerant-on-own-kind",
        "pvr_gym/board/verify.py",
        "    if own_kind and not version_differences:",
        "    if False:",
        ("tests/test_machine_kind.py::test_judge_is_exact_on_the_submissions_kind_and_sized_elsewhere",),
        "a rerun on the submission's own machine kind that differs is called within tolerance",
    ),
    Mutant(
        "kind-ignores-isa",
        "pvr_gym/bench/machine.py",
        'KIND_FIELDS = ("arch", "cpu_model", "isa", "cpus",',
        'KIND_FIELDS = ("arch", "cpu_model", "cpus",',
        ("tests/test_machine_kind.py::test_machine_kind_records_the_cpu_and_ignores_the_kernel_build",),
        "an AVX2 and an AVX-512 host count as one kind, so a cross-kind flip refutes an honest submission",
    ),
    Mutant(
        "submission-provenance-unchecked",
        "pvr_gym/board/validate.py",
        "    problems = _protocol_problems(data) + _provenance_problems(data)",
        "    problems = _protocol_problems(data)",
        ("tests/test_leaderboard.py::test_relabelled_or_unregistered_submissions_are_refused",),
        "Lite2's records relabelled as another PVR are ranked",
    ),
    Mutant(
        "ranking-letters-ignore-resolved-pairs",
        "pvr_gym/bench/ranking.py",
        "            split += [g - {x}, g - {y}] if x in g and y in g else [g]",
        "            split += [g]",
        ("tests/test_power_and_ranking.py::test_group_letters_by_hand",),
        "every PVR shares one letter: the board says nothing is told apart when it is",
    ),
    Mutant(
        "pool-ceiling-without-ladder",
        "pvr_gym/bench/task_pool.py",
        "            if rung + 1 < len(rules.ladder):\n                continue\n",
        "",
        (
            "tests/test_task_pool.py::test_a_task_at_the_ceiling_climbs_down_the_demo_ladder_until_it_is_off_it",
            "tests/test_task_survey_script.py::test_the_survey_climbs_the_ladder_checks_the_severities_and_does_nothing_twice",
        ),
        "a task at the ceiling is left out at its first demo count: the across-task pool shrinks to the hard tasks",
    ),
    Mutant(
        "paper-verdict-ignores-the-paper-effect",
        "pvr_gym/board/paper.py",
        "    if lo > effect or hi < effect:\n        if (effect > 0 and hi < 0)",
        "    if False:\n        if (effect > 0 and hi < 0)",
        ("tests/test_paper_page.py::test_the_verdict_says_what_the_interval_shows",),
        "a measurement that excludes the paper's effect is called 'not resolved' instead of 'contradicts'",
    ),
]


def restore_leftovers() -> list[str]:
    """Put back any file a killed run left mutated (its original sits next to it with BACKUP_SUFFIX)."""
    restored = []
    for backup in ROOT.rglob(f"*{BACKUP_SUFFIX}"):
        original = backup.with_name(backup.name[: -len(BACKUP_SUFFIX)])
        original.write_bytes(backup.read_bytes())
        backup.unlink()
        restored.append(str(original.relative_to(ROOT)))
    return restored


def pytest(tests: tuple[str, ...], timeout: float) -> tuple[int, float]:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", *tests]
    t0 = time.perf_counter()
    try:
        rc = subprocess.run(cmd, cwd=ROOT, capture_output=True, timeout=timeout).returncode
    except subprocess.TimeoutExpired:
        rc = -1
    return rc, time.perf_counter() - t0


def run_mutant(m: Mutant, timeout: float) -> tuple[str, float]:
    """'killed', 'survived' or 'error: ...' (the snippet is gone, or the tests timed out)."""
    path = ROOT / m.path
    source = path.read_text()
    if source.count(m.old) != 1:
        return (
            f"error: the snippet occurs {source.count(m.old)} times in {m.path} (the code moved: update the mutant)",
            0.0,
        )
    backup = path.with_name(path.name + BACKUP_SUFFIX)
    backup.write_text(source)
    try:
        path.write_text(source.replace(m.old, m.new))
        rc, seconds = pytest(m.tests, timeout)
    finally:
        path.write_text(source)
        backup.unlink()
    if rc == 1:
        return "killed", seconds
    if rc == 0:
        return "survived", seconds
    return f"error: pytest exit {rc}" + (" (timeout)" if rc == -1 else ""), seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutants to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--timeout", type=float, default=300, help="seconds per mutant's tests (default 300)")
    parser.add_argument(
        "--skip-baseline",
        action="store_true",
        help="do not first run the targeted tests unmutated (when the full test suite has just passed, as in .ci/run)",
    )
    args = parser.parse_args(argv)
    if args.list:
        for m in MUTANTS:
            print(f"{m.name:40s} {m.path}: {m.why}")
        return 0
    known = {m.name: m for m in MUTANTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        parser.error(f"unknown mutant(s) {', '.join(unknown)}; valid: {', '.join(known)}")
    chosen = [known[n] for n in args.names] if args.names else MUTANTS
    for path in restore_leftovers():
        print(f"restored {path} (left mutated by a killed run)")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally blocks: restore the file

    targets = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
    if not args.skip_baseline:
        rc, seconds = pytest(targets, args.timeout * 2)
        print(
            f"unmutated: the {len(targets)} targeted test selections {'pass' if rc == 0 else 'FAIL'} ({seconds:.0f} s)"
        )
        if rc != 0:
            print("fix the tests (or the code) first: a mutant cannot be judged against failing tests")
            return 1
    t0, failed = time.perf_counter(), 0
    print(f"{'mutant':40s} {'result':10s} {'s':>5s}  what it breaks")
    for m in chosen:
        outcome, seconds = run_mutant(m, args.timeout)
        failed += outcome != "killed"
        print(f"{m.name:40s} {outcome:10s} {seconds:5.0f}  {m.why}", flush=True)
    print(f"{len(chosen) - failed}/{len(chosen)} killed in {time.perf_counter() - t0:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
