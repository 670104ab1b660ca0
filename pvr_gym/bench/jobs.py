"""One benchmark job, shared by local runs and the Ray executor: prepare a task (demos + features),
train a (task, method, seed) policy, evaluate it, append the episodes to the results folder.

Results folder::

    <out>/meta.json          suite (name, version, hash, definition), PVR + weights sha256, versions, machine
    <out>/results.jsonl      one line per evaluated episode, appended as it finishes (a killed run resumes)
    <out>/jobs/*.jsonl       the same, one file per job, for distributed runs
    <out>/policies/...       trained policies (a finished one is never retrained)
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from ..atomic import atomic_write_text, open_unlinked
from ..defaults import DEFAULT_PVR
from .lock import writer_lock
from .machine import machine_info
from .progress import SuiteProgress
from .suites import Method, Suite

RESULTS_SCHEMA = "pvr-gym/results"
RESULTS_SCHEMA_VERSION = 1


RECORD_KEYS = ("task", "method", "seed", "condition", "episode_seed", "success")


class RecordsError(ValueError):
    """A results log holds something that is not an episode record, or two outcomes for one episode."""


class UnreadableLineWarning(UserWarning):
    """A results log line that is not JSON (a write cut short by a kill): skipped, with its file and line."""


def _located_records(path: Path) -> list[tuple[int, dict[str, Any]]]:
    """(line number, record) for each record of a results log. A line that is not JSON is skipped with a
    warning naming it (a write cut short by a kill; the writer ends such a line before appending); JSON
    that is not an episode record is an error naming the file and line."""
    if not path.exists():
        return []
    out = []
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
        except ValueError:
            if number != len(lines):  # the torn last line of a killed run is expected: only earlier ones are news
                warnings.warn(
                    f"{path}:{number}: skipped a line that is not JSON ({line[:60]!r}): a write cut short?",
                    UnreadableLineWarning,
                    stacklevel=3,
                )
            continue
        if not isinstance(r, dict) or any(k not in r for k in RECORD_KEYS):
            raise RecordsError(
                f"{path}:{number}: not an episode record (needs {', '.join(RECORD_KEYS)}): {line[:80]!r}"
            )
        out.append((number, r))
    return out


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records in a results log; a torn last line (killed mid-write) is ignored."""
    return [r for _, r in _located_records(path)]


def all_records(out: Path) -> list[dict[str, Any]]:
    """Every record of a results folder: results.jsonl plus any per-job logs, without duplicates. Two
    records of one episode with different outcomes raise :class:`RecordsError` naming both lines."""
    seen: dict[tuple, tuple[str, dict[str, Any]]] = {}
    out_records = []
    for path in [out / "results.jsonl", *sorted((out / "jobs").glob("*.jsonl"))]:
        for number, r in _located_records(path):
            key = _record_key(r)
            where = f"{path}:{number}"
            if key in seen:
                first_where, first = seen[key]
                if (first["success"], first.get("steps")) != (r["success"], r.get("steps")):
                    raise RecordsError(
                        f"contradictory records for episode {key}: {first_where} says success={first['success']} "
                        f"steps={first.get('steps')}, {where} says success={r['success']} steps={r.get('steps')}; "
                        "remove the wrong one (or rerun into a fresh --out)"
                    )
                continue
            seen[key] = (where, r)
            out_records.append(r)
    return out_records


def _record_key(r: dict[str, Any]) -> tuple:
    return (r["task"], r["method"], r["seed"], r["condition"], r["episode_seed"])


