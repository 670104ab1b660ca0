"""The benchmark: suites, statistics, running and resuming, reports, Ray sweeps."""

import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pvr_gym.bench import ScoreTable, get_suite, iqm, prob_improvement, summarize
from pvr_gym.bench.runner import read_records
from pvr_gym.data import DEMO_SEED_BASE

pytest.importorskip("imitation", reason="install with scripts/setup.sh")


def _records(rates, episodes=10, seeds=(0, 1, 2), tasks=("A", "B"), condition="clean"):
    """Synthetic records: method -> success rate; episode e succeeds iff e < rate * episodes."""
    out = []
    for method, rate in rates.items():
        for t in tasks:
            for s in seeds:
                for e in range(episodes):
                    out.append(
                        {
                            "task": t,
                            "method": method,
                            "seed": s,
                            "condition": condition,
                            "episode_seed": 10_000 * s + e,
                            "success": e < round(rate * episodes),
                            "steps": 10,
                        }
                    )
    return out


def test_iqm_and_probability_of_improvement_by_hand():
    assert iqm(np.arange(8)) == pytest.approx(3.5)  # mean of 2, 3, 4, 5
    assert iqm([0, 0, 0, 1, 1, 1, 100, -100]) == pytest.approx(0.5)
    ones, zeros = np.ones((2, 3)), np.zeros((2, 3))
    assert prob_improvement(ones, zeros) == 1.0 and prob_improvement(zeros, ones) == 0.0
    assert prob_improvement(ones, ones) == 0.5


def test_score_table_means_intervals_and_paired_differences():
    records = _records({"plain": 0.5, "te": 0.8}) + _records({"plain": 0.3, "te": 0.8}, condition="texture")
    table = ScoreTable.from_records(records)
    agg = table.aggregate("te", "clean", reps=300)
    est, lo, hi = agg["mean"]
    assert est == pytest.approx(0.8) and lo <= est <= hi
    assert agg["per_task"] == {"A": pytest.approx(0.8), "B": pytest.approx(0.8)}
    diff = table.difference(("te", "clean"), ("plain", "clean"), reps=300)
    assert diff["mean_diff"][0] == pytest.approx(0.3) and diff["mean_diff"][1] > 0  # paired: a clear gain
    same = table.difference(("te", "clean"), ("te", "clean"), reps=100)
    assert same["mean_diff"] == (0.0, 0.0, 0.0)
    summary = summarize(records, reps=200)
    assert summary["drops"]["plain"]["texture"][0] == pytest.approx(0.2)
    assert summary["aggregates"]["te"]["texture"]["mean"][0] == pytest.approx(0.8)


def test_incomplete_records_are_refused():
    records = _records({"plain": 0.5})
    with pytest.raises(ValueError, match="uneven episode counts"):
        ScoreTable.from_records(records[:-1])


def test_suites_are_hashed_paired_and_validated():
    quick = get_suite("quick")
    assert quick.hash == get_suite("quick").hash
    import dataclasses

    assert dataclasses.replace(quick, episodes=7).hash != quick.hash
    seeds = quick.episode_seeds(0)
    assert len(seeds) == quick.episodes and max(seeds) < DEMO_SEED_BASE
    paper = get_suite("paper")
    assert len(paper.tasks) == 10 and paper.demos == 25 and len(paper.seeds) == 5
    assert {c.name for c in paper.conditions} == {"clean", "texture", "light"}
    with pytest.raises(
        ValueError,
        match="unknown suite .fast.; valid suites: smoke, quick, standard, robustness, rank, rank-te, paper, ct, video",
    ):
        get_suite("fast")


SMOKE_PROGRESS: list[str] = []  # the progress lines of the module's smoke run


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    from pvr_gym.bench import run_suite

    home = tmp_path_factory.mktemp("home")
    mp = pytest.MonkeyPatch()
    mp.setenv("PVR_GYM_HOME", str(home))
    out = tmp_path_factory.mktemp("results") / "smoke"
    SMOKE_PROGRESS.clear()
    summary = run_suite(get_suite("smoke"), out, progress=SMOKE_PROGRESS.append)
    yield out, summary, mp
    mp.undo()


