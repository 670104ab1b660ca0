"""Statistics from per-episode records: success rates, the paper's mean, IQM, bootstrap CIs, drops,
paired differences and probability of improvement.

Scores: one success rate per run (task x training seed), the mean of its evaluation episodes.
Confidence intervals come from a *stratified, hierarchical* bootstrap: within each task, resample
the training seeds, and within each seed its evaluation episodes (with one seed -- the quick suite --
only episode noise remains, and the intervals say so by being wide). The same resampling indices
are used for every method and condition, so differences are paired: every method was evaluated on
the same episode seeds. IQM and probability of improvement follow rliable (Agarwal et al. 2021).

Examples:
    >>> table = ScoreTable.from_records(records)
    >>> table.aggregate("afa+te", "texture")["iqm"]          # (estimate, low, high)
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from typing import Any

import numpy as np
from scipy.stats import trim_mean

TASK_STREAM = 7919  # the task draw's random stream, apart from the within-task draws (any fixed number)


def iqm(scores: np.ndarray) -> float | np.ndarray:
    """Interquartile mean of run scores ``[..., tasks, seeds]`` (or any array): the mean of the middle
    50% of all runs (rliable's ``aggregate_iqm``); leading axes are kept (bootstrap replicates)."""
    scores = np.asarray(scores, float)
    if scores.ndim <= 2:
        return float(trim_mean(scores.reshape(-1), proportiontocut=0.25))
    return trim_mean(scores.reshape(*scores.shape[:-2], -1), proportiontocut=0.25, axis=-1)


def prob_improvement(x: np.ndarray, y: np.ndarray) -> float | np.ndarray:
    """P(X > Y) over ``[..., tasks, seeds]`` run scores: per task, the chance a random run of X beats
    one of Y (ties count half), averaged over tasks (rliable's ``probability_of_improvement``)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-1, -2))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-1, -2))
    out = (gt + 0.5 * eq).mean(axis=-1)
    return float(out) if np.ndim(out) == 0 else out


@dataclasses.dataclass
class ScoreTable:
    """Successes as ``[tasks, seeds, episodes]`` arrays per (method, condition), aligned by episode seed."""

    tasks: list[str]
    seeds: list[int]
    episodes: int
    data: dict[tuple[str, str], np.ndarray]

    @classmethod
    def from_records(cls, records: list[dict[str, Any]]) -> ScoreTable:
        tasks = sorted({r["task"] for r in records})
        seeds = sorted({r["seed"] for r in records})
        cells: dict[tuple, dict[int, float]] = defaultdict(dict)
        for r in records:
            cells[(r["method"], r["condition"], r["task"], r["seed"])][r["episode_seed"]] = float(r["success"])
        counts = {len(v) for v in cells.values()}
        if len(counts) != 1:
            raise ValueError(f"uneven episode counts per cell: {sorted(counts)}; the run is incomplete")
        episodes = counts.pop()
        data = {}
        for method, condition in sorted({(k[0], k[1]) for k in cells}):
            arr = np.full((len(tasks), len(seeds), episodes), np.nan)
            for ti, t in enumerate(tasks):
                for si, s in enumerate(seeds):
                    cell = cells.get((method, condition, t, s))
                    if cell is None:
                        raise ValueError(f"no records for {method} / {condition} / {t} / seed {s}")
                    arr[ti, si] = [cell[k] for k in sorted(cell)]
            data[(method, condition)] = arr
        return cls(tasks, seeds, episodes, data)

    def merge_conditions(self, conditions: list[str], name: str) -> None:
        """Add a pseudo-condition ``name`` pooling the episodes of ``conditions`` (e.g. all perturbed scenes)."""
        if not conditions:
            return
        for method in self.methods:
            self.data[(method, name)] = np.concatenate([self.data[(method, c)] for c in conditions], axis=-1)

    @property
    def methods(self) -> list[str]:
        return sorted({m for m, _ in self.data})

    @property
    def conditions(self) -> list[str]:
        return sorted({c for _, c in self.data}, key=lambda c: (c != "clean", c))

    def _resampled(self, arr: np.ndarray, reps: int, seed: int, over_tasks: bool = False) -> np.ndarray:
        """``[reps, tasks, seeds]`` bootstrap run scores. Indices depend only on (reps, seed, shape), so
        arrays of one shape get the same resampling: paired across methods and conditions.

        ``over_tasks``: the tasks are resampled too (tasks as a sample of a population of tasks), then seeds
        within each drawn task, then episodes. Without it the tasks are fixed (stratified): the interval is
        about these tasks. The task draw has its own stream, so the within-task draws are the same."""
        rng = np.random.default_rng(seed)
        T, S, E = arr.shape
        s_idx = rng.integers(S, size=(reps, T, S))
        e_idx = rng.integers(E, size=(reps, T, S, E))
        if over_tasks:
            t = np.random.default_rng([seed, TASK_STREAM]).integers(T, size=(reps, T))[:, :, None, None]
        else:
            t = np.arange(T)[None, :, None, None]
        return arr[t, s_idx[..., None], e_idx].mean(-1)

    def _ci(
        self, stat, arrays: list[np.ndarray], reps: int = 2000, seed: int = 0, over_tasks: bool = False
    ) -> tuple[float, float, float]:
        point = float(stat(*[a.mean(-1) for a in arrays]))
        boots = np.asarray(stat(*[self._resampled(a, reps, seed, over_tasks) for a in arrays]))
        lo, hi = np.nanpercentile(boots, [2.5, 97.5])  # nan: a ratio whose replicate has a zero denominator
        return point, float(lo), float(hi)

    def aggregate(self, method: str, condition: str, reps: int = 2000) -> dict[str, Any]:
        arr = self.data[(method, condition)]
        return {
            "mean": self._ci(lambda x: x.mean(axis=(-1, -2)), [arr], reps),
            "iqm": self._ci(iqm, [arr], reps),
            "per_task": {t: float(arr[i].mean()) for i, t in enumerate(self.tasks)},
            "runs": int(arr.shape[0] * arr.shape[1]),
            "episodes": int(arr.size),
        }

    def retained(self, method: str, condition: str, reps: int = 2000) -> tuple[float, float, float] | None:
        """Mean success in ``condition`` over that in ``clean`` for ``method`` (the share of its clean
        success it keeps), with the bootstrap interval (training seeds resampled with the same indices for
        both; None where clean success is 0: nothing to retain)."""
        clean = self.data[(method, "clean")]
        if clean.mean() == 0:
            return None
        return self._ci(_ratio, [self.data[(method, condition)], clean], reps)

    def difference(self, a: tuple[str, str], b: tuple[str, str], reps: int = 2000) -> dict[str, Any]:
        """Paired ``a - b`` of mean success (e.g. TE minus plain, or clean minus perturbed)."""
        xa, xb = self.data[a], self.data[b]
        return {
            "mean_diff": self._ci(lambda x, y: x.mean(axis=(-1, -2)) - y.mean(axis=(-1, -2)), [xa, xb], reps),
            "prob_improvement": self._ci(prob_improvement, [xa, xb], reps),
        }

    def across_tasks(self, a: tuple[str, str], b: tuple[str, str], reps: int = 2000) -> dict[str, Any]:
        """Paired ``a - b`` of mean success read two ways, and how much it moves from task to task.

        * ``mean_diff``: tasks as a sample: Student's t interval over the per-task differences (each the
          task's paired mean over its seeds and starts), a claim about tasks like these.
          ``mean_diff_bootstrap``: the hierarchical bootstrap with tasks resampled, then seeds, then
          episodes; it is too narrow with few tasks (at no true difference it excluded 0 in 22% of
          simulated 3-task suites and 10% of 10-task ones: :mod:`pvr_gym.bench.task_power`), so the verdict
          uses the t interval. ``on_these_tasks``: the stratified interval (tasks fixed), a claim about
          these tasks.
        * ``per_task``: each task's difference (a forest), and ``wins``: tasks where each side is ahead.
        * ``between_task_sd``: the spread of the true per-task difference, the observed SD of the per-task
          differences less their within-task sampling noise (method of moments: ``var_t(d_t) -
          mean_t(se_t^2)``, floored at 0), with an interval from resampling tasks; ``observed_sd`` beside it.

        Examples:
            >>> r = table.across_tasks(("lite0", "clean"), ("lite2", "clean"))
            >>> r["mean_diff"], r["on_these_tasks"], r["between_task_sd"]
        """
        xa, xb = self.data[a], self.data[b]

        def diff(x, y):
            return x.mean(axis=(-1, -2)) - y.mean(axis=(-1, -2))

        d_t = xa.mean(axis=(-1, -2)) - xb.mean(axis=(-1, -2))
        within = self._resampled(xa, reps, 0).mean(-1) - self._resampled(xb, reps, 0).mean(-1)  # [reps, T]
        se2 = within.var(axis=0, ddof=1) if reps > 1 else np.zeros_like(d_t)
        T = len(self.tasks)
        if T > 1:
            from .task_power import t_interval

            lo, hi = t_interval(d_t)
            across: tuple[float, float, float] | None = (float(d_t.mean()), float(lo), float(hi))
        else:
            across = None
        out: dict[str, Any] = {
            "tasks": T,
            "mean_diff": across,
            "mean_diff_bootstrap": self._ci(diff, [xa, xb], reps, over_tasks=True),
            "on_these_tasks": self._ci(diff, [xa, xb], reps),
            "per_task": {t: float(d) for t, d in zip(self.tasks, d_t, strict=True)},
            "wins": {"a": int((d_t > 0).sum()), "b": int((d_t < 0).sum()), "ties": int((d_t == 0).sum())},
            "observed_sd": float(d_t.std(ddof=1)) if T > 1 else None,
            "between_task_sd": None,
        }
        if T > 1:

            def sd(idx: np.ndarray) -> np.ndarray:
                var = d_t[idx].var(axis=-1, ddof=1) - se2[idx].mean(axis=-1)
                return np.sqrt(np.clip(var, 0, None))

            t_idx = np.random.default_rng([0, TASK_STREAM]).integers(T, size=(reps, T))
            lo, hi = np.percentile(sd(t_idx), [2.5, 97.5])
            out["between_task_sd"] = (float(sd(np.arange(T))), float(lo), float(hi))
        return out


def summarize(records: list[dict[str, Any]], reps: int = 2000) -> dict[str, Any]:
    """Every aggregate the report and the leaderboard use, computed from the records alone."""
    table = ScoreTable.from_records(records)
    out: dict[str, Any] = {"tasks": table.tasks, "seeds": table.seeds, "episodes_per_run": table.episodes}
    out["aggregates"] = {m: {c: table.aggregate(m, c, reps) for c in table.conditions} for m in table.methods}
    out["drops"] = {
        m: {c: table.difference((m, "clean"), (m, c), reps)["mean_diff"] for c in table.conditions if c != "clean"}
        for m in table.methods
        if (m, "clean") in table.data
    }
    out["factors"] = factor_summary(table, reps)
    out["differences"] = [
        {"a": a, "b": b, "condition": c, **table.difference((a, c), (b, c), reps)}
        for c in table.conditions
        for i, a in enumerate(table.methods)
        for b in table.methods[i + 1 :]
    ]
    return out


def factor_of(condition: str) -> str:
    """The perturbation factor of a condition name: ``texture-2`` -> ``texture``, ``light`` -> ``light``."""
    return condition.split("-", 1)[0]


def factor_summary(table: ScoreTable, reps: int = 2000) -> dict[str, Any]:
    """Per perturbation factor (its conditions pooled: every severity the suite runs) and over every
    perturbed condition (``perturbed``): each method's mean success, the share of its clean success it
    retains, and the paired difference of every pair of methods, all with the hierarchical bootstrap.

    Pooling concatenates the conditions' episodes per run, so a factor's mean is the mean over its
    severities (each has the same episodes per run), and the resampling stays paired across methods."""
    perturbed = [c for c in table.conditions if c != "clean"]
    if not perturbed or not any((m, "clean") in table.data for m in table.methods):
        return {}
    groups: dict[str, list[str]] = {}
    for c in perturbed:
        groups.setdefault(factor_of(c), []).append(c)
    if len(perturbed) > 1:
        groups["perturbed"] = perturbed
    pooled = ScoreTable(table.tasks, table.seeds, table.episodes, dict(table.data))
    out: dict[str, Any] = {}
    for factor, conditions in groups.items():
        name = f"__{factor}"
        pooled.merge_conditions(conditions, name)
        methods = [m for m in table.methods if (m, "clean") in table.data]
        out[factor] = {
            "conditions": conditions,
            "methods": {
                m: {
                    "mean": pooled._ci(lambda x: x.mean(axis=(-1, -2)), [pooled.data[(m, name)]], reps),
                    "retained": pooled.retained(m, name, reps),
                }
                for m in methods
            },
            "differences": [
                {"a": a, "b": b, **pooled.difference((a, name), (b, name), reps)}
                for i, a in enumerate(methods)
                for b in methods[i + 1 :]
            ],
        }
    return out


def _ratio(x, y):
    """Ratio of mean run scores ``x / y`` over ``[..., tasks, seeds]`` (nan where ``y`` is 0)."""
    num, den = x.mean(axis=(-1, -2)), y.mean(axis=(-1, -2))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def spearman(x, y, level: float = 0.95) -> dict[str, Any]:
    """Spearman's rank correlation of paired ``x``, ``y`` with ``n`` and a Fisher-z interval.

    The interval uses the standard error ``sqrt(1.06 / (n - 3))`` of ``atanh(rho)`` (Fieller, Hartley and
    Pearson, 1957); it needs ``n >= 4`` (``None`` below). With few units it is wide: that is the point of
    reporting it.

    >>> r = spearman([1, 2, 3, 4, 5, 6], [2, 1, 4, 3, 6, 5]); r["n"], round(r["rho"], 3)
    (6, 0.829)
    """
    from scipy.stats import norm, spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"spearman needs two paired 1-d samples, got shapes {x.shape} and {y.shape}")
    n = len(x)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return {"n": n, "rho": None, "interval": None}
    rho = float(spearmanr(x, y).statistic)
    if n < 4:
        return {"n": n, "rho": rho, "interval": None}
    z, half = np.arctanh(np.clip(rho, -0.999999, 0.999999)), norm.ppf(0.5 + level / 2) * np.sqrt(1.06 / (n - 3))
    return {"n": n, "rho": rho, "interval": [float(np.tanh(z - half)), float(np.tanh(z + half))]}