class ResultsFolder:
    """A results folder bound to one suite and one PVR (see module docstring)."""

    def __init__(
        self,
        out: str | Path,
        suite: Suite,
        pvr: str,
        weights_sha256: str | None,
        device: str,
        log_name: str | None = None,
        dtype: str | None = None,
        runtime: str | None = None,
    ):
        from ..data.demos import package_versions

        self.path = Path(out)
        self.path.mkdir(parents=True, exist_ok=True)
        meta_path = self.path / "meta.json"
        meta = {
            "schema": RESULTS_SCHEMA,
            "schema_version": RESULTS_SCHEMA_VERSION,
            "suite": {"name": suite.name, "version": suite.version, "hash": suite.hash, "definition": suite.to_dict()},
            "pvr": {"name": pvr, "weights_sha256": weights_sha256},
            "versions": package_versions(),
            "machine": machine_info(device, dtype or suite.dtype, runtime or suite.runtime),
        }
        if meta_path.exists():
            old = json.loads(meta_path.read_text())
            if not suite.accepts(old["suite"]["hash"], old["suite"].get("definition")):
                raise ValueError(
                    f"{self.path} holds results of suite {old['suite']['name']!r} v{old['suite']['version']} "
                    f"(hash {old['suite']['hash'][:12]}), not {suite.name!r} v{suite.version} ({suite.hash[:12]}); "
                    "use another --out folder"
                )
            old_dtype = old.get("machine", {}).get("dtype", suite.dtype)
            if old_dtype != (dtype or suite.dtype):
                raise ValueError(
                    f"{self.path} holds results encoded in {old_dtype}, not {dtype or suite.dtype}: features differ "
                    "between dtypes, so one folder holds one; use another --out folder (or the same --dtype)"
                )
            old_runtime = old.get("machine", {}).get("runtime", "torch")
            if old_runtime != (runtime or suite.runtime):
                raise ValueError(
                    f"{self.path} holds results encoded on the {old_runtime} runtime, not {runtime or suite.runtime}: "
                    "features differ by float rounding between runtimes, so one folder holds one; use another --out "
                    "folder (or the same --runtime)"
                )
            if old["pvr"] != meta["pvr"]:
                raise ValueError(
                    f"{self.path} holds results for PVR {old['pvr']}, not {meta['pvr']}; use another --out"
                )
            meta = old
        else:
            atomic_write_text(meta_path, json.dumps(meta, indent=1))
        self.meta = meta
        # Distributed jobs each append to their own file under jobs/ (merged by finalize).
        self.log = results_log(self.path, log_name)
        self.log.parent.mkdir(parents=True, exist_ok=True)
        self.done = {_record_key(r) for r in all_records(self.path)}

    def append(self, records: list[dict[str, Any]]) -> None:
        # No link of either kind: appending through one would write records into the file it points at.
        fd = open_unlinked(self.log, os.O_RDWR | os.O_APPEND | os.O_CREAT)
        with os.fdopen(fd, "rb+") as f:
            size = os.fstat(fd).st_size
            if size:  # a run killed mid-write leaves a line without its newline
                f.seek(size - 1)
                if f.read(1) != b"\n":
                    f.write(b"\n")  # end the torn line (ignored when read) so this record stays whole
            f.write("".join(json.dumps(r) + "\n" for r in records).encode())
            f.flush()
            os.fsync(f.fileno())
        self.done |= {_record_key(r) for r in records}


def load_suite_encoder(suite: Suite, pvr: str, device: str, dtype: str | None = None, runtime: str | None = None):
    """The encoder a suite's jobs use: its dtype and runtime unless overridden (``runtime`` falls back to
    ``torch`` on a GPU, in bf16/fp16 and for a video PVR, where ONNX Runtime does not run)."""
    from .. import encoders
    from ..encoders.runtime import onnx_unsupported

    dtype = dtype or suite.dtype
    runtime = runtime or suite.runtime
    if runtime == "onnx" and onnx_unsupported(device, dtype, encoders.get_spec(pvr).frames):
        runtime = "torch"  # a suite's preference, not a request: where ONNX Runtime cannot run, PyTorch does
    return encoders.load(pvr, device=device, dtype=dtype, runtime=runtime)


MULTITASK_DIR = "_multitask"  # policies trained over all the suite's tasks (not a task name: those are CamelCase)


def _policy_dir(results: ResultsFolder, task: str, method: Method, seed: int) -> Path:
    return results.path / "policies" / (MULTITASK_DIR if method.multitask else task) / method.name / f"seed{seed}"


def _timed(timings: dict[str, float], stage: str, fn):
    t0 = time.perf_counter()
    value = fn()
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0
    return value


def prepare_task(
    suite: Suite, task: str, encoder, timings: dict[str, float] | None = None, tracker: SuiteProgress | None = None
):
    """A task's demos and feature cache for ``suite`` (collected / extracted once, then reused).

    One extraction per task: with tokens if any of the suite's methods reads them (that cache serves
    the global-only methods too). Used by local runs and by the Ray executor's preparation stage.
    """
    from ..data import collect_demos, extract_features

    timings = timings if timings is not None else {}
    horizon = suite.horizon_for(task)
    n_demos = suite.demos_for(task)
    kept = [0]

    def on_demo(message: str) -> None:
        if tracker is not None and ": kept" in message:
            kept[0] += 1
            tracker.say(f"collect {task}: {kept[0]}/{n_demos} demos", force=False)

    def on_features(message: str) -> None:
        if tracker is not None:
            tracker.say(f"extract {task}: {message}", force=False)

    if tracker is not None:
        tracker.begin("prepare")
        tracker.say(f"prepare {task}: {n_demos} demos, features ({encoder.name}, {encoder.dtype_name})")
    demos = _timed(
        timings,
        "collect",
        lambda: collect_demos(
            task,
            n=n_demos,
            camera=suite.camera,
            image_size=suite.image_size,
            render_profile=suite.render_profile,
            horizon=horizon,
            progress=on_demo,
        ),
    )
    tokens = any(m.needs_tokens for m in suite.methods)
    cache = _timed(timings, "extract", lambda: extract_features(demos, encoder, tokens=tokens, progress=on_features))
    if tracker is not None:
        tracker.end("prepare")
        tracker.say(f"prepared {task}: {len(demos)} demos, {cache.index['frames']} frames")
    return demos, cache


