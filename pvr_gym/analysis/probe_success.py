"""The probe next to success: does a PVR's temporal entanglement on expert demos predict how well a
policy on it does, and how much TE helps? (``pvr-gym probe ... --success SUBMISSION ...``)

Each PVR's probe scores (:mod:`pvr_gym.analysis.probe`) are joined with its success on the probed task from a
submission or results summary: ``global`` clean, ``global+te`` clean and the TE gain (their paired
difference, the hierarchical bootstrap over the shared episodes). All documents must be of one suite
version, so that every PVR's success is on the same episodes. Rank correlations over a handful of
PVRs are descriptive only; :func:`format_table` says how many PVRs they rest on.

Examples:
    >>> rows = join(probe_result, [json.load(open(p)) for p in submissions])
    >>> print(format_table(rows, probe_result["task"]))
    >>> plot(rows, "probe/probe_vs_success.png", probe_result["task"])
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

PROBE_AXES = (
    ("nn_phase_error", "NN phase error (entanglement)"),
    ("phase_r2", "phase R^2"),
    ("knn_action_mse", "k-NN action MSE"),
)


def join(probe_result: dict[str, Any], documents: list[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """One row per probed PVR that has a document: its probe scores, ``success`` (global clean),
    ``success_te`` (global+te clean) and ``te_gain`` (paired difference), each ``(est, low, high)``."""
    from pvr_gym.bench.stats import ScoreTable

    task = probe_result["task"]
    hashes = {d["suite"]["hash"] for d in documents}
    if len(hashes) > 1:
        versions = sorted({f"{d['pvr']['name']}: {d['suite']['name']} v{d['suite']['version']}" for d in documents})
        raise ValueError(f"success documents must share one suite version, got {'; '.join(versions)}")
    latest: dict[str, dict[str, Any]] = {}
    for d in sorted(documents, key=lambda d: d.get("created", "")):
        latest[d["pvr"]["name"]] = d
    rows = []
    for pvr, scores in probe_result["scores"].items():
        doc = latest.get(pvr)
        if doc is None:
            continue
        records = [r for r in doc["records"] if r["task"] == task and r["condition"] == "clean"]
        methods = {r["method"] for r in records}
        if not {"global", "global+te"} <= methods:
            raise ValueError(
                f"{pvr}'s {doc['suite']['name']} v{doc['suite']['version']} has no clean global and global+te "
                f"episodes on {task} (methods there: {sorted(methods) or 'none'})"
            )
        table = ScoreTable.from_records(records)
        agg = {m: table.aggregate(m, "clean", reps)["mean"] for m in ("global", "global+te")}
        gain = table.difference(("global+te", "clean"), ("global", "clean"), reps)["mean_diff"]
        rows.append(
            {
                "pvr": pvr,
                "suite": f"{doc['suite']['name']} v{doc['suite']['version']}",
                "episodes": len(records) // 2,
                **{k: scores[k] for k in ("nn_phase_error", "phase_r2", "knn_action_mse", "knn_action_mse_te")},
                "success": tuple(agg["global"]),
                "success_te": tuple(agg["global+te"]),
                "te_gain": tuple(gain),
            }
        )
    return rows


def spearman(x: list[float], y: list[float]) -> float | None:
    """Spearman's rank correlation (average ranks for ties); None for fewer than 3 points or no spread."""
    from scipy.stats import spearmanr

    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return None
    return float(spearmanr(x, y).statistic)


def format_table(rows: list[dict[str, Any]], task: str) -> str:
    """Markdown: probe scores beside success and TE gain, then the rank correlations and their n."""
    from pvr_gym.bench.report import _fmt

    lines = [
        f"| PVR | NN phase error | phase R^2 | k-NN action MSE | + TE | {task} global | global+te | TE gain |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['pvr']} | {r['nn_phase_error']:.3f} | {r['phase_r2']:.3f} | {r['knn_action_mse']:.4f} "
            f"| {r['knn_action_mse_te']:.4f} | {_fmt(r['success'])} | {_fmt(r['success_te'])} | {_fmt(r['te_gain'])} |"
        )
    if rows:
        lines += ["", f"Spearman rank correlation over {len(rows)} PVRs ({rows[0]['suite']}; descriptive only):", ""]
        lines += ["| probe score | vs global success | vs TE gain |", "|---|---:|---:|"]
        for key, label in PROBE_AXES:
            xs = [r[key] for r in rows]
            cells = [spearman(xs, [r[y][0] for r in rows]) for y in ("success", "te_gain")]
            lines.append(f"| {label} | " + " | ".join("-" if c is None else f"{c:+.2f}" for c in cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: str | Path, task: str) -> Path:
    """Scatter: each probe score (x) against ``global`` success and the TE gain (y, with intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(PROBE_AXES), figsize=(4.2 * len(PROBE_AXES), 7), squeeze=False)
    for j, (key, label) in enumerate(PROBE_AXES):
        for i, (ykey, ylabel) in enumerate((("success", "global success (%)"), ("te_gain", "TE gain (points)"))):
            ax = axes[i][j]
            xs = np.array([r[key] for r in rows])
            ys = np.array([r[ykey] for r in rows]) * 100
            ax.errorbar(xs, ys[:, 0], yerr=[ys[:, 0] - ys[:, 1], ys[:, 2] - ys[:, 0]], fmt="o", capsize=3)
            for x, y, r in zip(xs, ys[:, 0], rows, strict=True):
                ax.annotate(r["pvr"], (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
            if ykey == "te_gain":
                ax.axhline(0, color="0.6", lw=0.8)
            ax.set_xlabel(label)
            ax.set_ylabel(ylabel)
    suite = rows[0]["suite"] if rows else "-"
    fig.suptitle(f"{task}: probe scores on expert demos vs success ({suite}, 95% CIs)", fontsize=10)
    from pvr_gym.figures import save_figure

    return save_figure(fig, path)
