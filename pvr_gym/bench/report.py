"""Tables and plots from a results folder (``pvr-gym report``): printed, and written as PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _fmt(ci) -> str:
    est, lo, hi = ci
    return f"{100 * est:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def tables(summary: dict[str, Any]) -> str:
    """Markdown tables: aggregates per method x condition, per-task success, drops, paired differences."""
    conditions = sorted({c for m in summary["aggregates"].values() for c in m}, key=lambda c: (c != "clean", c))
    lines = [
        f"suite {summary['suite']['name']} v{summary['suite']['version']} ({summary['suite']['hash'][:12]}), "
        f"PVR {summary['pvr']['name']}, {len(summary['tasks'])} task(s) x {len(summary['seeds'])} seed(s) x "
        f"{summary['episodes_per_run']} episodes; 95% stratified bootstrap CIs",
        *(
            [
                f"encoder inference: {summary['inference_ms_per_step']:.1f} ms per step (batch 1, {summary['machine']['device']})"
            ]
            if "inference_ms_per_step" in summary
            else []
        ),
        "",
        "| method | condition | mean success | IQM |",
        "|---|---|---:|---:|",
    ]
    for m, per_c in summary["aggregates"].items():
        for c in conditions:
            if c in per_c:
                lines.append(f"| {m} | {c} | {_fmt(per_c[c]['mean'])} | {_fmt(per_c[c]['iqm'])} |")
    lines += [
        "",
        "| method | condition | " + " | ".join(summary["tasks"]) + " |",
        "|---|---|" + "---:|" * len(summary["tasks"]),
    ]
    for m, per_c in summary["aggregates"].items():
        for c in conditions:
            if c in per_c:
                cells = " | ".join(f"{100 * per_c[c]['per_task'][t]:.0f}%" for t in summary["tasks"])
                lines.append(f"| {m} | {c} | {cells} |")
    if any(summary["drops"].values()):
        lines += ["", "| method | clean minus | drop |", "|---|---|---:|"]
        for m, drops in summary["drops"].items():
            for c, ci in drops.items():
                lines.append(f"| {m} | {c} | {_fmt(ci)} |")
    factors = summary.get("factors") or {}
    if factors:
        lines += [
            "",
            "| factor (severities pooled) | method | mean success | retained (perturbed / clean) |",
            "|---|---|---:|---:|",
        ]
        for factor, f in factors.items():
            for m, v in f["methods"].items():
                kept = "-" if v["retained"] is None else _fmt(v["retained"])
                lines.append(f"| {factor} ({', '.join(f['conditions'])}) | {m} | {_fmt(v['mean'])} | {kept} |")
        lines += ["", "| factor | A | B | A - B | P(A > B) |", "|---|---|---|---:|---:|"]
        for factor, f in factors.items():
            for d in f["differences"]:
                lines.append(
                    f"| {factor} | {d['a']} | {d['b']} | {_fmt(d['mean_diff'])} | {_fmt(d['prob_improvement'])} |"
                )
    lines += ["", "| A | B | condition | A - B | P(A > B) |", "|---|---|---|---:|---:|"]
    for d in summary["differences"]:
        lines.append(
            f"| {d['a']} | {d['b']} | {d['condition']} | {_fmt(d['mean_diff'])} | {_fmt(d['prob_improvement'])} |"
        )
    return "\n".join(lines)


def plots(summary: dict[str, Any], out: str | Path) -> list[Path]:
    """``success_bars.png`` (mean success with CIs per method and condition) and ``per_task.png`` (heat map)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out)
    methods = list(summary["aggregates"])
    conditions = sorted({c for m in summary["aggregates"].values() for c in m}, key=lambda c: (c != "clean", c))
    width = 0.8 / len(conditions)
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(methods)), 3.6))
    for j, c in enumerate(conditions):
        est = np.array([summary["aggregates"][m][c]["mean"] for m in methods]) * 100
        x = np.arange(len(methods)) + (j - (len(conditions) - 1) / 2) * width
        ax.bar(x, est[:, 0], width, yerr=[est[:, 0] - est[:, 1], est[:, 2] - est[:, 0]], capsize=3, label=c)
    ax.set_xticks(np.arange(len(methods)), methods)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{summary['pvr']['name']} - {summary['suite']['name']} suite (95% CIs)")
    ax.legend(title="condition")
    fig.tight_layout()
    bars = out / "success_bars.png"
    fig.savefig(bars, dpi=120)
    plt.close(fig)

    rows = [(m, c) for m in methods for c in conditions]
    grid = np.array([[summary["aggregates"][m][c]["per_task"][t] * 100 for t in summary["tasks"]] for m, c in rows])
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(summary["tasks"]), 0.9 + 0.45 * len(rows)))
    im = ax.imshow(grid, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(summary["tasks"])), summary["tasks"], rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), [f"{m} / {c}" for m, c in rows])
    for i in range(grid.shape[0]):
        for k in range(grid.shape[1]):
            ax.text(k, i, f"{grid[i, k]:.0f}", ha="center", va="center", color="w" if grid[i, k] < 60 else "k")
    fig.colorbar(im, ax=ax, label="success (%)")
    fig.tight_layout()
    heat = out / "per_task.png"
    fig.savefig(heat, dpi=120)
    plt.close(fig)
    return [bars, heat]


