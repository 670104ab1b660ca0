"""The leaderboard: validate submissions (trusting nothing that can be recomputed), store them, build the board.

A submission is the ``summary.json`` that ``pvr-gym bench`` writes. Validation checks, in order: the
file (exists, not huge, valid JSON -- a truncated file gets a clear message); the JSON Schema in
``leaderboard/schema.json`` (errors name the JSON path); the suite (a known suite, same version and
hash); the protocol (every task x method x seed x condition x episode seed exactly once: missing,
unexpected, duplicate and contradictory records are each reported); and the aggregates, recomputed
from the records and compared with the claimed ones.

Examples:
    >>> problems = validate("results/quick-efficientnet-lite2/summary.json")
    >>> problems        # [] when the submission is valid
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import re
from collections import Counter
from collections.abc import Collection
from pathlib import Path
from typing import Any

from pvr_gym.atomic import atomic_copy, atomic_write_text
from pvr_gym.board.files import ROOT, data_file, md_cell, sha256_of, verifications_file, verifications_of

MAX_BYTES = 64 * 1024 * 1024
PVR_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")


class SubmissionError(ValueError):
    """A submission was refused; ``problems`` lists every reason."""

    def __init__(self, path: str | Path, problems: list[str]):
        self.problems = problems
        super().__init__(f"{path}: refused:\n  - " + "\n  - ".join(problems))


def leaderboard_dir() -> Path:
    return ROOT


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
            raise SubmissionError(path, [_duplicate_problem(row_key(data), other)])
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


def _duplicate_problem(key: tuple, other: Path) -> str:
    pvr, suite, version, weights = key
    return (
        f"duplicates {other.name}: one row per PVR, suite version and weights ({pvr}, {suite} v{version}, "
        f"weights {str(weights)[:12]}); to replace that row, remove {other.name} in the same change"
    )


def _rows(submissions: list[tuple[Path, dict]]) -> list[dict[str, Any]]:
    """One ranked row per submission: clean / perturbed success, drop, TE and AFA gains, with CIs."""
    from pvr_gym.bench.stats import ScoreTable

    rows = []
    for path, data in submissions:
        table = ScoreTable.from_records(data["records"])
        perturbed = [c for c in table.conditions if c != "clean"]
        methods = table.methods
        te = "global+te" if "global+te" in methods else methods[0]
        afa = "afa+te" if "afa+te" in methods else None
        table.merge_conditions(perturbed, "perturbed")
        row = {
            "file": path.name,
            "pvr": data["pvr"]["name"],
            "weights": (data["pvr"]["weights_sha256"] or "random")[:12],
            "suite": f"{data['suite']['name']} v{data['suite']['version']}",
            "device": f"{data['machine'].get('device', '?')}, {data['machine'].get('runtime', 'torch')}",
            "episodes": len(data["records"]),
            # One method per column group: clean, perturbed and drop are all the TE method's.
            "clean": table.aggregate(te, "clean")["mean"],
            "perturbed": table.aggregate(te, "perturbed")["mean"] if perturbed else None,
            "drop": table.difference((te, "clean"), (te, "perturbed"))["mean_diff"] if perturbed else None,
            "afa_perturbed": table.aggregate(afa, "perturbed")["mean"] if afa and perturbed else None,
            "te_gain": table.difference((te, "clean"), ("global", "clean"))["mean_diff"]
            if "global" in methods
            else None,
            "afa_gain": table.difference((afa, "perturbed"), (te, "perturbed"))["mean_diff"]
            if afa and perturbed
            else None,
            "methods": {"te": te, "afa": afa},
            "factors": _factor_rows(table, te, afa),
        }
        row["verification"], row["stale"] = _latest_verification(path, data)
        rows.append(row)
    # A refuted submission is shown, last in its suite, and not ranked.
    return sorted(rows, key=lambda r: (r["suite"], _refuted(r), -r["clean"][0]))


def _latest_verification(path: Path, data: dict[str, Any]) -> tuple[dict[str, Any] | None, str]:
    """The latest verification record of the submission at ``path`` if it stands for this content, and
    why not when it does not (stale: the old scheme, or made for other content; the row is then not
    verified). A record that cannot be what ``pvr-gym leaderboard verify`` wrote (schema, seed, draw,
    counts) refuses the build with its reason."""
    from pvr_gym.board.verification_record import binding_problem, record_problems

    try:
        history = verifications_of(path, path.parent.parent)
    except ValueError as exc:
        raise SubmissionError(path, [str(exc)]) from None
    digest = sha256_of(path)
    for i, v in enumerate(history):
        if "scheme" not in v and isinstance(v, dict) and v.get("submission_sha256") != digest:
            continue  # an old-scheme record of an earlier file: history, and its draw is over other records
        problems = record_problems(v, data)
        if problems:
            where = verifications_file(path.stem, path.parent.parent)
            raise SubmissionError(where, [f"record {i}: {p}" for p in problems])
    if not history:
        return None, ""
    stale = binding_problem(history[-1], data)
    return (None, stale) if stale else (history[-1], "")


def _refuted(row: dict[str, Any]) -> bool:
    return bool(row["verification"]) and row["verification"]["verdict"] == "refuted"


def _verified(row: dict[str, Any]) -> str:
    """How the submission was verified: outcome, sample, date, machine kind, the record's nonce."""
    v = row["verification"]
    if not v:
        return "not verified (its record is stale)" if row.get("stale") else "not verified"
    from pvr_gym.bench.machine import describe

    m = v["machine"]
    return (
        f"{v['verdict']}: {len(v['jobs'])} job(s), {v['episodes']} episodes, {v['date'][:10]}, "
        f"{m.get('cpus', '?')}-core {describe(m, short=True)}, nonce {v['nonce'][:8]}"
    )


