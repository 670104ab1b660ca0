"""Paired PVR-vs-PVR differences: every PVR of a suite version is evaluated on the same episode seeds,
so two PVRs' success can be compared episode by episode, with the same hierarchical bootstrap as the
methods (seeds, then episodes, stratified by task; one resampling shared by both PVRs).

References on the board: the random-weight floor (a PVR named ``random-*``) and the default PVR.
Submissions of different suite versions (hashes) are never compared.

Examples:
    >>> pairs = pairs_by_suite([lite2_summary, random_summary, lite0_summary])  # submissions or summaries
    >>> print("\n".join(format_pairs(pairs)))
    >>> diffs = pvr_differences([("lite2", lite2_records), ("random-lite2", random_records)], method="global+te")
    >>> diffs[0]["mean_diff"]     # (estimate, low, high) of lite2 minus random-lite2
"""

from __future__ import annotations

from typing import Any

from ..defaults import DEFAULT_PVR
from .markdown import md_cell as _md
from .stats import ScoreTable

DEFAULT_REFERENCE = DEFAULT_PVR  # the offline default PVR


def floor_of(pvrs: list[str]) -> str | None:
    """The random-weight floor among ``pvrs`` (a name starting ``random-``), if any."""
    return next((p for p in sorted(pvrs) if p.startswith("random-")), None)


def floor_for(pvr: str, pvrs: list[str]) -> str | None:
    """``pvr``'s own floor (``random-<pvr>``: the same architecture with random weights) when it is among
    ``pvrs``, else the first floor there is; None for a floor itself or where there is none.

    >>> floor_for("mobilenet-v2", ["mobilenet-v2", "random-efficientnet-lite2", "random-mobilenet-v2"])
    'random-mobilenet-v2'
    """
    if pvr.startswith("random-"):
        return None
    own = f"random-{pvr}"
    return own if own in pvrs else floor_of(pvrs)


def pvr_table(entries: list[tuple[str, list[dict[str, Any]]]], method: str, condition: str) -> ScoreTable:
    """A score table whose "methods" are the PVRs: ``method``'s episodes in ``condition`` (``perturbed``
    pools every non-clean condition, ``all`` every condition), aligned by task, seed and episode seed."""
    records = []
    for pvr, recs in entries:
        for r in recs:
            if condition == "all":
                wanted = True
            elif condition == "perturbed":
                wanted = r["condition"] != "clean"
            else:
                wanted = r["condition"] == condition
            if r["method"] != method or not wanted:
                continue
            # Pooling conditions: the episode key carries the condition so that each stays its own episode.
            records.append(
                {**r, "method": pvr, "condition": condition, "episode_seed": (r["condition"], r["episode_seed"])}
            )
    return ScoreTable.from_records(records)


def pvr_differences(
    entries: list[tuple[str, list[dict[str, Any]]]],
    method: str = "global+te",
    conditions: tuple[str, ...] = ("clean", "perturbed"),
    references: tuple[str, ...] | None = None,
    reps: int = 2000,
) -> list[dict[str, Any]]:
    """For each PVR and each reference (by default its floor, :func:`floor_for`, and the default PVR):
    ``pvr - reference`` of ``method``'s mean success per condition, with its 95% interval, P(pvr >
    reference) and whether the interval excludes 0 (``resolved``). ``entries``: (PVR name, records) of
    one suite version."""
    names = [p for p, _ in entries]
    if len(set(names)) != len(names):
        raise ValueError(f"one submission per PVR and suite version, got {sorted(names)}")

    def refs_of(pvr: str) -> list[str]:
        if references is not None:
            return [r for r in references if r != pvr]
        default = DEFAULT_REFERENCE if DEFAULT_REFERENCE in names else None
        if default is not None and floor_for(default, names) == pvr:
            default = None  # the default's own floor minus the default: the mirror of a row already there
        return [r for r in (floor_for(pvr, names), default) if r is not None and r != pvr]

    # Reference-major order (each floor, then the default), as the board lists them.
    floors = sorted({f for p in names if (f := floor_for(p, names)) is not None})
    ordered = [*floors, DEFAULT_REFERENCE] if references is None else list(references)
    has_perturbed = any(r["condition"] != "clean" for _, recs in entries for r in recs)
    out = []
    for condition in conditions:
        if condition == "perturbed" and not has_perturbed:
            continue
        table = pvr_table(entries, method, condition)
        for ref in ordered:
            for pvr in names:
                if pvr == ref or ref not in refs_of(pvr):
                    continue
                d = table.difference((pvr, condition), (ref, condition), reps)
                _, lo, hi = d["mean_diff"]
                out.append(
                    {
                        "pvr": pvr,
                        "reference": ref,
                        "method": method,
                        "condition": condition,
                        "mean_diff": d["mean_diff"],
                        "prob_improvement": d["prob_improvement"],
                        "resolved": bool(lo > 0 or hi < 0),
                    }
                )
    return out


def latest_by_suite(documents: list[dict[str, Any]]) -> list[tuple[dict[str, Any], dict[str, dict[str, Any]]]]:
    """Group submissions or summaries by suite version (hash): (suite definition, {PVR: its latest
    document}) for each version with at least two PVRs."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for doc in documents:
        groups.setdefault(doc["suite"]["hash"], []).append(doc)
    out = []
    for group in groups.values():
        latest: dict[str, dict[str, Any]] = {}
        for doc in sorted(group, key=lambda d: d.get("created", "")):
            latest[doc["pvr"]["name"]] = doc
        if len(latest) >= 2:
            out.append((next(iter(latest.values()))["suite"], dict(sorted(latest.items()))))
    return out


def comparison_method(docs: dict[str, dict[str, Any]]) -> str:
    """The method PVRs are compared on: ``global+te`` where the suite has it, else its first method."""
    methods = {r["method"] for d in docs.values() for r in d["records"]}
    return "global+te" if "global+te" in methods else sorted(methods)[0]


def pairs_by_suite(documents: list[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """Paired PVR differences within each suite version (same suite hash) of ``documents``
    (submissions or results-folder summaries: ``suite``, ``pvr``, ``created``, ``records``). For a PVR
    with several documents of one version the latest counts. ``global+te`` is compared where the suite
    has it. Each row carries ``suite``: "name vN"."""
    out = []
    for suite, latest in latest_by_suite(documents):
        entries = [(name, d["records"]) for name, d in latest.items()]
        for d in pvr_differences(entries, method=comparison_method(latest), reps=reps):
            out.append({"suite": f"{suite['name']} v{suite['version']}", **d})
    return out


def _pct(ci) -> str:
    est, lo, hi = ci
    return f"{100 * est:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def format_pairs(pairs: list[dict[str, Any]]) -> list[str]:
    """A markdown table of :func:`pairs_by_suite` rows (points of success), one line per string."""
    lines = [
        "| suite | PVR | minus | method | condition | difference (points) | P(PVR > reference) | resolved |",
        "|---|---|---|---|---|---:|---:|---|",
    ]
    for d in pairs:
        p, plo, phi = d["prob_improvement"]
        lines.append(
            f"| {_md(d['suite'])} | {_md(d['pvr'])} | {_md(d['reference'])} | {_md(d['method'])} | {d['condition']} | "
            f"{_pct(d['mean_diff'])} | {100 * p:.0f}% [{100 * plo:.0f}, {100 * phi:.0f}] | "
            f"{'yes' if d['resolved'] else 'no: not resolved'} |"
        )
    return lines
