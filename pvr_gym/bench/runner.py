"""Running a suite: demos -> features -> training -> evaluation, resumable, with per-stage timings.

Results folder::

    <out>/meta.json          suite (name, version, hash, definition), PVR + weights sha256, versions, machine
    <out>/results.jsonl      one line per evaluated episode, appended as it finishes (a killed run resumes)
    <out>/policies/...       trained policies (a finished one is never retrained)
    <out>/timings.json       wall seconds per stage
    <out>/summary.json       statistics computed from results.jsonl (the file the leaderboard ingests)

Examples:
    >>> summary = run_suite(get_suite("smoke"), out="results/smoke")
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..atomic import atomic_write_text
from ..defaults import DEFAULT_PVR
from .jobs import (  # noqa: F401  (re-exported: the results-folder API lives in jobs)
    RESULTS_SCHEMA,
    RESULTS_SCHEMA_VERSION,
    Job,
    ResultsFolder,
    _record_key,
    all_records,
    job_list,
    load_suite_encoder,
    machine_info,
    prepare_task,
    read_records,
    results_log,
    run_job,
)
from .lock import writer_lock
from .suites import Suite


def run_suite(
    suite: Suite,
    out: str | Path,
    pvr: str = DEFAULT_PVR,
    device: str = "cpu",
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
    dtype: str | None = None,
    runtime: str | None = None,
    tasks: list[str] | None = None,
    methods: list[str] | None = None,
    seeds: list[int] | None = None,
) -> dict[str, Any]:
    """Run (or resume) every job of ``suite``; then compute and write ``summary.json``.

    ``progress`` receives one line per event (stages, counts, successes so far, an ETA); each task's
    demos and features are prepared once and shared by its jobs.
    """
    from .. import encoders
    from ..envs.tasks import get_task
    from .progress import SuiteProgress

    for t in suite.tasks:
        get_task(t)
    encoders.get_spec(pvr)  # unknown names fail before any work
    all_jobs = job_list(suite, tasks, methods, seeds)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    if ray_address is not None:
        from .distributed import run_jobs_on_ray

        timings.update(
            run_jobs_on_ray(suite, all_jobs, out, pvr, device, ray_address, progress, dtype=dtype, runtime=runtime)
        )
    else:
        done = all_records(Path(out)) if (Path(out) / "meta.json").exists() else []
        tracker = SuiteProgress.for_suite(
            suite, {_record_key(r) for r in done}, progress or (lambda _m: None), all_jobs
        )
        encoder = load_suite_encoder(suite, pvr, device, dtype, runtime)
        prepared: dict[str, tuple] = {}

        def prepare(task: str) -> tuple:  # once per task, and only for tasks with work left
            if task not in prepared:
                prepared[task] = prepare_task(suite, task, encoder, timings, tracker)
            return prepared[task]

        with writer_lock(results_log(out)):  # the whole run: no other bench slips in between two jobs
            for task, method, seed in all_jobs:
                job = Job(suite, task, method, seed, out, pvr, device, dtype=dtype, runtime=runtime)
                run_job(job, timings=timings, tracker=tracker, prepared=prepare)
        tracker.say("all jobs done")
    timings["total"] = time.perf_counter() - start
    if ray_address is not None:  # the jobs ran elsewhere: load the encoder here to time it
        encoder = load_suite_encoder(suite, pvr, device, dtype, runtime)
    timings["inference_ms_per_step"] = inference_ms_per_step(encoder, suite.image_size)
    return finalize(out, timings)


def inference_ms_per_step(enc, image_size: int, reps: int = 3) -> float:
    """The encoder's time for one env step at batch 1 (one frame, or a video PVR's clip of T frames),
    median of ``reps`` after a warm-up: the first row of the paper's Table 1."""
    import numpy as np

    shape = (1, enc.frames, image_size, image_size, 3) if enc.is_video else (1, image_size, image_size, 3)
    x = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    enc(x)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        enc(x)
        if enc.device.type == "cuda":
            import torch

            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def finalize(out: str | Path, timings: dict[str, float] | None = None) -> dict[str, Any]:
    """Compute ``summary.json`` from ``results.jsonl`` and ``meta.json`` (also used by ``pvr-gym report``)."""
    from .stats import summarize

    out = Path(out)
    meta = json.loads((out / "meta.json").read_text())
    records = all_records(out)
    if not records:
        raise ValueError(f"{out} has no results yet")
    if timings is not None:
        old = json.loads((out / "timings.json").read_text()) if (out / "timings.json").exists() else {}
        runs = old.get("runs", []) + [timings]
        atomic_write_text(out / "timings.json", json.dumps({"runs": runs}, indent=1))
    summary = {**meta, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **summarize(records)}
    runs = json.loads((out / "timings.json").read_text())["runs"] if (out / "timings.json").exists() else []
    measured = [r["inference_ms_per_step"] for r in runs if "inference_ms_per_step" in r]
    if measured:  # the latest run's figure, on that run's machine (meta's "machine")
        summary["inference_ms_per_step"] = measured[-1]
    summary["records"] = sorted(records, key=_record_key)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    return summary
