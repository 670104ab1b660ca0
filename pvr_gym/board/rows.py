"""The board's rows: one per validated submission, with its aggregates, gains, per-factor rows and
verification, recomputed from the per-episode records; and the paired PVR differences.

Example:
    >>> rows = board_rows(load_submissions())
    >>> rows[0]["pvr"], rows[0]["clean"]        # ("efficientnet-lite0", (mean, lo, hi))
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

from pvr_gym.board.files import sha256_of, verifications_file, verifications_of
from pvr_gym.board.validate import SubmissionError


def board_rows(submissions: list[tuple[Path, dict]]) -> list[dict[str, Any]]:
    """One ranked row per submission: clean / perturbed success, drop, TE and AFA gains, with CIs."""
    from pvr_gym.bench.stats import ScoreTable

    rows = []
    companions = _companions(submissions)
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
            **_te_gains(table if "global" in methods else _paired_with_companion(path, data, te, companions), te),
            "afa_gain": table.difference((afa, "perturbed"), (te, "perturbed"))["mean_diff"]
            if afa and perturbed
            else None,
            "methods": {"te": te, "afa": afa},
            "factors": _factor_rows(table, te, afa),
        }
        pairs = data["suite"].get("definition", {}).get("pairs_with")
        if pairs and "global+te" not in methods:
            # A companion's `global` is not the `global+te` the columns name: its row shows the TE gain it
            # pairs for (with the base suite's submission of the same PVR) and its verification.
            base = _base_of(data, submissions)
            paired = _paired_with_companion(base[0], base[1], "global+te", companions) if base else None
            row.update(clean=None, perturbed=None, drop=None, factors=[], companion_of=pairs)
            row.update(_te_gains(paired, "global+te"))
        row["verification"], row["stale"] = _latest_verification(path, data)
        rows.append(row)
    # A refuted submission is shown, last in its suite, and not ranked; a companion row is not ranked either.
    return sorted(rows, key=lambda r: (r["suite"], is_refuted(r), -(r["clean"] or (-1.0,))[0]))


def _base_of(companion: dict, submissions: list[tuple[Path, dict]]) -> tuple[Path, dict] | None:
    """The submission a companion pairs with: the same PVR and weights, of the suite it names."""
    name, version = companion["suite"]["definition"]["pairs_with"]
    for path, data in submissions:
        if (
            data["suite"]["name"] == name
            and data["suite"]["version"] == version
            and data["pvr"] == {k: companion["pvr"][k] for k in data["pvr"]}
        ):
            return path, data
    return None


def _companions(submissions: list[tuple[Path, dict]]) -> dict[tuple, tuple[Path, dict]]:
    """Companion submissions (their suite ``pairs_with`` another) by (PVR, weights, paired suite, version)."""
    out = {}
    for path, data in submissions:
        pairs = data["suite"].get("definition", {}).get("pairs_with")
        if pairs:
            out[(data["pvr"]["name"], data["pvr"]["weights_sha256"], pairs[0], pairs[1])] = (path, data)
    return out


def _paired_with_companion(path: Path, data: dict, te: str, companions: dict):
    """A ScoreTable of this submission's ``te`` clean episodes and its companion's ``global`` clean episodes
    (the same PVR and weights, the same starts); None without a companion."""
    from pvr_gym.bench.stats import ScoreTable

    key = (data["pvr"]["name"], data["pvr"]["weights_sha256"], data["suite"]["name"], data["suite"]["version"])
    if key not in companions:
        return None
    other_path, other = companions[key]
    mine = [r for r in data["records"] if r["method"] == te and r["condition"] == "clean"]
    theirs = [r for r in other["records"] if r["method"] == "global" and r["condition"] == "clean"]
    starts = lambda rs: sorted((r["task"], r["seed"], r["episode_seed"]) for r in rs)  # noqa: E731
    if not theirs or starts(mine) != starts(theirs):
        raise SubmissionError(
            other_path,
            [f"its global clean episodes are not the starts of {path.name}'s {te} clean episodes: they cannot pair"],
        )
    return ScoreTable.from_records(mine + theirs)


# Fewer tasks than this and a t interval over tasks says little (df < 4): the TE gain is read on these tasks only.
MIN_TASKS_ACROSS = 5


def _te_gains(table, te: str) -> dict[str, Any]:
    """``te_gain``: ``te`` minus ``global``, clean scenes, paired on the table's starts (tasks fixed), and
    ``te_gain_across_tasks``: the same read with tasks as the sample (``ScoreTable.across_tasks``: Student's
    t over per-task gains, the per-task gains and the between-task SD), for suites of at least
    ``MIN_TASKS_ACROSS`` tasks. Both None without a ``global`` to pair with."""
    if table is None or ("global", "clean") not in table.data:
        return {"te_gain": None, "te_gain_across_tasks": None}
    across = None
    if len(table.tasks) >= MIN_TASKS_ACROSS:
        x = table.across_tasks((te, "clean"), ("global", "clean"))
        across = {k: x[k] for k in ("tasks", "mean_diff", "per_task", "wins", "between_task_sd")}
    return {
        "te_gain": table.difference((te, "clean"), ("global", "clean"))["mean_diff"],
        "te_gain_across_tasks": across,
    }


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
    digest = sha256_of(path) if history else ""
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


def is_refuted(row: dict[str, Any]) -> bool:
    return bool(row["verification"]) and row["verification"]["verdict"] == "refuted"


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


def pvr_pairs(submissions: list[tuple[Path, dict]], refuted: Collection[str] = frozenset()) -> list[dict[str, Any]]:
    """Paired PVR differences per suite version (same suite hash); submissions whose file name is in
    ``refuted`` are left out."""
    from pvr_gym.bench.compare_pvrs import pairs_by_suite

    return pairs_by_suite([data for path, data in submissions if path.name not in refuted])