def _factor_rows(table, te: str, afa: str | None) -> list[dict[str, Any]]:
    """Per perturbation factor (severities pooled): the TE method's success and retained share, and
    AFA's success and gain over it (paired), recomputed from the records."""
    from pvr_gym.bench.stats import factor_summary

    out = []
    for factor, f in factor_summary(table).items():
        if factor == "perturbed" or te not in f["methods"]:
            continue
        gain = next((d for d in f["differences"] if {d["a"], d["b"]} == {te, afa}), None) if afa else None
        if gain is not None and gain["a"] != afa:  # differences are a - b in sorted order: make it afa - te
            est, lo, hi = gain["mean_diff"]
            gain = {"mean_diff": (-est, -hi, -lo)}
        out.append(
            {
                "factor": factor,
                "conditions": f["conditions"],
                "te": f["methods"][te]["mean"],
                "te_retained": f["methods"][te]["retained"],
                "afa": f["methods"][afa]["mean"] if afa in f["methods"] else None,
                "afa_gain": gain["mean_diff"] if gain else None,
            }
        )
    return out


def _pct(ci) -> str:
    return "-" if ci is None else f"{100 * ci[0]:.1f}% [{100 * ci[1]:.1f}, {100 * ci[2]:.1f}]"


_md = md_cell


def _points(ci) -> str:
    return f"{100 * ci[0]:+.1f} [{100 * ci[1]:+.1f}, {100 * ci[2]:+.1f}]"


CONDITION_LABELS = {"all": "pooled (every condition)", "clean": "clean", "perturbed": "perturbed"}


