"""Sweeps on Ray: independent (task, method, seed) jobs as Ray tasks, merged into one results folder.

Stage 1 prepares each task once (demos and feature caches, so no two jobs race to write them);
stage 2 runs every job as a Ray task that appends its episodes to its own ``jobs/<job>.jsonl``. The
causal transformer is trained once per (method, seed) over all tasks: the first of its jobs trains it,
the others wait for that job and load the model (see :func:`job_plan`).
``address="local"`` starts a local instance; any other value is passed to ``ray.init(address=...)``
(``"auto"`` joins the cluster this machine belongs to).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .suites import Method, Suite


def _prepare(
    suite: Suite, task: str, pvr: str, device: str, dtype: str | None = None, runtime: str | None = None
) -> float:
    from .jobs import load_suite_encoder, prepare_task

    t0 = time.perf_counter()
    prepare_task(suite, task, load_suite_encoder(suite, pvr, device, dtype, runtime))
    return time.perf_counter() - t0


def _job(
    suite: Suite,
    task: str,
    method: Method,
    seed: int,
    out: str,
    pvr: str,
    device: str,
    dtype: str | None = None,
    runtime: str | None = None,
) -> dict[str, float]:
    from .jobs import Job, run_job

    timings: dict[str, float] = {}
    log_name = f"{task}-{method.name}-s{seed}"
    run_job(Job(suite, task, method, seed, out, pvr, device, dtype, runtime, log_name), timings=timings)
    return timings


def _job_after(_trained: dict[str, float], *args) -> dict[str, float]:
    """A job that needs another job's model (Ray resolves ``_trained`` first, so it runs after it)."""
    return _job(*args)


def job_plan(jobs: list[tuple[str, Method, int]]) -> list[int | None]:
    """For each job, the index of the job it must wait for (None: it can start at once).

    A multitask method's (method, seed) model is trained by its first job; its other jobs (one per
    task) wait for that one instead of each training the same model.

    >>> job_plan([("A", Method("ct"), 0), ("B", Method("ct"), 0), ("B", Method("global"), 0)])
    [None, 0, None]
    """
    first: dict[tuple[str, int], int] = {}
    plan: list[int | None] = []
    for i, (_, method, seed) in enumerate(jobs):
        if not method.multitask:
            plan.append(None)
            continue
        plan.append(first.get((method.name, seed)))
        first.setdefault((method.name, seed), i)
    return plan


def run_jobs_on_ray(
    suite: Suite,
    jobs: list[tuple[str, Method, int]],
    out: str | Path,
    pvr: str,
    device: str,
    address: str,
    progress: Callable[[str], None] | None = None,
    num_cpus: int | None = None,
    dtype: str | None = None,
    runtime: str | None = None,
) -> dict[str, float]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("Ray sweeps need ray: pip install 'pvr-gym[ray]'") from exc
    say = progress or (lambda _m: None)
    started_here = not ray.is_initialized()
    if started_here:
        if address == "local":
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        prepare = ray.remote(_prepare)
        job = ray.remote(_job)
        t0 = time.perf_counter()
        ray.get([prepare.remote(suite, t, pvr, device, dtype, runtime) for t in suite.tasks])
        timings = {"prepare (collect + extract)": time.perf_counter() - t0}
        say(f"prepared {len(suite.tasks)} task(s); running {len(jobs)} jobs on Ray")
        job_after = ray.remote(_job_after)
        pending: list[Any] = []
        for (t, m, s), wait_for in zip(jobs, job_plan(jobs), strict=True):
            args = (suite, t, m, s, str(out), pvr, device, dtype, runtime)
            pending.append(job.remote(*args) if wait_for is None else job_after.remote(pending[wait_for], *args))
        for part in ray.get(pending):
            for stage, secs in part.items():
                timings[f"{stage} (sum over jobs)"] = timings.get(f"{stage} (sum over jobs)", 0.0) + secs
        return timings
    finally:
        if started_here:
            ray.shutdown()
