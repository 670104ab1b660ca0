"""The verification draw nobody chooses (issue 44): its arithmetic against the real draw, on the board's
own submissions."""

from __future__ import annotations

import json

import pytest

from pvr_gym.board.files import ROOT
from pvr_gym.board.verification_record import canonical_sha256, derive_seed, draw, new_nonce
from pvr_gym.board.verify import miss_probability


def _key(r):
    return (r["task"], r["method"], r["seed"], r["condition"], r["episode_seed"])


def _rank_v1(pvr: str) -> dict:
    """The PVR's `rank` v1 submission (the numbers below are v1's; v2 submissions sit beside it)."""
    docs = [json.loads(p.read_text()) for p in sorted((ROOT / "submissions").glob(f"{pvr}-rank-*.json"))]
    (doc,) = [d for d in docs if (d["suite"]["name"], d["suite"]["version"]) == ("rank", 1)]  # not rank-te
    return doc


def _relabel_attack():
    """Lite0's `rank` records relabelled as Lite1: the episodes whose outcome differs from Lite1's own run."""
    lite0, lite1 = (_rank_v1(f"efficientnet-{n}") for n in ("lite0", "lite1"))
    real = {_key(r): (r["success"], r["steps"]) for r in lite1["records"]}
    altered = {_key(r) for r in lite0["records"] if (r["success"], r["steps"]) != real[_key(r)]}
    return lite0["records"], altered


def test_the_relabel_forgery_survives_one_fresh_draw_with_the_stated_chance():
    """docs/leaderboard.md states these numbers: 184 of 324 episodes differ; one job x 4 episodes misses
    them all with chance 0.157% (3 seeds in 3,000 were found by search), two jobs x 4 with 1.2e-6."""
    records, altered = _relabel_attack()
    assert len(records) == 324 and len(altered) == 184
    assert miss_probability(records, altered, jobs=1, episodes=4) == pytest.approx(1.5713e-3, rel=1e-3)
    assert miss_probability(records, altered, jobs=2, episodes=4) == pytest.approx(1.247e-6, rel=1e-3)


def test_miss_probability_is_what_the_draw_does():
    """The exact formula against 4,000 draws of the real sampler from derived seeds."""
    records, altered = _relabel_attack()
    # A milder forgery, so that misses are frequent enough to count: one job's altered episodes only.
    job = sorted({k[:3] for k in altered})[0]
    some = {k for k in altered if k[:3] == job}
    want = miss_probability(records, some, jobs=2, episodes=3)
    canonical = "ab" * 32
    conditions = {k[3] for k in some}
    misses = 0
    n = 4_000
    for i in range(n):
        sample = draw(records, 2, 3, derive_seed(canonical, f"{i:032x}"))
        hit = any(
            (j["task"], j["method"], j["seed"], c, e) in some
            for j in sample
            for e in j["episode_seeds"]
            for c in conditions
        )
        misses += not hit
    se = (want * (1 - want) / n) ** 0.5
    assert abs(misses / n - want) < 5 * se, (misses / n, want)


def test_the_seed_depends_on_every_byte_of_content_and_on_the_nonce():
    records, _ = _relabel_attack()
    data = {"records": records}
    nonce = new_nonce()
    assert len(nonce) == 32 and nonce != new_nonce()
    base = derive_seed(canonical_sha256(data), nonce)
    flipped = json.loads(json.dumps(data))
    flipped["records"][7]["steps"] += 1
    assert derive_seed(canonical_sha256(flipped), nonce) != base
    assert derive_seed(canonical_sha256(data), new_nonce()) != base
    assert canonical_sha256(json.loads(json.dumps(data, indent=3))) == canonical_sha256(
        data
    )  # formatting is not content
    with pytest.raises(ValueError, match="not 32 lowercase hex digits"):
        derive_seed(canonical_sha256(data), "453")