def render_rankings_markdown(rankings: list[dict[str, Any]]) -> list[str]:
    """The board's ranking section: per suite version with three PVRs or more, the PVRs by pooled success
    with group letters, and every pair's difference with its verdict."""
    lines = [
        "## Ranking",
        "",
        "Per suite version, the PVRs ordered by pooled success of the compared method (every condition of the",
        "suite, clean and perturbed, on the same episodes). PVRs that share a letter are **not told apart**: no",
        "interval of a pair among them excludes 0 (95% per pair, hierarchical bootstrap, not corrected for the",
        "number of pairs). A pair is *resolved* only when its interval excludes 0. The letters and the first",
        "interval are **on these tasks** (tasks fixed, seeds and starts resampled): a claim about the suite's",
        "tasks. *Across tasks* treats the tasks as a sample, a claim about tasks like them: Student's t over the",
        "per-task differences (a percentile bootstrap over so few tasks is too narrow: it excluded 0 in 22% of",
        "simulated 3-task suites with no true difference). With 3 tasks (t = 4.30) it is wide by design.",
        "The between-task SD is how much the difference moves from task to task (net of sampling noise).",
        "",
    ]
    if not rankings:
        return [*lines, "No suite version has three PVRs yet.", ""]
    for ranking in rankings:
        conds = ranking["conditions"]
        lines += [
            f"### {_md(ranking['suite'])} ({_md(ranking['method'])})",
            "",
            "| rank | PVR | groups | " + " | ".join(CONDITION_LABELS.get(c, c) for c in conds) + " | episodes |",
            "|---:|---|---|" + "---:|" * len(conds) + "---:|",
        ]
        for i, r in enumerate(ranking["rows"], 1):
            lines.append(
                f"| {i} | {_md(r['pvr'])} | {r['letters']} | "
                + " | ".join(_pct(r[c]) for c in conds)
                + f" | {r['episodes']} |"
            )
        lines += [
            "",
            "| A | B | condition | A - B on these tasks (points) | resolved on these tasks | A - B across tasks "
            "| resolved across tasks | between-task SD | tasks A / B ahead |",
            "|---|---|---|---:|---|---:|---|---:|---:|",
        ]
        for d in ranking["pairs"]:
            x = d.get("across_tasks")
            across = (
                f"{_points(x['mean_diff'])} | {'yes' if x['resolved'] else 'no'} | "
                + (_points(x["between_task_sd"]).replace("+", "") if x["between_task_sd"] else "-")
                + f" | {x['wins']['a']} / {x['wins']['b']}"
                if x
                else "- | - (one task) | - | -"
            )
            lines.append(
                f"| {_md(d['a'])} | {_md(d['b'])} | {CONDITION_LABELS.get(d['condition'], d['condition'])} "
                f"| {_points(d['mean_diff'])} | {'yes' if d['resolved'] else 'no'} | {across} |"
            )
        lines.append("")
    return lines


def _ranked(rows: list[dict]) -> list[tuple[str, dict]]:
    """(rank, row) in board order: ranks restart per suite; a refuted row gets ``-``."""
    out, rank, last_suite = [], 0, None
    for r in rows:
        rank = 0 if r["suite"] != last_suite else rank
        last_suite = r["suite"]
        if _refuted(r):
            out.append(("-", r))
        else:
            rank += 1
            out.append((str(rank), r))
    return out


