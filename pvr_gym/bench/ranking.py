"""Rank the PVRs of one suite version and say which differences are resolved.

Every pair of PVRs is compared on the same episodes (paired, the hierarchical bootstrap of
:mod:`pvr_gym.bench.stats`); a pair is *resolved* when its 95% interval excludes 0. The PVRs are ordered
by pooled success (every condition of the suite, clean and perturbed) and given group letters, the
compact letter display of multiple-comparison tables: PVRs that share a letter are not told apart. The
intervals are per pair, not corrected for the number of pairs (15 for 6 PVRs): a board of many PVRs
will show a spurious resolved pair now and then, which is why verdicts quote their intervals.

Examples:
    >>> ranking = rank_pvrs([("lite2", lite2_records), ("lite0", lite0_records), ("random", floor_records)])
    >>> [(r["pvr"], r["letters"]) for r in ranking["rows"]]
    [('lite2', 'a'), ('lite0', 'a'), ('random', 'b')]
"""

from __future__ import annotations

import string
from itertools import combinations
from typing import Any

from .compare_pvrs import comparison_method, latest_by_suite, pvr_table

POOLED = "all"  # every condition of the suite, clean and perturbed


def group_letters(order: list[str], resolved: set[frozenset[str]]) -> dict[str, str]:
    """Compact letter display for PVRs listed best first: two PVRs share a letter exactly when their pair
    is not resolved (Piepho's insert-and-absorb, 2004). Start from one group holding every PVR; for each
    resolved pair, split every group holding both into one without either side; drop groups inside
    another. The groups get letters in the order of their best members.

    The "underline" display (runs of consecutive PVRs) is simpler but can give two unresolved PVRs
    different letters when a PVR ranked between them is resolved against one of them.

    >>> group_letters(["a", "b", "c"], {frozenset({"a", "c"})})
    {'a': 'a', 'b': 'ab', 'c': 'b'}
    """
    rank = {name: i for i, name in enumerate(order)}
    groups: list[frozenset[str]] = [frozenset(order)]
    for pair in sorted(resolved, key=lambda p: sorted(rank[n] for n in p)):
        x, y = sorted(pair, key=rank.__getitem__)
        split: list[frozenset[str]] = []
        for g in groups:
            split += [g - {x}, g - {y}] if x in g and y in g else [g]
        groups = [g for g in dict.fromkeys(split) if g and not any(g < h for h in split)]
    groups.sort(key=lambda g: sorted(rank[n] for n in g))
    alphabet = string.ascii_lowercase + string.ascii_uppercase
    letters = {name: "" for name in order}
    for index, g in enumerate(groups):
        for name in sorted(g, key=rank.__getitem__):
            letters[name] += alphabet[index % len(alphabet)]
    return letters


def rank_pvrs(
    entries: list[tuple[str, list[dict[str, Any]]]],
    method: str = "global+te",
    reps: int = 2000,
) -> dict[str, Any]:
    """Order ``entries`` ((PVR name, records) of one suite version) by ``method``'s pooled success and
    compare every pair. Returns ``rows`` (best first: pooled / clean / perturbed mean with intervals and
    the group letters) and ``pairs`` (every pair and condition: ``a - b`` with its interval and
    ``resolved``, both on these tasks, i.e. tasks fixed; with two tasks or more also ``across_tasks``: the
    interval with tasks resampled, its verdict, the between-task SD of the difference, the tasks each side
    wins and the per-task differences). ``letters`` are on these tasks; with two tasks or more each row also
    has ``letters_across_tasks``, from the pooled pairs resolved across tasks."""
    names = [p for p, _ in entries]
    if len(set(names)) != len(names):
        raise ValueError(f"one submission per PVR and suite version, got {sorted(names)}")
    has_perturbed = any(r["condition"] != "clean" for _, recs in entries for r in recs)
    conditions = [POOLED, "clean", *(["perturbed"] if has_perturbed else [])]
    tables = {c: pvr_table(entries, method, c) for c in conditions}
    means = {c: {p: tables[c].aggregate(p, c, reps)["mean"] for p in names} for c in conditions}
    order = sorted(names, key=lambda p: (-means[POOLED][p][0], p))
    pairs = []
    for c in conditions:
        for a, b in combinations(order, 2):  # a ranked above b: a - b is >= 0 on the pooled condition
            d = tables[c].difference((a, c), (b, c), reps)
            _, lo, hi = d["mean_diff"]
            pair = {
                "a": a,
                "b": b,
                "condition": c,
                "mean_diff": d["mean_diff"],
                "prob_improvement": d["prob_improvement"],
                "resolved": bool(lo > 0 or hi < 0),
            }
            if len(tables[c].tasks) > 1:
                x = tables[c].across_tasks((a, c), (b, c), reps)
                _, xlo, xhi = x["mean_diff"]
                pair["across_tasks"] = {
                    "mean_diff": x["mean_diff"],
                    "resolved": bool(xlo > 0 or xhi < 0),
                    "between_task_sd": x["between_task_sd"],
                    "wins": x["wins"],
                    "per_task": x["per_task"],
                }
            pairs.append(pair)
    pooled = [d for d in pairs if d["condition"] == POOLED]
    letters = group_letters(order, {frozenset({d["a"], d["b"]}) for d in pooled if d["resolved"]})
    across = None
    if all("across_tasks" in d for d in pooled):  # two tasks or more: the letters of tasks as a sample too
        across = group_letters(order, {frozenset({d["a"], d["b"]}) for d in pooled if d["across_tasks"]["resolved"]})
    rows = [
        {
            "pvr": p,
            "letters": letters[p],
            **({"letters_across_tasks": across[p]} if across else {}),
            **{c: means[c][p] for c in conditions},
            "episodes": tables[POOLED].data[(p, POOLED)].size,
        }
        for p in order
    ]
    return {"method": method, "conditions": conditions, "rows": rows, "pairs": pairs}


def rankings_by_suite(documents: list[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """:func:`~pvr_gym.bench.ranking.rank_pvrs` of each suite version with at least three PVRs (with two,
    the paired rows say it all); each carries ``suite``: "name vN", and ``current``: the suite's current
    version when this one is retired (else None)."""
    from .suites import SUITES

    out = []
    for suite, latest in latest_by_suite(documents):
        if len(latest) < 3:
            continue
        entries = [(name, d["records"]) for name, d in latest.items()]
        ranking = rank_pvrs(entries, method=comparison_method(latest), reps=reps)
        now = SUITES.get(suite["name"])
        current = now.version if now is not None and now.version != suite["version"] else None
        out.append({"suite": f"{suite['name']} v{suite['version']}", "current": current, **ranking})
    return out
