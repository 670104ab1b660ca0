"""Validate a submission, trusting nothing that can be recomputed, and store it on the board.

A submission is the ``summary.json`` that ``pvr-gym bench`` writes. Validation checks, in order: the
file (exists, not huge, valid JSON -- a truncated file gets a clear message); the JSON Schema in
``leaderboard/schema.json`` (errors name the JSON path); the suite (a known suite, same version and
hash); the protocol (every task x method x seed x condition x episode seed exactly once: missing,
unexpected, duplicate and contradictory records are each reported); the provenance (a registered PVR
with its weights); and the aggregates, recomputed from the records and compared with the claimed ones.

Examples:
    >>> problems = validate("results/quick-efficientnet-lite2/summary.json")
    >>> problems        # [] when the submission is valid
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import Counter
from pathlib import Path
from typing import Any

from pvr_gym.atomic import atomic_copy
from pvr_gym.board.files import ROOT, data_file

MAX_BYTES = 64 * 1024 * 1024
PVR_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")


class SubmissionError(ValueError):
    """A submission was refused; ``problems`` lists every reason."""

    def __init__(self, path: str | Path, problems: list[str]):
        self.problems = problems
        super().__init__(f"{path}: refused:\n  - " + "\n  - ".join(problems))


def _load(path: Path) -> tuple[Any, list[str]]:
    if not path.is_file():
        return None, [f"no such file: {path}"]
    size = path.stat().st_size
    if size > MAX_BYTES:
        return None, [f"file is {size / 2**20:.0f} MiB; submissions are limited to {MAX_BYTES // 2**20} MiB"]
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        return None, [f"not UTF-8 text ({exc.reason} at byte {exc.start})"]
    try:
        return json.loads(text), []
    except RecursionError:
        return None, ["JSON nested too deeply to read (a submission is a flat object of records)"]
    except json.JSONDecodeError as exc:
        truncated = exc.pos >= len(text.rstrip()) - 1 or exc.msg.startswith("Unterminated string")
        hint = " (the file looks truncated)" if truncated else ""
        return None, [f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}{hint}"]


def _schema_problems(data: Any) -> list[str]:
    import jsonschema

    schema = json.loads(data_file("schema.json").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(data), key=lambda e: list(e.absolute_path))
    out = [f"schema: at {e.json_path}: {e.message}" for e in errors[:20]]
    if len(errors) > 20:
        out.append(f"schema: ... and {len(errors) - 20} more errors")
    return out


def _protocol_problems(data: dict) -> list[str]:
    from pvr_gym.bench import get_suite

    name, version, digest = (data["suite"][k] for k in ("name", "version", "hash"))
    try:
        suite = get_suite(name, version)
    except ValueError as exc:
        return [f"suite: {exc}"]
    definition = data["suite"].get("definition")
    if suite.version != version or not suite.accepts(digest, definition):
        return [
            f"suite: {name!r} v{version} with hash {digest[:12]} is not this pvr-gym's {name!r} v{suite.version} "
            f"(hash {suite.hash[:12]}); rerun with the current suite"
        ]
    if not suite.same_protocol(definition or {}):
        return ["suite: the definition does not match its hash"]
    problems = []
    keys = [(r["task"], r["method"], r["seed"], r["condition"], r["episode_seed"]) for r in data["records"]]
    outcome: dict[tuple, set] = {}
    for key, r in zip(keys, data["records"], strict=True):
        outcome.setdefault(key, set()).add((r["success"], r["steps"]))
    contradictory = [k for k, v in outcome.items() if len(v) > 1]
    duplicates = [k for k, n in Counter(keys).items() if n > 1 and k not in contradictory]
    if contradictory:
        problems.append(
            f"records: {len(contradictory)} contradictory (same episode, different outcome), e.g. {contradictory[0]}"
        )
    if duplicates:
        problems.append(f"records: {len(duplicates)} duplicated, e.g. {duplicates[0]}")
    expected = {
        (t, m.name, s, c.name, e)
        for t in suite.tasks
        for m in suite.methods
        for s in suite.seeds
        for c in suite.conditions
        for e in suite.episode_seeds(s)
    }
    missing, extra = expected - set(keys), set(keys) - expected
    if missing:
        cells = sorted({k[:4] for k in missing})
        problems.append(
            f"records: {len(missing)} missing episodes in {len(cells)} (task, method, seed, condition) cells, e.g. {cells[0]}"
        )
    if extra:
        problems.append(f"records: {len(extra)} not in the {name!r} protocol, e.g. {sorted(extra)[0]}")
    return problems


def _provenance_problems(data: dict) -> list[str]:
    """The PVR must be one this install knows (built in, or from an installed plugin), and the weights
    the submission names must be the ones that PVR loads: the registry's sha256, else the prefix upstream
    publishes, else this machine's pin; a random-weight PVR names none, a pretrained one must."""
    from pvr_gym.encoders import get_spec
    from pvr_gym.encoders.weights import read_pin

    name, sha = data["pvr"]["name"], data["pvr"].get("weights_sha256")
    if not PVR_NAME.fullmatch(name):
        return [
            f"pvr: name {name[:60]!r}{'...' if len(name) > 60 else ''} is not a PVR name "
            "(1-100 characters: letters, digits and . _ + -, starting with a letter or digit)"
        ]
    try:
        spec = get_spec(name)
    except ValueError:
        return [
            f"pvr: {name!r} is not a registered PVR nor one of an installed plugin (`pvr-gym pvr list`); "
            "install the package that provides it, then validate again"
        ]
    if spec.random_weights or spec.weights is None:
        return [] if sha is None else [f"pvr: {name!r} has random weights, but the submission names weights {sha[:12]}"]
    if not sha:
        return [f"pvr: {name!r} is pretrained, but the submission names no weights_sha256"]
    w = spec.weights
    if w.sha256 is not None:
        ok, want = sha == w.sha256, f"the registry's {w.sha256[:12]}"
    elif w.sha256_prefix is not None:
        ok, want = sha.startswith(w.sha256_prefix), f"one starting {w.sha256_prefix} (upstream's prefix)"
    else:
        pin = read_pin(name, w.filename)
        ok, want = pin is None or sha == pin, f"this machine's pin {pin[:12] if pin else ''}"
    return [] if ok else [f"pvr: weights {sha[:12]} are not {name!r}'s: expected {want}"]