def render_markdown(
    rows: list[dict], paper: dict, pairs: list[dict] | None = None, rankings: list[dict] | None = None
) -> str:
    lines = [
        "# pvr-gym leaderboard",
        "",
        "Built by `pvr-gym leaderboard build` from the validated files in `submissions/`; every number is",
        "recomputed from the per-episode records (95% stratified bootstrap intervals). Do not edit by hand.",
        "Each column names its method. `global+te`: clean scenes, the suite's perturbed scenes, and the drop",
        "(its own clean minus perturbed); TE gain = `global+te` minus `global` (clean, paired); `afa+te`",
        "perturbed, and AFA gain = `afa+te` minus `global+te` (perturbed, paired). `-`: not in the suite.",
        "",
        "Verified: the latest `pvr-gym leaderboard verify` of the file (a rerun of a random sample of its",
        "episodes, drawn from its content and a fresh nonce), and CI reruns a fresh draw of every verified row",
        "at every landing; a refuted submission is listed last and not ranked.",
        "",
        "| rank | PVR | suite | global+te clean | global+te perturbed | global+te drop | TE gain (clean) "
        "| afa+te perturbed | AFA gain (perturbed) | episodes | weights | device, runtime | verified |",
        "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    if not rows:
        lines.append("| - | no submissions yet | | | | | | | | | | | |")
    for rank, r in _ranked(rows):
        lines.append(
            f"| {rank} | {_md(r['pvr'])} | {_md(r['suite'])} | {_pct(r['clean'])} | {_pct(r['perturbed'])} "
            f"| {_pct(r['drop'])} | {_pct(r['te_gain'])} | {_pct(r['afa_perturbed'])} | {_pct(r['afa_gain'])} "
            f"| {r['episodes']} | `{_md(r['weights'])}` | {_md(r['device'])} | {_md(_verified(r))} |"
        )
    factor_rows = [(r, f) for r in rows for f in r["factors"]]
    if factor_rows:
        lines += [
            "",
            "## Per perturbation factor",
            "",
            "Each factor's severities pooled (the suite's conditions named); retained = perturbed / clean success of",
            "the same method; AFA gain = `afa+te` minus `global+te` on the same episodes.",
            "",
            "| PVR | suite | factor (conditions) | global+te | global+te retained | afa+te | AFA gain |",
            "|---|---|---|---:|---:|---:|---:|",
        ]
        for r, f in factor_rows:
            lines.append(
                f"| {_md(r['pvr'])} | {_md(r['suite'])} | {_md(f['factor'])} ({_md(', '.join(f['conditions']))}) | {_pct(f['te'])} "
                f"| {_pct(f['te_retained'])} | {_pct(f['afa'])} | {_pct(f['afa_gain'])} |"
            )
    lines += ["", *render_rankings_markdown(rankings or [])]
    lines += [
        "## Paired PVR differences",
        "",
        "Each PVR minus its random-weight floor (`random-<pvr>` where the suite has it, else the first",
        "`random-*`) and minus the default (`efficientnet-lite2`), on the same episodes of the same suite",
        "version (`global+te`; perturbed = the suite's perturbed conditions pooled), with the hierarchical",
        "bootstrap; *resolved* = the interval excludes 0. The forest plot (`forest.svg`) draws the same rows.",
        "",
        "![PVR differences, forest plot](forest.svg)",
        "",
    ]
    if pairs:
        from pvr_gym.bench.compare_pvrs import format_pairs

        lines += format_pairs(pairs)
    else:
        lines.append("No suite version has two PVRs with one of them a reference yet.")
    lines += [
        "",
        "## Reported by the paper (not reproduced here)",
        "",
        " ".join(html.escape(paper["note"]).split()),
        "",
        "| PVR | clean, plain | clean, FLARE | clean, TE | perturbed, TE | perturbed, TE + AFA |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for p in paper["rows"]:
        lines.append(f"| {_md(p['pvr'])} | " + " | ".join(f"{p[k]}%" for k in PAPER_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


PAPER_COLUMNS = ("clean_plain", "clean_flare", "clean_te", "perturbed_te", "perturbed_te_afa")


def load_paper_reported(path: Path) -> dict[str, Any]:
    """``paper_reported.json``, checked before any of it is rendered: a note, the five column labels, and
    rows of a PVR name (one line of printable text) with a success rate in [0, 100] per column. Anything
    else is refused, naming the row and field (it is someone's edit, rendered into the board's pages)."""
    import math

    where = path.name
    try:
        paper = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SubmissionError(path, [f"{where}: not readable JSON: {exc}"]) from None
    problems = []
    if not isinstance(paper, dict) or set(paper) != {"note", "columns", "rows"}:
        keys = sorted(paper) if isinstance(paper, dict) else type(paper).__name__
        raise SubmissionError(path, [f"{where}: needs exactly the keys note, columns, rows; got {keys}"])
    if not isinstance(paper["note"], str):
        problems.append(f"{where}: note must be text")
    columns = paper["columns"]
    if (
        not isinstance(columns, dict)
        or tuple(columns) != PAPER_COLUMNS
        or not all(isinstance(v, str) for v in columns.values())
    ):
        problems.append(f"{where}: columns must label exactly {', '.join(PAPER_COLUMNS)}, in that order")
    rows = paper["rows"] if isinstance(paper["rows"], list) else []
    if not isinstance(paper["rows"], list):
        problems.append(f"{where}: rows must be a list")
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or set(row) != {"pvr", *PAPER_COLUMNS}:
            problems.append(f"{where}: row {i} needs exactly the keys pvr, {', '.join(PAPER_COLUMNS)}")
            continue
        name = row["pvr"]
        if not isinstance(name, str) or not name.strip() or not name.isprintable() or len(name) > 80:
            problems.append(
                f"{where}: row {i}: pvr must be one line of printable text (<= 80 characters), got {name!r}"
            )
        for k in PAPER_COLUMNS:
            v = row[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 <= v <= 100:
                problems.append(f"{where}: row {i} ({name!r}): {k} must be a success rate in [0, 100], got {v!r}")
    if problems:
        raise SubmissionError(path, problems)
    return paper


def render_rankings_html(rankings: list[dict[str, Any]]) -> str:
    """The ranking tables of :func:`render_rankings_markdown` as HTML."""
    parts = []
    for ranking in rankings:
        conds = ranking["conditions"]
        head = "".join(f"<th>{html.escape(CONDITION_LABELS.get(c, c))}</th>" for c in conds)
        body = "".join(
            f"<tr><td>{i}</td><td>{html.escape(r['pvr'])}</td><td>{html.escape(r['letters'])}</td>"
            + "".join(f"<td>{html.escape(_pct(r[c]))}</td>" for c in conds)
            + f"<td>{r['episodes']}</td></tr>"
            for i, r in enumerate(ranking["rows"], 1)
        )
        parts.append(
            f"<h3>{html.escape(ranking['suite'])} ({html.escape(ranking['method'])})</h3>"
            f'<table class="ranking"><thead><tr><th>rank</th><th>PVR</th><th>groups</th>{head}<th>episodes</th>'
            f"</tr></thead><tbody>{body}</tbody></table>"
        )
    return "".join(parts) or "<p>No suite version has three PVRs yet.</p>"


def render_html(rows: list[dict], paper: dict, rankings: list[dict] | None = None, forest: str = "") -> str:
    def cell(ci):
        if ci is None:
            return '<td data-v="-1">-</td>'
        return f'<td data-v="{ci[0]:.6f}">{html.escape(_pct(ci))}</td>'

    body = []
    for i, (rank, r) in enumerate(_ranked(rows), 1):
        body.append(
            "<tr>"
            f'<td data-v="{i}">{rank}</td><td>{html.escape(r["pvr"])}</td><td>{html.escape(r["suite"])}</td>'
            + cell(r["clean"])
            + cell(r["perturbed"])
            + cell(r["drop"])
            + cell(r["te_gain"])
            + cell(r["afa_perturbed"])
            + cell(r["afa_gain"])
            + f'<td data-v="{r["episodes"]}">{r["episodes"]}</td><td><code>{html.escape(r["weights"])}</code></td>'
            f"<td>{html.escape(r['device'])}</td><td>{html.escape(_verified(r))}</td></tr>"
        )
    paper_rows = "".join(
        f"<tr><td>{html.escape(p['pvr'])}</td>"
        + "".join(f"<td>{html.escape(str(p[k]))}%</td>" for k in PAPER_COLUMNS)
        + "</tr>"
        for p in paper["rows"]
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>pvr-gym leaderboard</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
th, td {{ border: 1px solid #ccc; padding: 4px 8px; text-align: right; }}
th {{ background: #eee; cursor: pointer; }}
#board td:nth-child(2), #board td:nth-child(3), .ranking td:nth-child(2), #paper td:first-child {{ text-align: left; }}
.note {{ color: #666; max-width: 60em; }}
</style></head><body>
<h1>pvr-gym leaderboard</h1>
<p class="note">Every number is recomputed from the submitted per-episode records (95% stratified bootstrap
intervals). Click a column header to sort.</p>
<table id="board"><thead><tr><th>rank</th><th>PVR</th><th>suite</th><th>global+te clean</th>
<th>global+te perturbed</th><th>global+te drop</th><th>TE gain (clean)</th><th>afa+te perturbed</th>
<th>AFA gain (perturbed)</th><th>episodes</th><th>weights</th><th>device, runtime</th><th>verified</th></tr></thead>
<tbody>{"".join(body) or '<tr><td colspan="13">no submissions yet</td></tr>'}</tbody></table>
<h2>Ranking</h2>
<p class="note">PVRs ordered by pooled success (every condition of the suite); PVRs that share a letter are not
told apart (no pair among them has a 95% interval that excludes 0).</p>
{render_rankings_html(rankings or [])}
<h2>Paired PVR differences</h2>
<p class="note">Each PVR minus its random-weight floor and minus the default PVR; blue: resolved (the interval
excludes 0).</p>
<div id="forest">{forest}</div>
<h2>Reported by the paper (not reproduced here)</h2>
<p class="note">{html.escape(paper["note"])}</p>
<table id="paper"><thead><tr><th>PVR</th>{"".join(f"<th>{html.escape(v)}</th>" for v in paper["columns"].values())}</tr></thead>
<tbody>{paper_rows}</tbody></table>
<script>
document.querySelectorAll("table#board th").forEach((th, col) => {{
  let asc = false;
  th.addEventListener("click", () => {{
    const tbody = th.closest("table").querySelector("tbody");
    const rows = Array.from(tbody.querySelectorAll("tr"));
    asc = !asc;
    rows.sort((a, b) => {{
      const x = a.children[col], y = b.children[col];
      const vx = x.dataset.v !== undefined ? parseFloat(x.dataset.v) : x.textContent;
      const vy = y.dataset.v !== undefined ? parseFloat(y.dataset.v) : y.textContent;
      return (vx > vy ? 1 : vx < vy ? -1 : 0) * (asc ? 1 : -1);
    }});
    rows.forEach(r => tbody.appendChild(r));
  }});
}});
document.body.dataset.rows = document.querySelectorAll("table#board tbody tr").length;
</script>
</body></html>
"""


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
            raise SubmissionError(path, [_duplicate_problem(key, seen[key])])
        seen[key] = path
        out.append((path, data))
    return out


def pvr_pairs(submissions: list[tuple[Path, dict]], refuted: Collection[str] = frozenset()) -> list[dict[str, Any]]:
    """Paired PVR differences per suite version (same suite hash); submissions whose file name is in
    ``refuted`` are left out."""
    from pvr_gym.bench.compare_pvrs import pairs_by_suite

    return pairs_by_suite([data for path, data in submissions if path.name not in refuted])


def build(root: Path | None = None, check: bool = False) -> list[Path]:
    """Write ``README.md`` and ``index.html`` from the submissions; with ``check``, only verify they are current."""
    root = root or ROOT
    paper = load_paper_reported(data_file("paper_reported.json"))
    submissions = load_submissions(root)
    rows = _rows(submissions)
    from pvr_gym.bench.forest import forest_svg
    from pvr_gym.bench.ranking import rankings_by_suite

    refuted = {r["file"] for r in rows if _refuted(r)}
    pairs = pvr_pairs(submissions, refuted=refuted)
    rankings = rankings_by_suite([data for path, data in submissions if path.name not in refuted])
    forest = forest_svg(pairs)
    outputs = {
        root / "README.md": render_markdown(rows, paper, pairs, rankings),
        root / "index.html": render_html(rows, paper, rankings, forest),
        root / "forest.svg": forest,
    }
    if check:
        problems = [
            f"{verifications_file(Path(r['file']).stem, root)}: stale, {r['stale']} (or remove the record: the row "
            "then shows as not verified)"
            for r in rows
            if r["stale"]
        ]
        problems += [
            f"{p} is out of date; run `pvr-gym leaderboard build`"
            for p, text in outputs.items()
            if not p.exists() or p.read_text() != text
        ]
        if problems:
            raise SubmissionError(root, problems)
        return list(outputs)
    for p, text in outputs.items():
        atomic_write_text(p, text)
    return list(outputs)
