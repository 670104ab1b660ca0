"""The reset-seed ranges, in one place: test starts (reported), dev starts (tuning), demo starts.

``[0, 500,000)`` test starts, ``10,000 * training seed + e`` per training seed; ``[500,000, 1,000,000)``
dev starts for recipes, TE parameters and severities (never reported); ``[1,000,000, ...)`` the scripted
experts' demonstrations. So no evaluation ever starts where a demo did, and nothing tuned on dev starts
is scored on them.

Examples:
    >>> test_seeds(1, 3), dev_seeds(0, 2)
    ([10000, 10001, 10002], [500000, 500001])
"""

from __future__ import annotations

SEED_STRIDE = 10_000  # starts per training seed
DEV_SEED_BASE = 500_000
DEMO_SEED_BASE = 1_000_000


def test_seeds(training_seed: int, episodes: int) -> list[int]:
    """The reported evaluation starts of training seed ``training_seed`` (the same for every method and condition)."""
    return [SEED_STRIDE * training_seed + e for e in range(episodes)]


def dev_seeds(training_seed: int, episodes: int) -> list[int]:
    """Tuning starts: disjoint from the test starts and the demos."""
    return [DEV_SEED_BASE + SEED_STRIDE * training_seed + e for e in range(episodes)]
