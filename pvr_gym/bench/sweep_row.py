"""One dev-start evaluation of a trained BC policy, as a sweep's row fields and its log line: the shape
``scripts/bc_sweep.py`` and ``scripts/task_survey.py`` share.

Example:
    >>> stats = {"train_loss": 0.0012, "val_loss": 0.0339}
    >>> outcome_fields([True, False], stats)["success"]
    0.5
    >>> outcome_text([True, False, True, True], stats)
    '75% (3/4), train 0.0012 val 0.0339'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def outcome_fields(successes: Sequence[bool], stats: Mapping[str, Any]) -> dict[str, Any]:
    """The row fields of one evaluation: success rate, every episode's outcome, and the fit's losses."""
    if not successes:
        raise ValueError("an evaluation row needs at least one episode, got none")
    per_episode = [bool(s) for s in successes]
    return {
        "success": sum(per_episode) / len(per_episode),
        "per_episode": per_episode,
        "train_loss": stats["train_loss"],
        "val_loss": stats["val_loss"],
    }


def outcome_text(successes: Sequence[bool], stats: Mapping[str, Any]) -> str:
    """``'65% (13/20), train 0.0012 val 0.0339'``; a fit without a validation split reads ``val -``."""
    fields = outcome_fields(successes, stats)
    wins, n = sum(fields["per_episode"]), len(fields["per_episode"])
    val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
    return f"{fields['success']:.0%} ({wins}/{n}), train {stats['train_loss']:.4f} val {val}"
