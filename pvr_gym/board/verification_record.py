"""What a verification record is: the verifier's draw, the checks a recorded verification must pass
(:func:`record_problems`) and whether it still stands for the submission (:func:`binding_problem`).

The draw's seed is nobody's choice (scheme 2): it is derived from the submission's canonical content
hash and a fresh random nonce drawn when the verification runs (:func:`derive_seed`). So

* the record is bound to what it verifies: change one record of the submission, or its protocol, and
  the canonical hash changes, the draw the board re-derives is another, and the record is stale;
* a seed picked to miss altered episodes is refused: the seed must be the one the nonce derives.

A record's nonce is still drawn on the verifier's machine, so a record is a claim; CI's audit draws a
nonce of its own at every run (:func:`pvr_gym.board.verify.audit`), which nobody knows in advance.

A leaf of the verifier (numpy and hashlib), so the board can check records without importing the
verifier, which imports the board to validate what it verifies.

Examples:
    >>> seed = derive_seed(canonical_sha256(submission), nonce)
    >>> jobs = draw(submission["records"], jobs=1, episodes=4, seed=seed)
    >>> record_problems(recorded, submission)      # [] for what `pvr-gym leaderboard verify` wrote
"""

from __future__ import annotations

import hashlib
import json
import re
import secrets
from typing import Any

import numpy as np

VERDICTS = ("identical", "within tolerance", "refuted")
SCHEME = 2  # 1: the verifier's free seed (records made before 2026-12-22); 2: derived from content and a nonce
_NONCE = re.compile(r"[0-9a-f]{32}")


def canonical_sha256(submission: dict[str, Any]) -> str:
    """The sha256 of a submission's content in canonical JSON (sorted keys, no spaces, ASCII): the same
    for any formatting of the file, different for any change to a value.

    >>> canonical_sha256({"b": 1, "a": [1, 2]}) == canonical_sha256({"a": [1, 2], "b": 1})
    True
    """
    text = json.dumps(submission, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def new_nonce() -> str:
    """A fresh 128-bit nonce from the operating system's random source (hex)."""
    return secrets.token_hex(16)


def derive_seed(canonical: str, nonce: str) -> int:
    """The draw's seed for the submission with canonical hash ``canonical`` and the verifier's ``nonce``:
    the first 8 bytes of ``sha256("pvr-gym verify v2" | canonical | nonce)``, so neither alone sets it.

    >>> derive_seed("ab" * 32, "00" * 16) == derive_seed("ab" * 32, "00" * 16)
    True
    """
    if not _NONCE.fullmatch(nonce):
        raise ValueError(f"nonce {nonce!r} is not 32 lowercase hex digits (what `verify` draws)")
    digest = hashlib.sha256(f"pvr-gym verify v2\0{canonical}\0{nonce}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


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


def binding_problem(v: dict[str, Any], submission: dict[str, Any]) -> str | None:
    """Why a (possible) record no longer stands for ``submission``, or None when it does: a record of the
    old scheme (a seed its verifier chose), or one made for other content (the submission was changed
    after it was verified, or the record was re-pointed at another file)."""
    if v.get("scheme") != SCHEME:
        return "made under the old scheme (a seed its verifier chose); re-verify with `pvr-gym leaderboard verify`"
    if v.get("submission_canonical_sha256") != canonical_sha256(submission):
        return (
            f"made for other content (canonical sha256 {str(v.get('submission_canonical_sha256'))[:12]}, the "
            f"submission's is now {canonical_sha256(submission)[:12]}): re-verify it"
        )
    return None


def record_problems(v: Any, submission: dict[str, Any]) -> list[str]:
    """Why a verification record cannot be what :func:`verify` wrote for ``submission`` (empty: it can).

    The schema (fields and types, a known verdict), the seed (scheme 2: the one its nonce derives from
    the content it names), the draw (``jobs`` must be exactly what the seed draws from the submission's
    records: a hand-picked sample is refused), and the counts (the verdict follows from ``identical`` of
    ``episodes``, the differing episodes are the rest). A record made for other content is not checked
    against this content's records: it is stale (:func:`binding_problem`), not impossible."""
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
    if "scheme" in v:
        if v["scheme"] != SCHEME:
            return [f"scheme {v['scheme']!r} is not {SCHEME}"]
        canonical, nonce = v.get("submission_canonical_sha256"), v.get("nonce")
        if not isinstance(canonical, str) or not isinstance(nonce, str) or not _NONCE.fullmatch(nonce):
            return ["a scheme-2 record needs submission_canonical_sha256 and a 32-hex-digit nonce"]
        if v["seed"] != derive_seed(canonical, nonce):
            return [
                f"seed {v['seed']} is not the one nonce {nonce} derives from the content it names "
                f"({derive_seed(canonical, nonce)}): a chosen seed"
            ]
        if canonical != canonical_sha256(submission):
            return []  # stale, not impossible: binding_problem says so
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
