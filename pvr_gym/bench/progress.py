"""Progress you can see while a suite runs: what each job is doing, counts, successes so far, an ETA.

One line per event worth knowing (a stage starts or ends) and throttled lines in between (demos
collected, frames encoded, training batches, evaluation episodes with their successes). The ETA is the
remaining work (demo sets to prepare, policies to train, episodes to evaluate) priced at the seconds
per unit measured so far in this run, or at typical figures before the first unit (episodes blend the
two until a few batches of them have ended, since parallel episodes end in bursts).

Examples:
    >>> tracker = SuiteProgress(suite, out, print)
    >>> run_suite(suite, out, tracker=tracker)
"""

from __future__ import annotations

import time
from collections.abc import Callable

# Seconds per unit before anything was measured in this run: the quick suite's on the slower 2-core
# machine kind (AMD EPYC, 2026-12-16: a 25-demo task prepared in 159 s, a 2,000-batch BC fit in 57 s, an
# episode every 9.1 s at 4 envs), so a faster machine sees an ETA that falls rather than one that grows.
DEFAULT_SECONDS = {"prepare": 160.0, "train": 57.0, "episode": 9.0}
# Episodes run several at a time, so the first ones to end carry the whole wait of their batch (the
# first of 4 parallel episodes "costs" 4 episodes' time); the typical price counts as this many
# episodes until enough have ended.
EPISODE_PRIOR_WEIGHT = 4


class SuiteProgress:
    """Counts a suite's work and prints it (see module docstring)."""

    def __init__(
        self,
        total_tasks: int,
        total_trainings: int,
        total_episodes: int,
        write: Callable[[str], None] = print,
        every: float = 5.0,
    ):
        self.total = {"prepare": total_tasks, "train": total_trainings, "episode": total_episodes}
        self.done = {k: 0 for k in self.total}
        self.spent = {k: 0.0 for k in self.total}
        self.successes = 0
        self.write = write
        self.every = every
        self.start = time.perf_counter()
        self._last = 0.0
        self._unit_start: dict[str, float] = {}

    @classmethod
    def for_suite(
        cls, suite, done_keys: set | None = None, write: Callable[[str], None] = print, jobs: list | None = None
    ) -> SuiteProgress:
        """Totals for ``suite`` (or its ``jobs``, a slice); episodes already in ``done_keys`` (a resumed
        run) are not counted."""
        done_keys = done_keys or set()
        jobs = (
            jobs if jobs is not None else [(t, m, s) for t in suite.tasks for s in suite.seeds for m in suite.methods]
        )
        episodes = sum(
            1
            for t, m, s in jobs
            for c in suite.conditions
            for e in suite.episode_seeds(s)
            if (t, m.name, s, c.name, e) not in done_keys
        )
        return cls(len({t for t, _, _ in jobs}), len(jobs), episodes, write)

    # -- timing of units ---------------------------------------------------------------------
    def begin(self, kind: str) -> None:
        self._unit_start[kind] = time.perf_counter()

    def end(self, kind: str, count: int = 1) -> None:
        t0 = self._unit_start.pop(kind, None)
        if t0 is not None:
            self.spent[kind] += time.perf_counter() - t0
        self.done[kind] += count

    def _charge_so_far(self, kind: str) -> None:
        """Move the time since ``begin(kind)`` (or the last charge) into ``spent``: live per-unit prices."""
        if kind in self._unit_start:
            now = time.perf_counter()
            self.spent[kind] += now - self._unit_start[kind]
            self._unit_start[kind] = now

    def skip(self, kind: str, count: int = 1) -> None:
        """Units that needed no work (a cached demo set, an already trained policy)."""
        self.total[kind] = max(0, self.total[kind] - count)

    def eta(self) -> float:
        remaining = 0.0
        for kind, total in self.total.items():
            left = max(0, total - self.done[kind])
            prior = EPISODE_PRIOR_WEIGHT if kind == "episode" else 0
            if self.done[kind] + prior == 0:
                per = DEFAULT_SECONDS[kind]
            else:
                per = (self.spent[kind] + prior * DEFAULT_SECONDS[kind]) / (self.done[kind] + prior)
            remaining += left * per
        return remaining

    # -- output ------------------------------------------------------------------------------
    def say(self, message: str, force: bool = True) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.every:
            return
        self._last = now
        elapsed = now - self.start
        self.write(
            f"[{_clock(elapsed)} elapsed, ~{_clock(self.eta())} left] {message} "
            f"| episodes {self.done['episode']}/{self.total['episode']} ({self.successes} successes)"
        )

    def episodes(self, label: str, records) -> None:
        self.successes += sum(bool(r.success) for r in records)
        self._charge_so_far("episode")
        self.done["episode"] += len(records)
        self.say(f"evaluate {label}", force=False)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"