@dataclasses.dataclass(frozen=True)
class Job:
    """One (task, method, seed) job of a suite, and where and how it runs.

    >>> from pvr_gym.bench import SUITES
    >>> quick = SUITES["quick"]
    >>> job = Job(quick, "BinPicking", quick.method("global+te"), seed=0, out="results/quick-efficientnet-lite2")
    >>> job.label
    'BinPicking global+te s0'
    """

    suite: Suite
    task: str
    method: Method
    seed: int
    out: str | Path
    pvr: str = DEFAULT_PVR
    device: str = "cpu"
    dtype: str | None = None  # the suite's unless given (bf16 on a GPU)
    runtime: str | None = None  # the suite's unless given
    log_name: str | None = None  # jobs/<log_name>.jsonl instead of results.jsonl (a distributed job)

    @property
    def label(self) -> str:
        return f"{self.task} {self.method.name} s{self.seed}"


def run_job(
    job: Job,
    *,
    timings: dict[str, float] | None = None,
    progress: Callable[[str], None] | None = None,
    tracker: SuiteProgress | None = None,
    prepared: Callable[[str], tuple] | None = None,
    episode_seeds: Collection[int] | None = None,
) -> int:
    """Run ``job``: demos and features from the caches (or ``prepared(task)``), train (unless done),
    evaluate every condition's missing episodes. Returns how many episodes it evaluated (only
    ``episode_seeds`` of the suite's, when given: a verifier's sample). ``timings`` accumulates each
    stage's seconds; ``progress`` and ``tracker`` get its progress lines. Safe to rerun; refused
    (:class:`~pvr_gym.bench.lock.FolderInUseError`) while another process writes the same log."""
    with writer_lock(results_log(job.out, job.log_name)):
        dtype = job.dtype or job.suite.dtype
        enc = load_suite_encoder(job.suite, job.pvr, job.device, dtype, job.runtime)
        results = ResultsFolder(
            job.out, job.suite, job.pvr, enc.weights_sha256, job.device, job.log_name, dtype=dtype, runtime=enc.runtime
        )
        run = _JobRun(job, results, enc, dtype, timings if timings is not None else {}, progress, tracker, prepared)
        return run.run(episode_seeds)


def results_log(out: str | Path, log_name: str | None = None) -> Path:
    """The log a run appends to: ``results.jsonl``, or ``jobs/<log_name>.jsonl`` for a distributed job."""
    return Path(out) / "jobs" / f"{log_name}.jsonl" if log_name else Path(out) / "results.jsonl"


@dataclasses.dataclass
class _JobRun:
    """A job while it runs: its results folder, its encoder and the observers of its progress."""

    job: Job
    results: ResultsFolder
    enc: Any
    dtype: str
    timings: dict[str, float]
    progress: Callable[[str], None] | None
    tracker: SuiteProgress | None
    prepared: Callable[[str], tuple] | None

    def say(self, message: str) -> None:
        if self.progress is not None:
            self.progress(message)

    def run(self, episode_seeds: Collection[int] | None) -> int:
        from ..baselines.pipeline import Evaluation

        job = self.job
        evaluations = []
        for c in job.suite.conditions:
            seeds = [
                s
                for s in job.suite.episode_seeds(job.seed)
                if (job.task, job.method.name, job.seed, c.name, s) not in self.results.done
                and (episode_seeds is None or s in episode_seeds)
            ]
            if seeds:
                evaluations.append(Evaluation(job.task, tuple(seeds), c.name, c.env_overrides))
        if not evaluations:
            return 0
        result = self._train_and_evaluate(evaluations)
        for stage, secs in result.seconds.items():
            self.timings[stage] = self.timings.get(stage, 0.0) + secs
        return sum(len(r) for r in result.records.values())

    def _prepare(self, task: str) -> tuple:
        if self.prepared is not None:
            return self.prepared(task)
        return prepare_task(self.job.suite, task, self.enc, self.timings, self.tracker)

    def _train_and_evaluate(self, evaluations):
        """The job's policy (trained unless saved in its folder), evaluated on ``evaluations``: a single-task
        BC policy, or the causal transformer trained once over every task of the suite (then reused by
        each task's job)."""
        from ..baselines.bc import TrainConfig, fitting_batch_size
        from ..baselines.learner import learner_config
        from ..baselines.pipeline import train_and_evaluate

        job, suite = self.job, self.job.suite
        pdir = _policy_dir(self.results, job.task, job.method, job.seed)
        # The suite's optimisation fields and the method's observation fields; the transformer keeps its own
        # batch size (64: one batch is 64 windows of 12 steps) and reads each task's horizon from its demos.
        fields: dict[str, Any] = dict(temporal=job.method.temporal, n_batches=suite.n_batches, seed=job.seed)
        if job.method.multitask:
            sources = [(*self._prepare(t), suite.horizon_for(t)) for t in suite.tasks]
            label = f"{job.method.name} s{job.seed} ({len(suite.tasks)} tasks)"
        else:
            demos, cache = self._prepare(job.task)
            sources = [(demos, cache, suite.horizon_for(job.task))]
            fields.update(
                head=job.method.head,
                horizon=suite.horizon_for(job.task),
                batch_size=fitting_batch_size(demos, suite.batch_size, TrainConfig.val_fraction, job.seed),
                head_kwargs=job.method.head_kwargs,
                token_layout=job.method.token_layout,
            )
            label = job.label
        cfg = learner_config(job.method.learner, **fields)
        return train_and_evaluate(
            sources,
            cfg,
            pdir,
            evaluations,
            encoder=self.enc,
            device=job.device,
            num_envs=suite.num_envs,
            reuse=True,
            observer=_JobObserver(self, label),
        )