def _compare(claimed: Any, actual: Any, path: str, out: list[str]) -> None:
    if len(out) >= 10:
        return
    if isinstance(actual, dict):
        if not isinstance(claimed, dict) or set(claimed) != set(actual):
            out.append(f"aggregates: at {path}: keys differ from the recomputed ones")
            return
        for k in actual:
            _compare(claimed[k], actual[k], f"{path}.{k}", out)
    elif isinstance(actual, (list, tuple)):
        if not isinstance(claimed, (list, tuple)) or len(claimed) != len(actual):
            out.append(f"aggregates: at {path}: claimed {claimed!r}, recomputed {actual!r}")
            return
        for i, (c, a) in enumerate(zip(claimed, actual, strict=True)):
            _compare(c, a, f"{path}[{i}]", out)
    elif isinstance(actual, float):
        if not isinstance(claimed, (int, float)) or not math.isclose(claimed, actual, rel_tol=1e-9, abs_tol=1e-9):
            out.append(f"aggregates: at {path}: claimed {claimed!r}, recomputed {actual!r}")
    elif claimed != actual:
        out.append(f"aggregates: at {path}: claimed {claimed!r}, recomputed {actual!r}")


def validate(path: str | Path) -> list[str]:
    """Every reason to refuse the submission at ``path`` (empty: valid)."""
    from pvr_gym.bench.stats import summarize

    data, problems = _load(Path(path))
    if problems:
        return problems
    problems = _schema_problems(data)
    if problems:
        return problems
    problems = _protocol_problems(data) + _provenance_problems(data)
    if problems:
        return problems
    recomputed = json.loads(json.dumps(summarize(data["records"])))
    for key in ("tasks", "seeds", "episodes_per_run", "aggregates", "drops", "differences"):
        _compare(data[key], recomputed[key], f"$.{key}", problems)
    if "factors" in data:  # per-factor aggregates (submissions made before them have none; the board recomputes)
        _compare(data["factors"], recomputed["factors"], "$.factors", problems)
    return problems


def submission_name(data: dict, raw: bytes) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "-" for ch in data["pvr"]["name"])
    return f"{safe}-{data['suite']['name']}-{hashlib.sha256(raw).hexdigest()[:12]}.json"


def submit(path: str | Path, root: Path | None = None) -> Path:
    """Validate, then copy into ``leaderboard/submissions/<pvr>-<suite>-<hash>.json``."""
    path = Path(path)
    problems = validate(path)
    if problems:
        raise SubmissionError(path, problems)
    raw = path.read_bytes()
    data = json.loads(raw)
    dest = (root or ROOT) / "submissions" / submission_name(data, raw)
    for other in sorted(dest.parent.glob("*.json")):
        if other != dest and row_key(json.loads(other.read_text())) == row_key(data):
            raise SubmissionError(path, [duplicate_problem(row_key(data), other)])
    atomic_copy(path, dest)
    return dest


def row_key(data: dict) -> tuple[str, str, int, str | None]:
    """What one board row stands for: (PVR, suite, suite version, weights sha256). One submission each:
    copies that differ in anything else (a device string, a date) would fill the board with one PVR."""
    return (
        data["pvr"]["name"],
        data["suite"]["name"],
        int(data["suite"]["version"]),
        data["pvr"].get("weights_sha256"),
    )


def duplicate_problem(key: tuple, other: Path) -> str:
    pvr, suite, version, weights = key
    return (
        f"duplicates {other.name}: one row per PVR, suite version and weights ({pvr}, {suite} v{version}, "
        f"weights {str(weights)[:12]}); to replace that row, remove {other.name} in the same change"
    )


def load_submissions(root: Path | None = None) -> list[tuple[Path, dict]]:
    """Every submission under ``root/submissions``, validated; raises if any is invalid."""
    root = root or ROOT
    out: list[tuple[Path, dict]] = []
    seen: dict[tuple, Path] = {}
    for path in sorted((root / "submissions").glob("*.json")):
        problems = validate(path)
        if problems:
            raise SubmissionError(path, problems)
        data = json.loads(path.read_text())
        key = row_key(data)
        if key in seen:
            raise SubmissionError(path, [duplicate_problem(key, seen[key])])
        seen[key] = path
        out.append((path, data))
    return out
