"""How many paired episodes a comparison needs: the power formula the suites are sized by.

Two policies (two methods, or two PVRs) run on the same n starts. Per start the paired difference is
+1 (only A succeeds), -1 (only B) or 0, so with discordance ``q`` (the share of starts where exactly
one succeeds) and true difference ``d`` its variance is ``q - d**2``, and the mean difference has
standard error ``sqrt((q - d**2) / n)``. A two-sided test at level ``alpha`` excludes 0 with
probability ``power`` when

    n = (z_{1 - alpha/2} + z_{power})**2 * (q - d**2) / d**2

(7.85 (q - d^2) / d^2 at the usual 5% and 80%). The formula counts episodes only: a suite's bootstrap
also resamples training seeds, which widens its intervals, so a suite is sized with margin above it.

Examples:
    >>> pairs_needed(q=0.275, d=0.07)      # the standard suite's TE effect
    433
    >>> round(power_at(450, q=0.275, d=0.07), 2)
    0.82
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from scipy.stats import norm


def _check(q: float, d: float) -> None:
    if not (0.0 < q <= 1.0) or math.isnan(q):
        raise ValueError(f"discordance q must be in (0, 1], got {q!r}")
    if not (0.0 < abs(d) <= 1.0) or math.isnan(d):
        raise ValueError(f"difference d must be a success-rate difference in (0, 1] (0.15 = 15 points), got {d!r}")
    if d * d >= q:
        raise ValueError(
            f"discordance q = {q} is too small for a difference of d = {d}: at least |d| of the starts "
            f"must be discordant, and q must exceed d^2 = {d * d:.4f}"
        )


def z_squared(alpha: float = 0.05, power: float = 0.8) -> float:
    """``(z_{1-alpha/2} + z_power)^2``, the formula's constant (7.85 at the usual 5% and 80%)."""
    return float((norm.ppf(1 - alpha / 2) + norm.ppf(power)) ** 2)


def pairs_needed(q: float, d: float, alpha: float = 0.05, power: float = 0.8) -> int:
    """Paired episodes for a two-sided test at ``alpha`` to exclude 0 with probability ``power``."""
    _check(q, d)
    return math.ceil(z_squared(alpha, power) * (q - d * d) / (d * d))


def power_at(n: int, q: float, d: float, alpha: float = 0.05) -> float:
    """The chance that ``n`` paired episodes exclude 0 for a true difference ``d`` (normal approximation)."""
    _check(q, d)
    if n < 1:
        raise ValueError(f"n must be at least 1 paired episode, got {n!r}")
    se = math.sqrt((q - d * d) / n)
    return float(norm.cdf(abs(d) / se - norm.ppf(1 - alpha / 2)))


def half_width(n: int, q: float, alpha: float = 0.05) -> float:
    """The 95% (``alpha``) half-width of a paired difference of ``n`` episodes near d = 0."""
    if n < 1 or not 0.0 < q <= 1.0:
        raise ValueError(f"need n >= 1 and q in (0, 1], got n={n!r}, q={q!r}")
    return float(norm.ppf(1 - alpha / 2) * math.sqrt(q / n))


def discordance(
    records_a: Iterable[dict[str, Any]],
    records_b: Iterable[dict[str, Any]],
    method: str | None = None,
    condition: str | None = None,
) -> dict[str, Any]:
    """The measured discordance of two sets of per-episode records (two results folders, two PVRs):
    episodes are paired by (task, seed, condition, method, episode seed); ``method`` / ``condition``
    keep only those. Returns ``q``, the number of pairs ``n`` and the observed difference ``d`` (A - B)."""

    def keyed(records: Iterable[dict[str, Any]]) -> dict[tuple, bool]:
        out: dict[tuple, bool] = {}
        for r in records:
            if (method is None or r["method"] == method) and (condition is None or r["condition"] == condition):
                out[(r["task"], r["seed"], r["condition"], r["method"], r["episode_seed"])] = bool(r["success"])
        return out

    a, b = keyed(records_a), keyed(records_b)
    shared = sorted(set(a) & set(b))
    if not shared:
        raise ValueError(
            "the two sets of records share no episode (same task, seed, condition, method and start); "
            "compare results of one suite version"
        )
    only_a = sum(a[k] and not b[k] for k in shared)
    only_b = sum(b[k] and not a[k] for k in shared)
    n = len(shared)
    return {"q": (only_a + only_b) / n, "n": n, "d": (only_a - only_b) / n, "only_a": only_a, "only_b": only_b}


def format_table(q: float, differences: Iterable[float], ns: Iterable[int], alpha: float = 0.05) -> list[str]:
    """A markdown table: for each n, the half-width and the power at each difference (``-`` where the
    difference is impossible at discordance ``q``: d^2 >= q)."""
    diffs = list(differences)
    lines = [
        "| paired episodes | 95% half-width | " + " | ".join(f"power at d = {100 * d:g}" for d in diffs) + " |",
        "|---:|---:|" + "---:|" * len(diffs),
    ]

    def cell(n: int, d: float) -> str:
        if d * d >= q:  # a difference this large cannot come with this little discordance
            return "-"
        p = power_at(n, q, d, alpha)
        return ">99%" if p > 0.995 else f"{100 * p:.0f}%"

    for n in ns:
        cells = [cell(n, d) for d in diffs]
        lines.append(f"| {n} | +-{100 * half_width(n, q, alpha):.1f} | " + " | ".join(cells) + " |")
    return lines
