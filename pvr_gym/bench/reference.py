"""Does this install reproduce the reference numbers? Compare a finished run with committed records.

The reference is a leaderboard submission of the same suite (same protocol hash) and PVR. Verdicts:

* ``identical``: every episode has the same success and step count (expected on the same machine kind:
  same software, same CPU renderer; the main job is deterministic);
* ``within tolerance``: episodes differ, but per (method, condition) the mean success is within
  ``TOLERANCE`` and at least ``MIN_AGREEMENT`` of the paired episodes agree on success (expected
  across GL drivers or CPUs: renders differ by a few pixel values, a few borderline episodes flip);
* ``different``: outside that, i.e. this install does not reproduce the reference.

Examples:
    >>> report = compare(run_records, reference_records); report.verdict
    'identical'
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .jobs import _record_key as _key

TOLERANCE = 0.15  # absolute mean success per (method, condition)
MIN_AGREEMENT = 0.8  # fraction of paired episodes with the same success


@dataclasses.dataclass
class Comparison:
    verdict: str
    episodes: int
    identical: int
    success_agreement: float
    cells: list[dict[str, Any]]
    missing: int

    def format(self) -> str:
        lines = [
            f"reference check: {self.verdict.upper()} ({self.identical}/{self.episodes} episodes identical, "
            f"{self.success_agreement:.0%} agree on success; tolerance: |mean difference| <= {TOLERANCE:.0%} per "
            f"method and condition and >= {MIN_AGREEMENT:.0%} agreement)",
            "| method | condition | this run | reference | difference |",
            "|---|---|---:|---:|---:|",
        ]
        for c in self.cells:
            lines.append(
                f"| {c['method']} | {c['condition']} | {c['run']:.1%} | {c['reference']:.1%} | {c['run'] - c['reference']:+.1%} |"
            )
        if self.missing:
            lines.append(f"{self.missing} reference episodes are missing from this run (is it finished?)")
        return "\n".join(lines)


def compare(run: list[dict[str, Any]], reference: list[dict[str, Any]]) -> Comparison:
    """Compare per-episode records (see module docstring for the verdicts)."""
    mine = {_key(r): r for r in run}
    ref = {_key(r): r for r in reference}
    shared = sorted(set(mine) & set(ref))
    missing = len(set(ref) - set(mine))
    identical = sum(
        bool(mine[k]["success"]) == bool(ref[k]["success"]) and mine[k]["steps"] == ref[k]["steps"] for k in shared
    )
    agree = sum(bool(mine[k]["success"]) == bool(ref[k]["success"]) for k in shared)
    cells = []
    for method, condition in sorted({(k[1], k[3]) for k in shared}):
        ks = [k for k in shared if k[1] == method and k[3] == condition]
        cells.append(
            {
                "method": method,
                "condition": condition,
                "run": sum(bool(mine[k]["success"]) for k in ks) / len(ks),
                "reference": sum(bool(ref[k]["success"]) for k in ks) / len(ks),
            }
        )
    agreement = agree / len(shared) if shared else 0.0
    if missing or not shared:
        verdict = "incomplete"
    elif identical == len(shared):
        verdict = "identical"
    elif agreement >= MIN_AGREEMENT and all(abs(c["run"] - c["reference"]) <= TOLERANCE for c in cells):
        verdict = "within tolerance"
    else:
        verdict = "different"
    return Comparison(verdict, len(shared), identical, agreement, cells, missing)