@pytest.fixture(scope="module")
def smoke_rerun(smoke_run, tmp_path_factory):
    """The smoke suite run again from scratch (retrained, re-evaluated), as a sweep on a local Ray instance
    where Ray is installed: the reproducibility test checks it, the verification test reuses it as its rerun."""
    from pvr_gym.bench import run_suite

    base = tmp_path_factory.mktemp("rerun")
    try:
        import ray  # noqa: F401
    except ImportError:  # no Ray: the rerun is local
        return base / "local", run_suite(get_suite("smoke"), base / "local"), False
    return base / "ray", run_suite(get_suite("smoke"), base / "ray", ray_address="local"), True


def test_smoke_suite_runs_end_to_end(smoke_run):
    out, summary, _ = smoke_run
    suite = get_suite("smoke")
    expected = len(suite.tasks) * len(suite.methods) * len(suite.seeds) * len(suite.conditions) * suite.episodes
    assert len(summary["records"]) == expected
    assert summary["suite"]["hash"] == suite.hash and summary["pvr"]["weights_sha256"]
    assert set(summary["aggregates"]) == {m.name for m in suite.methods}
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["aggregates"] == json.loads(json.dumps(summary["aggregates"]))
    # Every method was evaluated on the same episode seeds (paired), none of them a demo seed.
    seeds_by_method = {}
    for r in summary["records"]:
        seeds_by_method.setdefault((r["method"], r["condition"]), set()).add(r["episode_seed"])
        assert r["episode_seed"] < DEMO_SEED_BASE
    assert len({frozenset(v) for v in seeds_by_method.values()}) == 1
    texture = [r for r in summary["records"] if r["condition"] == "texture"]
    assert all(r["perturbation"]["values"]["texture"]["seed"] % 2 == 1 for r in texture)  # eval split


def test_pvr_gym_train_trains_and_evaluates_what_the_benchmark_did(smoke_run, tmp_path, capsys):
    """One train-and-evaluate path: ``pvr-gym train`` with a suite job's recipe on the same demos saves the
    job's policy, bit for bit, and its evaluation of the same starts gives the job's records."""
    import torch

    from pvr_gym.cli import main

    out, summary, _ = smoke_run
    suite = get_suite("smoke")
    starts = suite.episode_seeds(0)
    argv = ["train", "--task", suite.tasks[0], "--n", str(suite.demos), "--size", str(suite.image_size)]
    argv += ["--render-profile", suite.render_profile, "--runtime", suite.runtime, "--te", "--seed", "0"]
    argv += [
        "--batches",
        str(suite.n_batches),
        "--batch-size",
        str(suite.batch_size),
        "--num-envs",
        str(suite.num_envs),
    ]
    argv += ["--episodes", str(len(starts)), "--eval-seed", str(starts[0]), "--out", str(tmp_path / "cli")]
    assert starts == list(range(starts[0], starts[0] + len(starts)))
    assert main(argv) == 0
    job = torch.load(out / "policies" / suite.tasks[0] / "global+te" / "seed0" / "policy.pt", weights_only=True)
    cli = torch.load(tmp_path / "cli" / "policy.pt", weights_only=True)
    assert job.keys() == cli.keys()
    for k in job["state_dict"]:
        torch.testing.assert_close(cli["state_dict"][k], job["state_dict"][k], rtol=0, atol=0)
    evaluated = [
        (r["episode_seed"], r["success"], r["steps"]) for r in json.loads((tmp_path / "cli" / "eval.json").read_text())
    ]
    recorded = sorted(
        (r["episode_seed"], r["success"], r["steps"])
        for r in summary["records"]
        if r["method"] == "global+te" and r["condition"] == "clean"
    )
    assert evaluated == recorded and "trained global (te)" in capsys.readouterr().out


def test_killed_run_resumes_without_loss_or_duplicates(smoke_run):
    from pvr_gym.bench import Job, run_job

    out, summary, _ = smoke_run
    suite = get_suite("smoke")
    log = out / "results.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:-3]) + "\n" + lines[-3][: len(lines[-3]) // 2])  # a kill mid-write
    task, method, seed = suite.tasks[0], suite.methods[-1], suite.seeds[0]
    evaluated = run_job(Job(suite, task, method, seed, out))
    assert evaluated == 3  # only what was lost; the trained policy is reused, not retrained
    records = read_records(log)
    keys = [(r["task"], r["method"], r["seed"], r["condition"], r["episode_seed"]) for r in records]
    assert len(keys) == len(set(keys)) == len(summary["records"])
    assert run_job(Job(suite, task, method, seed, out)) == 0  # finished parts are never recomputed