def report(folder: str | Path) -> tuple[str, list[Path]]:
    """Recompute the summary from the folder's records, then print-ready tables and the plots."""
    summary = _summary(folder)
    return tables(summary), plots(summary, folder)


def report_folders(folders: list[str | Path]) -> tuple[str, list[Path]]:
    """:func:`report` of each folder, each summary computed once, its policies' loss curves
    (``loss_curves.png``), and with several folders the paired PVR differences between them
    (:func:`compare_summaries`)."""
    summaries = [_summary(f) for f in folders]
    texts, paths = [], []
    from .loss_curves import plot_loss_curves

    for folder, summary in zip(folders, summaries, strict=True):
        texts.append(tables(summary))
        paths += plots(summary, folder)
        curves = plot_loss_curves(folder)  # None for policies trained before curves were written
        if curves is not None:
            paths.append(curves)
    if len(folders) > 1:
        texts.append(compare_summaries(summaries, folders))
    return "\n\n".join(texts), paths


def _summary(folder: str | Path) -> dict[str, Any]:
    from .runner import finalize

    folder = Path(folder)
    if not (folder / "meta.json").exists():
        raise FileNotFoundError(f"{folder} is not a results folder (no meta.json); run `pvr-gym bench --out {folder}`")
    return finalize(folder)


def compare_folders(folders: list[str | Path]) -> str:
    """Paired PVR differences between results folders of one suite version (``pvr-gym report A B ...``):
    each PVR minus the random floor and minus the default, on the shared episodes. Folders of another
    suite version than the others are named and not compared.

    Examples:
        >>> print(compare_folders(["results/quick-efficientnet-lite2", "results/quick-random-efficientnet-lite2"]))
    """
    return compare_summaries([_summary(f) for f in folders], folders)


def compare_summaries(summaries: list[dict[str, Any]], folders: list[str | Path]) -> str:
    """:func:`compare_folders` on summaries already computed from ``folders``."""
    from .compare_pvrs import format_pairs, pairs_by_suite

    pvrs = [s["pvr"]["name"] for s in summaries]
    if len(set(pvrs)) != len(pvrs):
        raise ValueError(f"one results folder per PVR, got PVRs {pvrs} for {[str(f) for f in folders]}")
    pairs = pairs_by_suite(summaries)
    versions: dict[str, list[str]] = {}
    for s in summaries:
        versions.setdefault(f"{s['suite']['name']} v{s['suite']['version']} ({s['suite']['hash'][:12]})", []).append(
            s["pvr"]["name"]
        )
    lines = ["## Paired PVR differences", ""]
    if len(versions) > 1:
        lines += [
            "Suite versions are never compared with each other: "
            + "; ".join(f"{v}: {', '.join(p)}" for v, p in versions.items())
            + ".",
            "",
        ]
    if pairs:
        lines += format_pairs(pairs)
        unresolved = [d for d in pairs if not d["resolved"]]
        lines += ["", f"{len(pairs) - len(unresolved)} of {len(pairs)} differences resolved (95% interval excludes 0)."]
    else:
        lines.append(
            "Nothing to compare: no suite version has two PVRs, or none of them is a reference "
            "(the random floor `random-*` or the default)."
        )
    return "\n".join(lines)
