"""What a verification record is: the verifier's draw from its seed, and the checks a recorded
verification must pass (:func:`record_problems`) before the board shows it.

A leaf of the verifier (numpy only), so the board can check records without importing the verifier,
which imports the board to validate what it verifies.

Examples:
    >>> jobs = draw(submission["records"], jobs=1, episodes=4, seed=20261218)
    >>> record_problems(recorded, submission)      # [] for what `pvr-gym leaderboard verify` wrote
"""

from __future__ import annotations

from typing import Any

import numpy as np

VERDICTS = ("identical", "within tolerance", "refuted")


def draw(records: list[dict[str, Any]], jobs: int, episodes: int, seed: int) -> list[dict[str, Any]]:
    """The verifier's sample: ``jobs`` distinct (task, method, seed) jobs and, per drawn job, ``episodes``
    of its episode seeds (used in every condition). Depends only on the records' keys and ``seed``.

    >>> recs = [{"task": "T", "method": "m", "seed": 0, "condition": "clean", "episode_seed": e} for e in range(6)]
    >>> draw(recs, 1, 2, seed=0) == draw(recs, 1, 2, seed=0)
    True
    """
    if jobs < 1 or episodes < 1:
        raise ValueError(f"--jobs and --episodes must be >= 1, got {jobs} and {episodes}")
    rng = np.random.default_rng(seed)
    all_jobs = sorted({(r["task"], r["method"], int(r["seed"])) for r in records})
    picked = sorted(rng.choice(len(all_jobs), size=min(jobs, len(all_jobs)), replace=False).tolist())
    out = []
    for i in picked:
        task, method, s = all_jobs[i]
        seeds = sorted(
            {int(r["episode_seed"]) for r in records if (r["task"], r["method"], r["seed"]) == (task, method, s)}
        )
        chosen = sorted(int(seeds[j]) for j in rng.choice(len(seeds), size=min(episodes, len(seeds)), replace=False))
        out.append({"task": task, "method": method, "seed": s, "episode_seeds": chosen})
    return out


def success_flips(differing: list[Any]) -> int:
    """How many differing episodes flipped success (a step count that moved is not a flip); entries that
    are not ``{"submitted": {...}, "rerun": {...}}`` count as none (a malformed record is refused elsewhere)."""
    return sum(
        isinstance(d, dict)
        and isinstance(d.get("submitted"), dict)
        and isinstance(d.get("rerun"), dict)
        and bool(d["submitted"].get("success")) != bool(d["rerun"].get("success"))
        for d in differing
    )


_RECORD_FIELDS: dict[str, type | tuple[type, ...]] = {
    "submission": str,
    "submission_sha256": str,
    "verdict": str,
    "seed": int,
    "jobs": list,
    "episodes": int,
    "identical": int,
    "differing": list,
    "date": str,
    "machine": dict,
}


def record_problems(v: Any, submission: dict[str, Any]) -> list[str]:
    """Why a verification record cannot be what :func:`verify` wrote for ``submission`` (empty: it can).

    The schema (fields and types, a known verdict), the draw (``jobs`` must be exactly what the record's
    ``seed`` draws from the submission's records: a hand-picked sample is refused), and the counts (the
    verdict follows from ``identical`` of ``episodes``, the differing episodes are the rest)."""
    if not isinstance(v, dict):
        return [f"a verification record must be an object, got {type(v).__name__}"]
    problems = [
        f"field {k!r} missing or not {t.__name__ if isinstance(t, type) else t}"
        for k, t in _RECORD_FIELDS.items()
        if not isinstance(v.get(k), t) or (t is int and isinstance(v.get(k), bool))
    ]
    if problems:
        return problems
    if v["verdict"] not in VERDICTS:
        return [f"verdict {v['verdict']!r} is not one of {', '.join(VERDICTS)}"]
    jobs = v["jobs"]
    if not jobs or not all(isinstance(j, dict) and isinstance(j.get("episode_seeds"), list) for j in jobs):
        return ["jobs: not a list of drawn jobs with their episode_seeds"]
    per_job = max(len(j["episode_seeds"]) for j in jobs)
    try:
        expected = draw(submission["records"], len(jobs), per_job, v["seed"])
    except (ValueError, KeyError, TypeError) as exc:
        return [f"the draw of seed {v['seed']} cannot be recomputed ({exc})"]
    if jobs != expected:
        return [f"jobs are not what seed {v['seed']} draws from the submission (a hand-picked or edited sample)"]
    if v["identical"] + len(v["differing"]) != v["episodes"] or v["identical"] < 0:
        return [
            f"counts do not add up: {v['identical']} identical + {len(v['differing'])} differing != {v['episodes']}"
        ]
    if (v["verdict"] == "identical") != (v["identical"] == v["episodes"]):
        return [f"verdict {v['verdict']!r} contradicts {v['identical']}/{v['episodes']} identical episodes"]
    if v["verdict"] == "within tolerance":
        from pvr_gym.bench.machine import allowed_flips

        flips = success_flips(v["differing"])
        if flips > allowed_flips(v["episodes"]):
            return [
                f"verdict 'within tolerance' with {flips} success flips of {v['episodes']} episodes: the tolerance "
                f"allows {allowed_flips(v['episodes'])}"
            ]
    conditions = {r["condition"] for r in submission["records"]}
    drawn = sum(len(j["episode_seeds"]) for j in jobs) * len(conditions)
    if v["episodes"] != drawn:
        return [f"episodes {v['episodes']} is not the {drawn} the drawn jobs hold in {len(conditions)} condition(s)"]
    return []