def test_results_folder_from_another_suite_is_refused(smoke_run):
    import dataclasses

    from pvr_gym.bench.runner import ResultsFolder

    out, _, _ = smoke_run
    other = dataclasses.replace(get_suite("smoke"), episodes=3)
    with pytest.raises(ValueError, match="holds results of suite 'smoke'.*use another --out"):
        ResultsFolder(out, other, "efficientnet-lite2", None, "cpu")


def test_report_writes_tables_and_plots(smoke_run):
    from pvr_gym.bench import report

    out, _, _ = smoke_run
    text, paths = report(out)
    assert "| method | condition | mean success | IQM |" in text and "DrawerOpen" in text
    for p in paths:
        assert p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG"


def test_bad_names_fail_before_any_work(tmp_path):
    from pvr_gym.cli import main

    assert main(["bench", "--suite", "nope", "--out", str(tmp_path / "x")]) == 2
    assert main(["bench", "--suite", "smoke", "--pvr", "dinov9", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_a_second_run_on_ray_reproduces_the_first_and_the_check_says_so(smoke_run, smoke_rerun):
    """The suite run again from scratch (retrained, re-evaluated), here as a sweep on a local Ray instance
    (one rerun serves both checks: the distributed path and reproducibility), gives identical records."""
    from pvr_gym.bench.reference import compare

    folder, again, on_ray = smoke_rerun
    if on_ray:
        assert sorted(p.name for p in (folder / "jobs").glob("*.jsonl")) == [
            "DrawerOpen-global+te-s0.jsonl",
            "DrawerOpen-global-s0.jsonl",
        ]
    first = smoke_run[1]["records"]
    outcome = lambda rs: sorted((r["method"], r["condition"], r["episode_seed"], r["success"], r["steps"]) for r in rs)  # noqa: E731
    assert outcome(again["records"]) == outcome(first)  # retrained and re-evaluated: identical
    report = compare(again["records"], first)
    assert report.verdict == "identical" and report.identical == report.episodes == len(again["records"])
    # What a user sees while it runs: stages, counts, successes so far and an ETA.
    text = "\n".join(SMOKE_PROGRESS)
    assert "prepare DrawerOpen" in text and "train DrawerOpen global+te s0" in text and "evaluated DrawerOpen" in text
    assert "left]" in text and f"episodes {len(first)}/{len(first)}" in text
    # A different outcome is told apart: every success flipped is "different".
    flipped = [{**r, "success": not r["success"]} for r in again["records"]]
    assert compare(flipped, first).verdict == "different"
    assert compare(again["records"][:-1], first).verdict == "incomplete"


def test_ray_plan_trains_each_causal_transformer_once():
    """On Ray, the jobs of one (ct method, seed) wait for the first, which trains the shared model."""
    from pvr_gym.bench.distributed import job_plan
    from pvr_gym.bench.runner import job_list

    suite = get_suite("ct")
    jobs = job_list(suite)
    plan = job_plan(jobs)
    trainers = {(m.name, s): i for i, ((_, m, s), w) in enumerate(zip(jobs, plan, strict=True)) if w is None}
    assert len(trainers) == len(suite.methods) * len(suite.seeds)  # one per model, not one per task
    for (task, method, seed), wait_for in zip(jobs, plan, strict=True):
        if wait_for is not None:
            assert wait_for == trainers[(method.name, seed)] and jobs[wait_for][0] != task
    assert job_plan(job_list(get_suite("quick"))) == [None] * len(job_list(get_suite("quick")))


def test_statistics_agree_with_rliable_on_the_same_scores():
    """IQM, mean, probability of improvement and stratified-bootstrap intervals against rliable
    (Agarwal et al.'s reference implementation), on run scores of a one-episode-per-run table (where
    the seeds-then-episodes bootstrap reduces to rliable's stratified bootstrap over runs)."""
    rliable_metrics = pytest.importorskip("rliable.metrics")
    rliable_library = pytest.importorskip("rliable.library")

    rng = np.random.default_rng(7)
    tasks, seeds = 4, 12
    x = rng.random((tasks, seeds))
    y = np.clip(x + rng.normal(0.1, 0.2, (tasks, seeds)), 0, 1)
    # rliable takes [runs, tasks]; ours [tasks, seeds]
    assert iqm(x) == pytest.approx(rliable_metrics.aggregate_iqm(x.T))
    assert prob_improvement(y, x) == pytest.approx(rliable_metrics.probability_of_improvement(y.T, x.T))

    table = ScoreTable(
        [f"t{i}" for i in range(tasks)],
        list(range(seeds)),
        1,
        {("a", "clean"): x[..., None], ("b", "clean"): y[..., None]},
    )
    ours = table.aggregate("a", "clean", reps=4000)
    _, ci = rliable_library.get_interval_estimates(
        {"a": x.T}, lambda s: np.array([rliable_metrics.aggregate_mean(s), rliable_metrics.aggregate_iqm(s)]), reps=4000
    )
    (mean_lo, iqm_lo), (mean_hi, iqm_hi) = ci["a"]
    assert ours["mean"][0] == pytest.approx(x.mean())
    # Different random draws: the percentile intervals agree to Monte-Carlo error, not bit for bit.
    assert ours["mean"][1] == pytest.approx(mean_lo, abs=0.02) and ours["mean"][2] == pytest.approx(mean_hi, abs=0.02)
    assert ours["iqm"][1] == pytest.approx(iqm_lo, abs=0.03) and ours["iqm"][2] == pytest.approx(iqm_hi, abs=0.03)


def test_progress_eta_prices_episodes_while_they_run(monkeypatch):
    """Mid-evaluation, the ETA counts the episodes still to run at the seconds per episode so far."""
    import types

    from pvr_gym.bench import progress

    clock = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: clock[0])
    lines: list[str] = []
    p = progress.SuiteProgress(total_tasks=1, total_trainings=1, total_episodes=10, write=lines.append)
    p.begin("prepare"), clock.__setitem__(0, 100.0), p.end("prepare")
    p.begin("train"), clock.__setitem__(0, 120.0), p.end("train")
    p.begin("episode")
    clock[0] = 140.0
    p.episodes("BinPicking global s0 clean", [types.SimpleNamespace(success=True)] * 4)  # 5 s per episode
    w, typical = progress.EPISODE_PRIOR_WEIGHT, progress.DEFAULT_SECONDS["episode"]
    per = (20.0 + w * typical) / (4 + w)  # the run's 5 s per episode, blended with the typical price
    assert p.eta() == pytest.approx(6 * per)
    assert "episodes 4/10 (4 successes)" in lines[-1] and f"~{int(round(6 * per)) // 60}:" in lines[-1]
    clock[0] = 170.0
    p.end("episode", count=0)
    assert p.spent["episode"] == 50.0 and p.done["episode"] == 4


def test_progress_eta_does_not_jump_when_the_first_parallel_episode_ends(monkeypatch):
    """Four episodes run at once; the first ends after the whole 23 s of its batch. Pricing it at 23 s
    per episode would quadruple the ETA; the blend keeps it near the typical price."""
    import types

    from pvr_gym.bench import progress

    clock = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: clock[0])
    p = progress.SuiteProgress(total_tasks=0, total_trainings=0, total_episodes=48, write=lambda _m: None)
    before = p.eta()
    p.begin("episode")
    clock[0] = 23.0
    p.episodes("BinPicking global s0 clean", [types.SimpleNamespace(success=True)])
    assert p.eta() < 1.5 * before  # naive spent/done: 47 x 23 s = 4.5x before
    clock[0] = 23.0 + 27 * 20.0  # then 27 more at 20 s each: the run's own price takes over
    p.episodes("BinPicking global s0 clean", [types.SimpleNamespace(success=False)] * 27)
    assert p.eta() == pytest.approx(20 * 19.0, rel=0.1)