class _JobObserver:
    """A job's progress lines, tracker stages and records: every hook of
    :class:`~pvr_gym.baselines.pipeline.Observer` (not subclassed, so importing the benchmark stays light)."""

    def __init__(self, run: _JobRun, label: str):
        self.run, self.label, self.tracker = run, label, run.tracker

    def training(self, n_batches: int, batch: str) -> None:
        self.n_batches = n_batches
        self.run.say(f"train {self.label}")
        if self.tracker is not None:
            self.tracker.begin("train")
            self.tracker.say(f"train {self.label}: {n_batches} batches of {batch}")

    def batch(self, i: int, loss: float) -> None:
        if self.tracker is not None:
            self.tracker.say(f"train {self.label}: batch {i}/{self.n_batches}, loss {loss:.4f}", force=False)

    def trained(self, stats: dict[str, Any]) -> None:
        if self.tracker is not None:
            self.tracker.end("train")
            val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
            self.tracker.say(
                f"trained {self.label} in {stats['train_seconds']:.0f} s: train MSE {stats['train_loss']:.4f}, val {val}"
            )

    def loaded(self, folder: Path) -> None:
        if self.tracker is not None:
            self.tracker.skip("train")

    def evaluating(self, evaluation) -> None:
        job = self.run.job
        self.run.say(
            f"evaluate {job.task} {job.method.name} seed {job.seed} {evaluation.condition}: "
            f"{len(evaluation.seeds)} episodes"
        )
        if self.tracker is not None:
            self.tracker.begin("episode")

    def episodes(self, evaluation, records) -> None:
        """Appended as each episode ends: a kill loses nothing finished."""
        job = self.run.job
        if self.tracker is not None:
            self.tracker.episodes(f"{job.label} {evaluation.condition}", records)
        self.run.results.append(
            [
                {
                    "task": job.task,
                    "method": job.method.name,
                    "seed": job.seed,
                    "condition": evaluation.condition,
                    "episode_seed": r.episode_seed,
                    "success": r.success,
                    "steps": r.steps,
                    "perturbation": r.perturbation,
                }
                for r in records
            ]
        )

    def evaluated(self, evaluation, records, seconds: float) -> None:
        if self.tracker is not None:
            self.tracker.end("episode", count=0)  # episodes were counted as they ended
            wins = sum(r.success for r in records)
            self.tracker.say(
                f"evaluated {self.run.job.label} {evaluation.condition}: {wins}/{len(records)} successes in {seconds:.0f} s"
            )


def job_list(
    suite: Suite,
    tasks: list[str] | None = None,
    methods: list[str] | None = None,
    seeds: list[int] | None = None,
) -> list[tuple[str, Method, int]]:
    """The suite's (task, method, seed) jobs, optionally only some tasks / methods / seeds (a slice:
    the rest can be run later into the same folder)."""

    def check(kind: str, asked, valid) -> None:
        bad = [x for x in asked or [] if x not in valid]
        if bad:
            raise ValueError(f"{kind} {bad} not in suite {suite.name!r}; valid: {', '.join(map(str, valid))}")

    check("task(s)", tasks, suite.tasks)
    check("method(s)", methods, [m.name for m in suite.methods])
    check("seed(s)", seeds, suite.seeds)
    return [
        (t, m, s)
        for t in suite.tasks
        for s in suite.seeds
        for m in suite.methods
        if (tasks is None or t in tasks) and (methods is None or m.name in methods) and (seeds is None or s in seeds)
    ]
