"""Where the leaderboard's files are: a checkout's ``leaderboard/``, else the copy an installed wheel ships.

A leaf module (standard library only), so the board (:mod:`pvr_gym.board.leaderboard`), the verifier and the
reference check (:mod:`pvr_gym.bench`) all read the same places without importing one another.
The wheel ships the schema, the paper's numbers and the committed submissions (the references of
``pvr-gym bench --check``) as ``pvr_gym.leaderboard_data``.

Examples:
    >>> submissions_dir().name
    'submissions'
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pvr_gym.bench.markdown import md_cell  # noqa: F401  (the board escapes with it)
from pvr_gym.files import sha256_stream

ROOT = Path(__file__).resolve().parents[2] / "leaderboard"  # a checkout: the board and its submissions
PACKAGED = Path(__file__).resolve().parents[1] / "leaderboard_data"  # an installed wheel's copy


def data_file(name: str) -> Path:
    """``schema.json`` / ``paper_reported.json``: the checkout's copy, else the one in the package."""
    local = ROOT / name
    return local if local.is_file() else PACKAGED / name


def submissions_dir(root: Path | None = None) -> Path:
    """``<root>/submissions``; without ``root``, the checkout's, else the installed package's copy."""
    if root is not None:
        return root / "submissions"
    local = ROOT / "submissions"
    return local if local.is_dir() else PACKAGED / "submissions"


def sha256_of(path: Path) -> str:
    return sha256_stream(path)


def verifications_dir(root: Path | None = None) -> Path:
    return (root or ROOT) / "verifications"


def verifications_file(submission_stem: str, root: Path | None = None) -> Path:
    return verifications_dir(root) / f"{submission_stem}.json"


def verifications_of(submission: Path, root: Path) -> list[dict[str, Any]]:
    """The recorded verifications of this submission, oldest first, whatever content each was made for
    (a record of other content is stale: :func:`~pvr_gym.board.verification_record.binding_problem`).
    A file that is not a JSON list of objects raises ``ValueError`` naming it (one line)."""
    path = verifications_file(submission.stem, root)
    if not path.exists():
        return []
    try:
        history = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable JSON verification file ({exc})") from None
    if not isinstance(history, list) or not all(isinstance(v, dict) for v in history):
        raise ValueError(f"{path}: a verification file must be a JSON list of records (objects)")
    return history


def find_reference(suite_name: str, suite_hash: str, pvr: str, root: Path | None = None) -> Path:
    """The committed submission for this suite version and PVR; raises naming what was looked for."""
    folder = submissions_dir(root)
    for path in sorted(folder.glob("*.json")):
        data = json.loads(path.read_text())
        if data["suite"]["name"] == suite_name and data["suite"]["hash"] == suite_hash and data["pvr"]["name"] == pvr:
            return path
    raise FileNotFoundError(
        f"no reference submission for suite {suite_name!r} ({suite_hash[:12]}) and PVR {pvr!r} in {folder}; "
        "pass one with --reference FILE"
    )