def test_a_suite_slice_runs_only_the_named_jobs_and_names_bad_choices():
    from pvr_gym.bench import get_suite
    from pvr_gym.bench.jobs import job_list
    from pvr_gym.bench.progress import SuiteProgress

    paper = get_suite("paper")
    jobs = job_list(paper, tasks=["BinPicking"], methods=["global+te", "afa+te"], seeds=[0])
    assert [(t, m.name, s) for t, m, s in jobs] == [("BinPicking", "global+te", 0), ("BinPicking", "afa+te", 0)]
    tracker = SuiteProgress.for_suite(paper, set(), lambda _m: None, jobs)
    assert tracker.total == {"prepare": 1, "train": 2, "episode": 2 * 3 * 20}
    with pytest.raises(ValueError, match=r"method\(s\) \['afa'\] not in suite 'paper'; valid: global, global\+flare"):
        job_list(paper, methods=["afa"])
    with pytest.raises(ValueError, match=r"seed\(s\) \[9\]"):
        job_list(paper, seeds=[9])


def test_factor_aggregates_pool_severities_and_pair_methods_by_hand():
    """Per-factor means, retained shares and method differences against values computed by hand."""
    from pvr_gym.bench.stats import summarize

    rng = np.random.default_rng(0)
    p = {
        ("global+te", "clean"): 0.7,
        ("afa+te", "clean"): 0.7,
        ("global+te", "texture-2"): 0.2,
        ("afa+te", "texture-2"): 0.4,
        ("global+te", "texture-4"): 0.0,
        ("afa+te", "texture-4"): 0.3,
        ("global+te", "light-3"): 0.5,
        ("afa+te", "light-3"): 0.5,
    }
    records, success = [], {}
    for (method, condition), rate in p.items():
        for task in ("A", "B"):
            for seed in (0, 1):
                for e in range(10):
                    ok = bool(rng.uniform() < rate)
                    success.setdefault((method, condition), []).append(ok)
                    records.append(
                        {
                            "task": task,
                            "method": method,
                            "seed": seed,
                            "condition": condition,
                            "episode_seed": 10_000 * seed + e,
                            "success": ok,
                            "steps": 1,
                        }
                    )
    out = summarize(records, reps=500)["factors"]
    assert set(out) == {"texture", "light", "perturbed"}
    assert out["texture"]["conditions"] == ["texture-2", "texture-4"]
    mean = {k: float(np.mean(v)) for k, v in success.items()}
    for m in ("global+te", "afa+te"):
        tex = (mean[(m, "texture-2")] + mean[(m, "texture-4")]) / 2
        est, lo, hi = out["texture"]["methods"][m]["mean"]
        assert est == pytest.approx(tex) and lo <= est <= hi
        kept = out["texture"]["methods"][m]["retained"]
        assert kept[0] == pytest.approx(tex / mean[(m, "clean")])
        allp = np.mean([mean[(m, c)] for c in ("texture-2", "texture-4", "light-3")])
        assert out["perturbed"]["methods"][m]["mean"][0] == pytest.approx(allp)
    (diff,) = out["texture"]["differences"]
    assert (diff["a"], diff["b"]) == ("afa+te", "global+te")
    want = (mean[("afa+te", "texture-2")] + mean[("afa+te", "texture-4")]) / 2 - (
        mean[("global+te", "texture-2")] + mean[("global+te", "texture-4")]
    ) / 2
    est, lo, hi = diff["mean_diff"]
    assert est == pytest.approx(want) and lo <= est <= hi and lo > 0  # a 25-point gap over 80 pairs resolves


