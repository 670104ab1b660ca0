"""The paper, side by side: each claim of Tsagkas et al. beside what pvr-gym measured, with a verdict.

``docs/paper.md`` is generated from the committed submissions (the board's own rows, so its intervals are
the board's), the paper's reported rows (``leaderboard/paper_reported.json``, Tables 3 and 4; Tables 1 and 2
below) and the entanglement cells (``docs/entanglement-vs-success.json``):
``pvr-gym leaderboard paper`` writes it, ``--check`` fails when it is out of date.

Rows are paired by kind, not averaged over the paper's 14 PVRs: each measured PVR is set beside the paper's
rows of the same training (supervised or self-supervised) and of the same architecture (CNN or ViT). The
offline zoo is ImageNet-supervised CNNs; the paper has no supervised CNN, so both groups are shown.

A verdict compares a measured interval with the paper's effect of a matching group:

* **replicates**: the interval excludes 0 on the paper's side;
* **contradicts**: the interval excludes the paper's effect (smaller, larger or of the other sign);
* **not resolved**: neither; with the power the measurement had to find the paper's effect,
  ``Phi(|effect| / SE - 1.96)`` with the SE read off the interval.

Example:
    >>> verdict((0.051, -0.022, 0.122), 0.088)
    Verdict(word='not resolved', power=0.668..., detail='')
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from statistics import NormalDist
from typing import Any

from pvr_gym.bench.markdown import with_block
from pvr_gym.board.files import ROOT
from pvr_gym.board.render import _points as _pts

DOCS = ROOT.parent / "docs"
PAGE = DOCS / "paper.md"
CELLS = DOCS / "entanglement-vs-success.json"

# The paper's 14 PVRs (``paper_reported.json`` names): (training, architecture).
PAPER_KINDS = {
    "DINOv2": ("self-supervised", "ViT"),
    "DINOv1": ("self-supervised", "ViT"),
    "MAE": ("self-supervised", "ViT"),
    "CLIP": ("supervised", "ViT"),  # image-text supervision
    "ViT": ("supervised", "ViT"),
    "iBot": ("self-supervised", "ViT"),
    "VC1": ("self-supervised", "ViT"),
    "MoCov2": ("self-supervised", "CNN"),
    "SWAV": ("self-supervised", "CNN"),
    "VIP": ("self-supervised", "CNN"),
    "DenseCL": ("self-supervised", "CNN"),
    "R3M": ("self-supervised", "CNN"),
    "VFS": ("self-supervised", "CNN"),
    "VICRegL": ("self-supervised", "CNN"),
}

# Table 2 (multitask causal transformer, success per task) and Table 1 (video PVRs), as printed.
TABLE2_TASKS = ("PegInsertSide", "BinPicking", "Disassemble", "CoffeePull")
TABLE2 = {"ct": (42, 80, 54, 96), "ct+te": (62, 90, 93, 100)}
TABLE2_MEANS = {"ct": 68.0, "ct+te": 86.3}  # as printed (the four tasks' mean of CT + TE is 86.25)

PROTOCOL_DIFFERENCES = (
    "MetaWorld v3 (the paper: v2); the v3 scripted experts, tasks and success flags",
    "25 demos per task, as the paper; pvr-gym's suites use 1-3 training seeds (the paper: 5)",
    "2-75 test starts per (task, seed, condition), sized per suite by a power analysis (the paper: not stated)",
    "render profile `fast` on CPU for the sized suites (EGL/OSMesa, 224 px, corner4 camera)",
    "perturbations re-made in MuJoCo (texture sets and light changes at calibrated severities), not the paper's assets",
    "the offline zoo: four ImageNet-supervised CNNs (EfficientNet-Lite0/1/2, MobileNetV2) and random-weight floors",
)


@dataclasses.dataclass(frozen=True)
class Verdict:
    word: str  # replicates | contradicts | not resolved
    power: float | None  # the power to find the paper's effect (not resolved only)
    detail: str = ""

    def __str__(self) -> str:
        if self.word == "not resolved":
            return f"not resolved (power {self.power:.0%} at the paper's effect)"
        return self.word + (f" ({self.detail})" if self.detail else "")


def verdict(interval: tuple[float, float, float], effect: float) -> Verdict:
    """The verdict of a measured ``(estimate, low, high)`` interval against the paper's ``effect`` (same
    units).

    >>> str(verdict((0.2, 0.1, 0.3), 0.05))
    'replicates (larger than the paper's +5.0)'
    >>> str(verdict((0.01, -0.01, 0.03), 0.08))
    'contradicts (smaller than the paper's +8.0)'
    """
    _, lo, hi = interval
    paper = f"the paper's {100 * effect:+.1f}"
    if (effect > 0 and lo > 0) or (effect < 0 and hi < 0):
        if lo > effect or hi < effect:
            bigger = (lo > effect) == (effect > 0)
            return Verdict("replicates", None, f"{'larger' if bigger else 'smaller'} than {paper}")
        return Verdict("replicates", None)
    if lo > effect or hi < effect:
        if (effect > 0 and hi < 0) or (effect < 0 and lo > 0):
            return Verdict("contradicts", None, f"the other sign from {paper}")
        side = "smaller" if abs(hi if effect > 0 else lo) < abs(effect) else "larger"
        return Verdict("contradicts", None, f"{side} than {paper}")
    se = (hi - lo) / (2 * 1.96)
    power = 1.0 if se == 0 else NormalDist().cdf(abs(effect) / se - 1.96)
    return Verdict("not resolved", power)


def our_kind(pvr: str) -> tuple[str, str]:
    """(training, architecture) of a pvr-gym PVR, from its spec (offline zoo: ImageNet-supervised)."""
    from pvr_gym import encoders

    spec = encoders.get_spec(pvr)
    arch = {"cnn": "CNN", "vit": "ViT"}.get(spec.family, spec.family)
    training = spec.extra.get("training", "random weights" if spec.random_weights else "supervised")
    return training, arch


def _groups(paper_rows: list[dict[str, Any]], kind: tuple[str, str]) -> list[tuple[str, list[dict[str, Any]]]]:
    training, arch = kind
    out = []
    same_training = [r for r in paper_rows if PAPER_KINDS.get(r["pvr"], ("", ""))[0] == training]
    same_arch = [r for r in paper_rows if PAPER_KINDS.get(r["pvr"], ("", ""))[1] == arch]
    if same_training:
        out.append((f"{training} ({len(same_training)})", same_training))
    if same_arch:
        out.append((f"{arch} ({len(same_arch)})", same_arch))
    return out


@dataclasses.dataclass(frozen=True)
class Claim:
    name: str  # one line: what the paper says
    lines: list[str]  # the page's table for it
    summary: str  # the page's verdict line
    short: str  # the README's line: the verdict word per measured row


def _gain_claim(rows, paper_rows, key, effect_of, name, what, condition, across_key: str | None = None) -> Claim:
    """A table of every board row with ``key`` (te_gain / afa_gain) beside the paper's matching groups.

    With ``across_key`` (``te_gain_across_tasks``), a row that has that read is judged on it (tasks as the
    sample, the paper's claim being about tasks in general), and the PVRs of one suite version that all have
    it are pooled too (:func:`pooled_across_tasks`)."""
    head = f"| PVR | suite | {what} ({condition}, points) |"
    rule = "|---|---|---:|"
    if across_key:
        head, rule = head + f" {what} across tasks (points) |", rule + "---:|"
    table = [head + " kind | paper rows of that kind: mean " + what + " | verdict |", rule + "---|---:|---|"]
    verdicts: dict[tuple[str, str], tuple[str, list[tuple[Verdict, str]]]] = {}
    judged = [r for r in rows if r.get(key) is not None and not r.get("companion_of")]
    if across_key:
        judged += pooled_across_tasks(rows, across_key)
    for r in judged:
        kind = r.get("kind") or our_kind(r["pvr"])
        if kind[0] == "random weights":
            continue  # a floor, not a PVR the paper's claims are about
        across = r.get(across_key)["mean_diff"] if across_key and r.get(across_key) else None
        judged_on = across or r[key]
        for label, group in _groups(paper_rows, kind):
            effect = sum(effect_of(p) for p in group) / len(group) / 100
            v = verdict(judged_on, effect)
            cells = f"{_pts(r[key]) if r[key] else '-'} |" + (
                f" {_pts(across) if across else '-'} |" if across_key else ""
            )
            table.append(
                f"| {r['pvr']} | {r['suite']} | {cells} {kind[0]} {kind[1]} | {label}: {100 * effect:+.1f} | {v} |"
            )
            power = f" (power {v.power:.0%})" if v.power is not None else ""
            versus = f"{v.word}{power} vs {label.split(' ')[0]} {100 * effect:+.1f}"
            read = f"{_pts(judged_on)}" + (" across tasks" if across else "")
            verdicts.setdefault((r["pvr"], r["suite"]), (read, []))[1].append((v, versus))
    if not verdicts:
        summary = short = f"{name}: not measured yet"
    else:
        parts = [f"{pvr} ({suite}) {ci}: {', '.join(x for _, x in vs)}" for (pvr, suite), (ci, vs) in verdicts.items()]
        summary = f"{name}: " + "; ".join(parts)
        words = {k: " / ".join(dict.fromkeys(v.word for v, _ in vs)) for k, (_, vs) in verdicts.items()}
        short = f"{name}: " + "; ".join(f"{w} on {pvr} ({suite})" for (pvr, suite), w in words.items())
    if across_key:
        table += _pairwise_gain_lines(judged, across_key, what)
    return Claim(name, table, summary, short)


def _pairwise_gain_lines(judged: list[dict[str, Any]], across_key: str, what: str) -> list[str]:
    """For each pooled group: does one PVR's gain differ from another's? Per pair, Student's t over the
    per-task differences of their gains (the same tasks and starts), so a verdict that differs between two
    PVRs is read against the difference it rests on."""
    import itertools

    import numpy as np

    from pvr_gym.bench.task_power import t_interval

    lines: list[str] = []
    for pooled in (r for r in judged if r.get("members")):
        members = [r for r in judged if r["suite"] == pooled["suite"] and r["pvr"] in pooled["members"]]
        tasks = sorted(pooled[across_key]["per_task"])
        if not lines:
            lines += [
                "",
                f"Do the PVRs' {what}s differ? A minus B of their {what}s, Student's t over the per-task differences:",
                "",
                f"| suite | A | B | A - B of the {what} across tasks (points) | resolved |",
                "|---|---|---|---:|---|",
            ]
        for a, b in itertools.combinations(sorted(members, key=lambda r: r["pvr"]), 2):
            d = np.array([a[across_key]["per_task"][t] - b[across_key]["per_task"][t] for t in tasks])
            lo, hi = t_interval(d)
            iv = (float(d.mean()), float(lo), float(hi))
            lines.append(
                f"| {pooled['suite']} | {a['pvr']} | {b['pvr']} | {_pts(iv)} | {'yes' if lo > 0 or hi < 0 else 'no'} |"
            )
    return lines


def pooled_across_tasks(rows: list[dict[str, Any]], across_key: str) -> list[dict[str, Any]]:
    """One pseudo-row per suite version where at least two PVRs of one kind (not floors) have ``across_key``
    on the same tasks: each task's gain averaged over those PVRs, then Student's t over the tasks (the
    PVRs' gains share the tasks, so the tasks are the unit that is resampled).

    Its ``pvr`` names the PVRs pooled; ``kind`` is theirs; its on-these-tasks read (``te_gain``) is None."""
    import numpy as np

    from pvr_gym.bench.task_power import t_interval

    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        x = r.get(across_key)
        if not x or r.get("companion_of") or our_kind(r["pvr"])[0] == "random weights":
            continue
        groups.setdefault((r["suite"], our_kind(r["pvr"]), tuple(sorted(x["per_task"]))), []).append(r)
    out = []
    for (suite, kind, tasks), members in sorted(groups.items()):
        if len(members) < 2:
            continue
        per_task = np.array([[m[across_key]["per_task"][t] for t in tasks] for m in members]).mean(axis=0)
        lo, hi = t_interval(per_task)
        out.append(
            {
                "pvr": f"pooled ({len(members)} PVRs: {', '.join(sorted(m['pvr'] for m in members))})",
                "suite": suite,
                "kind": kind,
                "members": sorted(m["pvr"] for m in members),
                "te_gain": None,
                across_key: {
                    "tasks": len(tasks),
                    "mean_diff": (float(per_task.mean()), float(lo), float(hi)),
                    "per_task": dict(zip(tasks, map(float, per_task), strict=True)),
                    "wins": {"a": int((per_task > 0).sum()), "b": int((per_task < 0).sum())},
                },
            }
        )
    return out


def _paper_gain_table(paper_rows, effect_of, what) -> list[str]:
    lines = [f"| paper PVR | training | architecture | {what} (points) |", "|---|---|---|---:|"]
    for p in paper_rows:
        t, a = PAPER_KINDS.get(p["pvr"], ("?", "?"))
        lines.append(f"| {p['pvr']} | {t} | {a} | {effect_of(p):+.1f} |")
    return lines


def _ct_section(submissions) -> tuple[list[str], str]:
    docs = [d for _, d in submissions if d["suite"]["name"] == "ct"]
    head = [
        "| | " + " | ".join(TABLE2_TASKS) + " | mean |",
        "|---|" + "---:|" * (len(TABLE2_TASKS) + 1),
    ]
    for method, values in TABLE2.items():
        head.append(f"| paper {method} | " + " | ".join(f"{v}%" for v in values) + f" | {TABLE2_MEANS[method]:.1f}% |")
    if not docs:
        return head + ["", "pvr-gym: no `ct` submission yet (the suite has not run at full size)."], (
            "Table 2, CT + TE beats CT (+18.3): not measured yet"
        )
    from pvr_gym.bench.stats import ScoreTable

    latest = max(docs, key=lambda d: d.get("created", ""))
    table = ScoreTable.from_records([r for r in latest["records"] if r["condition"] == "clean"])
    for method in ("ct", "ct+te"):
        cells = []
        for task in TABLE2_TASKS:
            sub = ScoreTable.from_records(
                [
                    r
                    for r in latest["records"]
                    if r["task"] == task and r["method"] == method and r["condition"] == "clean"
                ]
            )
            cells.append(f"{100 * sub.aggregate(method, 'clean')['mean'][0]:.1f}%")
        mean = table.aggregate(method, "clean")["mean"][0]
        head.append(f"| pvr-gym {method} ({latest['pvr']['name']}) | " + " | ".join(cells) + f" | {100 * mean:.1f}% |")
    gain = table.difference(("ct+te", "clean"), ("ct", "clean"))["mean_diff"]
    v = verdict(gain, (TABLE2_MEANS["ct+te"] - TABLE2_MEANS["ct"]) / 100)
    head += ["", f"CT + TE minus CT, paired: {_pts(gain)} points; against the paper's +18.3: {v}."]
    return head, f"Table 2, CT + TE beats CT (+18.3): {v.word}, {_pts(gain)} ({latest['pvr']['name']})"


def _rho_views(s: dict[str, Any]) -> list[tuple[str, str, str, float, list[float]]]:
    """(view, label, what it rests on, rho, interval) of a ``correlations`` summary: over all cells and
    within task, the views that have a rho and an interval."""
    views = (
        ("all", "all cells", f"{s['cells']} cells, {s['tasks']} tasks"),
        ("within_task", "within task", f"{s['within_task']['tasks']} tasks"),
    )
    return [
        (view, label, n, s[view]["rho"], s[view]["interval"])
        for view, label, n in views
        if s[view]["rho"] is not None and s[view]["interval"] is not None
    ]


def _trap_section() -> tuple[list[str], str]:
    if not CELLS.exists():
        return ["Not measured yet."], "The Temporal Trap (entanglement predicts failure): not measured yet"
    data = json.loads(CELLS.read_text())
    lines = [
        "Spearman's rho of the probe's NN phase error (higher = more entangled) against success, over (PVR, task)",
        "cells; the claim predicts a negative rho. Intervals resample tasks. The survey's cells pair the default PVR",
        "with its random-weight floor, so its within-task view is about pretrained against random weights; the",
        "claim among pretrained PVRs rests on the rows marked *pretrained PVRs* (a suite's PVRs, the floors left out).",
        "",
        "| cells | view | rho [95% CI] | rests on | verdict |",
        "|---|---|---:|---|---|",
    ]
    summary = []
    for source, entry in data["sources"].items():
        for key, who in (("nn_phase_error", "every PVR"), ("nn_phase_error_pretrained", "pretrained PVRs")):
            if key not in entry:
                continue
            s = entry[key]
            for view, label, n, rho, iv in _rho_views(s):
                if s["tasks"] < 5:
                    word = "not resolved (under 5 tasks)"
                elif iv[1] < 0:
                    word = "replicates"
                elif iv[0] > 0:
                    word = "contradicts"
                else:
                    word = "not resolved"
                lines.append(f"| {source}, {who} | {label} | {rho:+.2f} [{iv[0]:+.2f}, {iv[1]:+.2f}] | {n} | {word} |")
                if view == "within_task":
                    summary.append(f"{source}, {who}, within task {rho:+.2f} [{iv[0]:+.2f}, {iv[1]:+.2f}]: {word}")
    lines += _te_gain_vs_entanglement(data.get("te_gain_sources", {}))
    return lines, "The Temporal Trap (entanglement predicts failure): " + "; ".join(summary)


def _te_gain_vs_entanglement(sources: dict[str, Any]) -> list[str]:
    """The paper's reason for TE read off the cells: TE should help most where the features are most
    entangled, a positive rho of the probe's NN phase error against each cell's TE gain."""
    if not sources:
        return []
    lines = [
        "",
        "Does TE help most where the features are most entangled (the paper's reason for TE)? Spearman's rho of",
        "the NN phase error against each cell's TE gain (`global+te` minus `global`, clean, the same starts); the",
        "reason predicts a positive rho. Intervals resample tasks.",
        "",
        "| cells | view | rho [95% CI] | rests on | verdict |",
        "|---|---|---:|---|---|",
    ]
    for source, entry in sources.items():
        for _, label, n, rho, iv in _rho_views(entry["nn_phase_error"]):
            word = "supports" if iv[0] > 0 else "against" if iv[1] < 0 else "not resolved"
            lines.append(f"| {source}, TE gain | {label} | {rho:+.2f} [{iv[0]:+.2f}, {iv[1]:+.2f}] | {n} | {word} |")
    return lines


def render(
    rows: list[dict[str, Any]], paper: dict[str, Any], submissions: list[tuple[Path, dict]]
) -> tuple[str, list[str]]:
    """The page's Markdown and the README's lines, one per claim (``readme_lines``)."""
    paper_rows = paper["rows"]

    def te_gain(p):
        return p["clean_te"] - p["clean_plain"]

    def afa_gain(p):
        return p["perturbed_te_afa"] - p["perturbed_te"]

    te_claim = _gain_claim(
        rows, paper_rows, "te_gain", te_gain, "Table 3, TE helps every PVR", "TE gain", "clean", "te_gain_across_tasks"
    )
    afa_claim = _gain_claim(
        rows, paper_rows, "afa_gain", afa_gain, "Table 4, AFA makes policies robust", "AFA gain", "perturbed"
    )
    ct_lines, ct_summary = _ct_section(submissions)
    trap_lines, trap_summary = _trap_section()
    others = [
        "Table 3, TE beats FLARE: not measured yet (no submission has `global+flare`)",
        ct_summary,
        "Table 1, TE helps video PVRs too: not measured yet (the `video` suite is GPU-sized)",
        trap_summary,
    ]
    summary = [te_claim.summary, others[0], afa_claim.summary, *others[1:]]
    short = [te_claim.short, others[0], afa_claim.short, *others[1:]]
    lines = [
        "# The paper, side by side",
        "",
        "<!-- generated by `pvr-gym leaderboard paper` from the committed submissions; do not edit -->",
        "",
        "Each claim of Tsagkas et al. beside pvr-gym's measured rows. A measured PVR is paired with the paper's",
        "rows of the same training and of the same architecture, not with the 14-PVR mean. Verdicts: "
        "**replicates** (the interval excludes 0 on the paper's side), **contradicts** (it excludes the paper's "
        "effect), **not resolved** (neither; with the power the measurement had to find the paper's effect).",
        "Regenerate with `pvr-gym leaderboard paper`; `pvr-gym leaderboard paper --check` fails when the page is "
        "out of date with the submissions.",
        "",
        "## Verdicts, one line per claim",
        "",
        *[f"- {s}" for s in summary],
        "",
        "## Protocol differences",
        "",
        *[f"- {d}" for d in PROTOCOL_DIFFERENCES],
        "",
        "## Table 3: temporal encoding (TE gain = clean TE minus clean plain)",
        "",
        *_paper_gain_table(paper_rows, te_gain, "TE gain"),
        "",
        *te_claim.lines,
        "",
        "## Table 4: AFA under perturbation (AFA gain = perturbed TE + AFA minus perturbed TE)",
        "",
        *_paper_gain_table(paper_rows, afa_gain, "AFA gain"),
        "",
        *afa_claim.lines,
        "",
        "## Table 2: the causal transformer, multitask over four tasks",
        "",
        *ct_lines,
        "",
        "## Table 1: video PVRs",
        "",
        "The `video` suite (TimeSformer, VideoMAE, ViViT against ViT-B/16, with and without TE) is sized for a GPU",
        "and has not run: no video PVR weights are available offline.",
        "",
        "## The Temporal Trap (arXiv 2502.03270): entanglement against success",
        "",
        *trap_lines,
        "",
        "Cells and method: [Analysis](analysis.md); regenerate the cells with `scripts/entanglement_vs_success.py`.",
    ]
    return "\n".join(lines) + "\n", short


def page_and_readme_lines(root: Path | None = None) -> tuple[str, list[str]]:
    """``docs/paper.md``'s text and the README's results lines about the paper (one per claim), from the
    committed submissions at ``root``."""
    from pvr_gym.board.files import data_file
    from pvr_gym.board.render import load_paper_reported
    from pvr_gym.board.rows import board_rows
    from pvr_gym.board.validate import load_submissions

    submissions = load_submissions(root or ROOT)
    return render(board_rows(submissions), load_paper_reported(data_file("paper_reported.json")), submissions)


README = ROOT.parent / "README.md"
README_START = "<!-- paper-claims: written by `pvr-gym leaderboard paper` -->\n"
README_END = "\n<!-- /paper-claims -->"


def readme_with(readme: str, lines: list[str]) -> str:
    """``readme`` with its paper-claims block (between the two markers) holding ``lines``."""
    if README_START not in readme or README_END not in readme:
        raise ValueError(
            "README.md has no paper-claims block (the markers <!-- paper-claims: ... --> and <!-- /paper-claims -->)"
        )
    return with_block(readme, README_START, README_END, "\n".join(f"- {line}" for line in lines))


def build_paper(
    root: Path | None = None, check: bool = False, out: Path | None = None, readme: Path | None = None
) -> list[Path]:
    """Write ``docs/paper.md`` and the README's paper-claims block from the board at ``root``; with
    ``check`` only verify that both are current."""
    from pvr_gym.board.validate import SubmissionError

    out, readme = out or PAGE, readme or README
    text, lines = page_and_readme_lines(root)
    outputs = {out: text, readme: readme_with(readme.read_text(), lines)}
    if check:
        stale = [
            f"{p} is out of date; run `pvr-gym leaderboard paper`"
            for p, t in outputs.items()
            if not p.exists() or p.read_text() != t
        ]
        if stale:
            raise SubmissionError(out, stale)
        return list(outputs)
    from pvr_gym.atomic import atomic_write_text

    for path, t in outputs.items():
        atomic_write_text(path, t)
    return list(outputs)