def test_a_second_writer_is_refused_and_a_killed_ones_lock_does_not_block(tmp_path, capsys):
    import signal
    import sys

    from pvr_gym.bench.lock import FolderInUseError, writer_lock
    from pvr_gym.cli import main

    out = tmp_path / "run"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pvr_gym.bench.lock import writer_lock\n"
            f"with writer_lock({str(out / 'results.jsonl')!r}):\n    print('held', flush=True); time.sleep(120)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderInUseError, match=rf"is being written by another run \(pid {holder.pid} on host "):
            with writer_lock(out / "results.jsonl"):
                pass
        assert main(["bench", "--suite", "smoke", "--out", str(out)]) == 2
        assert f"pid {holder.pid}" in capsys.readouterr().err
        assert not (out / "meta.json").exists()  # refused before writing anything
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with writer_lock(out / "results.jsonl"), writer_lock(out / "results.jsonl"):  # re-entrant in one process
        pass


def test_verify_reruns_a_drawn_sample_identical_refutes_a_flipped_episode_and_refuses_other_weights(
    smoke_run, smoke_rerun, tmp_path, capsys
):
    from pvr_gym.bench import summarize
    from pvr_gym.board import leaderboard
    from pvr_gym.board.verification_record import canonical_sha256, derive_seed
    from pvr_gym.board.verify import NotRecordable, VerificationRefused, audit, draw, record, verify
    from pvr_gym.cli import main

    out, _, _ = smoke_run
    genuine = json.loads((out / "summary.json").read_text())
    sub = tmp_path / "genuine.json"
    sub.write_text(json.dumps(genuine))
    # The rerun folder: the smoke suite retrained and re-evaluated from scratch (the fixture), so verify
    # compares a real rerun without training it a third time. (The plugin journey verifies from scratch.)
    work = tmp_path / "rerun"
    shutil.copytree(smoke_rerun[0], work)
    # The draw depends only on the seed (printed by the verifier, so anyone can repeat it).
    assert draw(genuine["records"], 1, 1, seed=5) == draw(genuine["records"], 1, 1, seed=5)
    assert len({json.dumps(draw(genuine["records"], 1, 1, seed=s)) for s in range(8)}) > 1
    v = verify(sub, jobs=2, episodes=2, workdir=work)  # smoke: 2 jobs x 2 episodes = every episode
    assert v.verdict == "identical" and v.episodes == len(genuine["records"]) and not v.differing, v.format()
    assert v.fresh and len(v.nonce) == 32 and v.seed == derive_seed(canonical_sha256(genuine), v.nonce)

    # One episode's outcome flipped, the aggregates recomputed to match: validation cannot tell, a rerun can.
    forged = json.loads(json.dumps(genuine))
    victim = forged["records"][3]
    victim["success"] = not victim["success"]
    forged.update(json.loads(json.dumps(summarize(forged["records"]))))
    sub_forged = tmp_path / "forged.json"
    sub_forged.write_text(json.dumps(forged))
    assert leaderboard.validate(sub_forged) == []
    refuted = verify(sub_forged, jobs=2, episodes=2, workdir=work)  # reuses the rerun: no retraining
    assert refuted.verdict == "refuted"
    # A given seed repeats a draw and is never a record the board counts.
    repeat = verify(sub_forged, jobs=2, episodes=2, seed=3, workdir=work)
    with pytest.raises(NotRecordable, match="--seed or --nonce"):
        record(repeat, root=tmp_path / "lb-none")
    (d,) = refuted.differing
    assert (d["method"], d["condition"], d["episode_seed"]) == (
        victim["method"],
        victim["condition"],
        victim["episode_seed"],
    )
    assert (
        main(
            [
                "leaderboard",
                "verify",
                str(sub_forged),
                "--jobs",
                "2",
                "--episodes",
                "2",
                "--seed",
                "3",
                "--workdir",
                str(work),
                "--no-record",
            ]
        )
        == 1
    )
    assert f"episode {victim['episode_seed']}" in capsys.readouterr().out

    # The board shows each verification; a refuted submission is listed and not ranked. One row per PVR,
    # suite version and weights: the forged copy of the genuine row goes on a board of its own.
    board, forged_board = tmp_path / "lb", tmp_path / "lb-forged"
    for b in (board, forged_board):
        (b / "submissions").mkdir(parents=True)
    paths = [leaderboard.submit(sub, root=board), leaderboard.submit(sub_forged, root=forged_board)]
    with pytest.raises(leaderboard.SubmissionError, match=f"duplicates {paths[0].name}"):
        leaderboard.submit(sub_forged, root=board)
    record(dataclasses.replace(v, submission=paths[0].name), root=board)
    record(dataclasses.replace(refuted, submission=paths[1].name), root=forged_board)
    for b in (board, forged_board):
        leaderboard.build(root=b)
    rows = [line for line in (board / "README.md").read_text().splitlines() if "| smoke v" in line]
    assert rows[0].startswith("| 1 |") and "identical: 2 job(s)" in rows[0] and f"nonce {v.nonce[:8]}" in rows[0]
    rows = [line for line in (forged_board / "README.md").read_text().splitlines() if "| smoke v" in line]
    assert rows[0].startswith("| - |") and "refuted: 2 job(s)" in rows[0]

    # A hand-written "identical" record for the forged submission, bound to its content, with the derived
    # seed, the right draw and counts: every static check passes, and the board would show it verified.
    # The recheck reruns the record's draw and CI's audit a fresh one; both refuse it. (The reruns reuse
    # `work`, a real rerun of these episodes, so nothing is retrained here.)
    from pvr_gym.board.files import sha256_of
    from pvr_gym.board.verify import recheck

    canonical = canonical_sha256(json.loads(paths[1].read_text()))
    hand = dataclasses.replace(
        v,
        submission=paths[1].name,
        submission_sha256=sha256_of(paths[1]),
        submission_canonical_sha256=canonical,
        seed=derive_seed(canonical, v.nonce),
    )
    record(hand, root=forged_board)
    leaderboard.build(root=forged_board)
    assert (
        "identical: 2 job(s)"
        in [ln for ln in (forged_board / "README.md").read_text().splitlines() if "| smoke v" in ln][0]
    )
    checks, audits = tmp_path / "recheck", tmp_path / "audit"
    shutil.copytree(work, checks / f"{paths[0].stem}-seed{v.seed}")
    shutil.copytree(work, checks / f"{paths[1].stem}-seed{hand.seed}")
    for p in paths:
        shutil.copytree(work, audits / p.stem)
    good = {r.submission: r for r in recheck(root=board, workdir=checks)}[paths[0].name]
    assert good.agrees and good.rerun == "identical"
    # Made here, rerun here: held to the record exactly.
    assert good.rule.startswith("exact"), good.rule
    bad = {r.submission: r for r in recheck(root=forged_board, workdir=checks)}[paths[1].name]
    assert not bad.agrees and (bad.claimed, bad.rerun) == ("identical", "refuted"), bad.format()
    assert str(victim["episode_seed"]) in bad.format()
    check = ["leaderboard", "build", "--check", "--recheck", "--board", str(forged_board), "--workdir", str(checks)]
    assert main(check) == 1
    assert "CONTRADICTS THE RECORD" in capsys.readouterr().out
    # What .ci/run does: a fresh draw of every verified row, from a nonce nobody knew.
    (good_audit,) = audit(root=board, jobs=2, episodes=2, workdir=audits)
    assert good_audit.passed and good_audit.verification.nonce not in (v.nonce, refuted.nonce)
    assert (
        main(
            [
                "leaderboard",
                "audit",
                "--jobs",
                "2",
                "--episodes",
                "2",
                "--board",
                str(forged_board),
                "--workdir",
                str(audits),
            ]
        )
        == 1
    )
    out = capsys.readouterr().out
    assert "REFUTED" in out and "0 of 1 verified submission(s) stand" in out and "--nonce " in out

    other = json.loads(json.dumps(genuine))
    other["pvr"]["weights_sha256"] = "c" * 64
    sub_other = tmp_path / "other.json"
    sub_other.write_text(json.dumps(other))
    # Weights that are not the PVR's are refused before any rerun (the submission does not validate).
    with pytest.raises(VerificationRefused, match="weights cccccccccccc are not 'efficientnet-lite2''s"):
        verify(sub_other, workdir=tmp_path / "other-rerun")
    import torch

    gpu = json.loads(json.dumps(genuine))
    gpu["machine"] = {**gpu["machine"], "device": "cuda", "gpu": "NVIDIA H100"}
    sub_gpu = tmp_path / "gpu.json"
    sub_gpu.write_text(json.dumps(gpu))
    if not torch.cuda.is_available():
        with pytest.raises(VerificationRefused, match="ran on cuda \\(NVIDIA H100\\); this machine has no CUDA GPU"):
            verify(sub_gpu, workdir=tmp_path / "gpu-rerun")
    other["pvr"]["name"] = "not-a-pvr"
    sub_other.write_text(json.dumps(other))
    assert main(["leaderboard", "verify", str(sub_other), "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "cannot verify" in err and "'not-a-pvr' is not a registered PVR nor one of an installed plugin" in err


def test_a_lock_file_planted_as_a_symlink_is_never_written_through(tmp_path):
    from pvr_gym.bench.lock import FolderInUseError, writer_lock

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    log = tmp_path / "out" / "results.jsonl"
    log.parent.mkdir()
    (log.parent / "results.jsonl.lock").symlink_to(victim)
    with pytest.raises(FolderInUseError, match="symbolic link"):
        with writer_lock(log):
            pass
    assert victim.read_text() == "precious"


def _rec(e, success, steps=50):
    return {
        "task": "T",
        "method": "m",
        "seed": 0,
        "condition": "clean",
        "episode_seed": e,
        "success": success,
        "steps": steps,
    }


def test_contradictory_records_name_both_lines_and_non_records_their_line(tmp_path):
    from pvr_gym.bench.jobs import RecordsError, UnreadableLineWarning, all_records

    out = tmp_path / "r"
    (out / "jobs").mkdir(parents=True)
    log = out / "results.jsonl"
    log.write_text("\n".join(json.dumps(r) for r in [_rec(0, False, 175), _rec(1, True)]) + "\n")
    (out / "jobs" / "a.jsonl").write_text(json.dumps(_rec(1, True)) + "\n")  # the same outcome twice: fine
    assert len(all_records(out)) == 2
    (out / "jobs" / "b.jsonl").write_text(json.dumps(_rec(2, True)) + "\n" + json.dumps(_rec(0, True, 60)) + "\n")
    with pytest.raises(RecordsError, match=r"results.jsonl:1 says success=False.*b.jsonl:2 says success=True"):
        all_records(out)
    (out / "jobs" / "b.jsonl").unlink()
    for junk in ("{}", "123"):
        (out / "jobs" / "c.jsonl").write_text(json.dumps(_rec(3, True)) + "\n" + junk + "\n")
        with pytest.raises(RecordsError, match=r"c.jsonl:2: not an episode record"):
            all_records(out)
    (out / "jobs" / "c.jsonl").write_text('{"task": "T", "meth\n' + json.dumps(_rec(3, True)) + "\n")
    with pytest.warns(UnreadableLineWarning, match=r"c.jsonl:1: skipped a line that is not JSON"):
        assert len(all_records(out)) == 3


def test_method_options_are_protocol_and_reach_the_head(tmp_path, monkeypatch):
    """A method's head options (robustness v2's AFA dropout) change the suite's hash, are recorded in its
    definition, and build the trained policy's head; suites without options keep the hashes their
    committed submissions were made with, and a retired version still resolves."""
    import dataclasses

    from pvr_gym.baselines import load_policy
    from pvr_gym.bench import run_suite
    from pvr_gym.bench.suites import CLEAN, Method

    committed = min(  # v1's: robustness v2's submission sits beside it, and glob order is the filesystem's
        (json.loads(p.read_text())["suite"] for p in Path("leaderboard/submissions").glob("*-robustness-*.json")),
        key=lambda suite: suite["version"],
    )
    v1 = get_suite("robustness", committed["version"])
    assert v1.hash == committed["hash"] and "options" not in v1.to_dict()["methods"][1]
    v2 = get_suite("robustness")
    assert v2.version > v1.version and v2.method("afa+te").head_kwargs == {"dropout": 0.3}
    assert v2.to_dict()["methods"][1]["options"] == {"dropout": 0.3}
    stronger = dataclasses.replace(v2, methods=(v2.methods[0], Method("afa", "te", options=(("dropout", 0.5),))))
    assert stronger.hash != v2.hash
    with pytest.raises(ValueError, match="has no version 99; known versions: 1, 2"):
        get_suite("robustness", 99)

    monkeypatch.setenv("PVR_GYM_HOME", str(tmp_path / "home"))
    suite = dataclasses.replace(
        get_suite("smoke"),
        methods=(Method("afa", "te", options=(("embed_dim", 16), ("dropout", 0.5))),),
        conditions=(CLEAN,),
        episodes=1,
        n_batches=5,
    )
    out = tmp_path / "afa"
    run_suite(suite, out)
    policy, cfg, _ = load_policy(out / "policies" / "DrawerOpen" / "afa+te" / "seed0")
    assert cfg.head_kwargs == {"dropout": 0.5, "embed_dim": 16}
    assert policy.features_extractor.dropout.p == 0.5 and policy.features_extractor.afa.key.out_features == 16


@pytest.mark.parametrize("kind", ["symlink", "hardlink"])
@pytest.mark.parametrize("target", ["lock", "log"])
def test_lock_and_log_are_never_written_through_a_link(tmp_path, kind, target):
    """A results folder someone else can write must not aim pvr-gym's writes outside it: the lock and the
    log refuse a symbolic link and a hard link alike, and the file linked to is left as it was."""
    import types

    from pvr_gym.atomic import LinkedFileError
    from pvr_gym.bench.jobs import ResultsFolder
    from pvr_gym.bench.lock import FolderInUseError, writer_lock

    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    log = tmp_path / "out" / "results.jsonl"
    log.parent.mkdir()
    planted = log.parent / "results.jsonl.lock" if target == "lock" else log
    (planted.symlink_to if kind == "symlink" else planted.hardlink_to)(victim)
    reason = "symbolic link" if kind == "symlink" else "a hard link"
    if target == "lock":
        with pytest.raises(FolderInUseError, match=reason):
            with writer_lock(log):
                pass
    else:
        folder = types.SimpleNamespace(log=log, done=set())
        with pytest.raises(LinkedFileError, match=reason):
            ResultsFolder.append(folder, [_rec(0, True)])  # type: ignore[arg-type]
    assert victim.read_text() == "precious\n"


def test_the_log_appends_whole_lines_after_a_torn_one(tmp_path):
    import types

    from pvr_gym.bench.jobs import ResultsFolder

    log = tmp_path / "results.jsonl"
    log.write_bytes(b'{"task": "T"}\n{"torn": ')
    folder = types.SimpleNamespace(log=log, done=set())
    ResultsFolder.append(folder, [_rec(0, True), _rec(1, False)])  # type: ignore[arg-type]
    lines = log.read_bytes().split(b"\n")
    assert lines[1] == b'{"torn": ' and json.loads(lines[2])["episode_seed"] == 0 and lines[-1] == b""
