"""Temporal entanglement against success over (PVR, task) cells (issue 43; the Temporal Trap's claim).

Two sources of cells, each scored on the task's 25 expert demos with the probe (no rollouts; the demos and
features come from the caches under ``PVR_GYM_HOME``, so a survey's home costs seconds a task):

* ``--survey``: the task survey's rows (the default PVR and its random floor on up to 50 tasks, 20 dev
  starts a cell, ``global+te`` at 25 demos);
* ``--submissions``: suite submissions (every PVR of e.g. ``rank`` v1 on its tasks, ``global+te`` clean
  test starts).

Writes a JSON of every cell and the correlations (``pvr_gym.analysis.entanglement_cells``), and a plot.

    PVR_GYM_HOME=/work/pvr-survey/home .venv/bin/python scripts/entanglement_vs_success.py \
        --survey docs/task-survey-50.json --submissions leaderboard/submissions/*-rank-*.json \
        --out docs/entanglement-vs-success.json --plot docs/entanglement-vs-success.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def probe_task(task: str, pvr: str, cache_probe: dict, image_size: int = 224, render_profile: str = "fast") -> dict:
    """The probe's scores for ``pvr`` on ``task``'s 25 demos (the survey's and the suites' demo settings)."""
    key = f"{task}|{pvr}"
    if key in cache_probe:
        return cache_probe[key]
    from pvr_gym import encoders
    from pvr_gym.analysis.probe import probe_scores
    from pvr_gym.data import collect_demos, extract_features
    from pvr_gym.envs.tasks import get_task

    demos = collect_demos(
        task,
        n=25,
        camera="corner4",
        image_size=image_size,
        render_profile=render_profile,
        horizon=get_task(task).horizon,
    )
    episodes = list(demos.episodes())
    cache = extract_features(demos, encoders.load(pvr), tokens=False)
    feats = [np.asarray(cache.global_[cache.episode_slice(i)], np.float32) for i in range(len(episodes))]
    cache_probe[key] = probe_scores(feats, [ep["actions"] for ep in episodes])
    return cache_probe[key]


def survey_cells(rows: list[dict], pvrs: list[str]) -> list[tuple[str, str, float, int]]:
    """(task, pvr, success, episodes) for every task where each of ``pvrs`` has its 25-demo clean row."""
    from pvr_gym.bench.task_pool import survey_cell

    out = []
    for task in dict.fromkeys(r["task"] for r in rows):
        cells = [survey_cell([r for r in rows if not r.get("first_start")], task, p, 25) for p in pvrs]
        if all(c is not None for c in cells):
            out += [
                (task, p, float(np.mean(c["per_episode"])), len(c["per_episode"]))
                for p, c in zip(pvrs, cells, strict=True)
            ]
    return out


def submission_cells(docs: list[dict], method: str = "global+te") -> list[tuple[str, str, float, int]]:
    out = []
    for d in docs:
        by_task: dict[str, list[bool]] = {}
        for r in d["records"]:
            if r["method"] == method and r["condition"] == "clean":
                by_task.setdefault(r["task"], []).append(bool(r["success"]))
        out += [(t, d["pvr"]["name"], float(np.mean(s)), len(s)) for t, s in by_task.items()]
    return out


def te_gain_cells(docs: list[dict], companions: list[dict]) -> list[tuple[str, str, float, int]]:
    """(task, pvr, TE gain, pairs) per cell: a base submission's ``global+te`` clean success minus its
    companion's ``global`` on the same starts (the same PVR and weights)."""
    out = []
    for c in companions:
        name, version = c["suite"]["definition"]["pairs_with"]
        base = [
            d for d in docs if (d["suite"]["name"], d["suite"]["version"]) == (name, version) and d["pvr"] == c["pvr"]
        ]
        if not base:
            continue
        te = {(t, p): (s, n) for t, p, s, n in submission_cells(base)}
        plain = {(t, p): s for t, p, s, _ in submission_cells([c], method="global")}
        out += [(t, p, te[(t, p)][0] - plain[(t, p)], te[(t, p)][1]) for (t, p) in plain if (t, p) in te]
    return out


def te_gain_by_quartile(te_cells: list[dict], success_cells: list[dict]) -> list[dict]:
    """The TE-gain cells cut into quarters by NN phase error: each quarter's mean entanglement, TE gain and
    ``global+te`` success (from the base suite's cells), so a correlation can be read as where the gain is."""
    success = {(c["task"], c["pvr"]): c["success"] for c in success_cells}
    cells = sorted(te_cells, key=lambda c: c["nn_phase_error"])
    out = []
    for i, part in enumerate(np.array_split(np.arange(len(cells)), 4), 1):
        chosen = [cells[j] for j in part]
        if not chosen:
            continue
        out.append(
            {
                "quartile": i,
                "cells": len(chosen),
                "nn_phase_error": float(np.mean([c["nn_phase_error"] for c in chosen])),
                "te_gain": float(np.mean([c["te_gain"] for c in chosen])),
                "success_te": float(np.mean([success.get((c["task"], c["pvr"]), np.nan) for c in chosen])),
            }
        )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--survey", help="the task survey's JSON")
    p.add_argument("--survey-pvrs", nargs=2, default=["efficientnet-lite2", "random-efficientnet-lite2"])
    p.add_argument("--submissions", nargs="*", default=[], help="suite submissions (one per PVR and suite version)")
    p.add_argument("--out", default="results/entanglement-vs-success.json")
    p.add_argument("--plot", default=None)
    p.add_argument("--reps", type=int, default=4000)
    args = p.parse_args()

    from pvr_gym import encoders
    from pvr_gym.analysis.entanglement_cells import Cell, correlations, format_summary, plot

    out = Path(args.out)
    old = json.loads(out.read_text()) if out.exists() else {}
    probes: dict = old.get("probe_scores", {})  # the probe is deterministic: reuse scores already computed
    sources: dict[str, list[tuple[str, str, float, int]]] = {}
    if args.survey:
        sources["survey"] = survey_cells(json.loads(Path(args.survey).read_text()), args.survey_pvrs)
    by_version: dict[str, list[dict]] = {}
    companions: list[dict] = []
    for s in args.submissions:  # one source per suite version: v1's 3 tasks and v2's 24 are different samples
        d = json.loads(Path(s).read_text())
        if d["suite"].get("definition", {}).get("pairs_with"):  # its global pairs with its base's global+te
            companions.append(d)
            continue
        by_version.setdefault(f"{d['suite']['name']} v{d['suite']['version']}", []).append(d)
    for version, docs in sorted(by_version.items()):
        pvrs = [d["pvr"]["name"] for d in docs]
        if len(set(pvrs)) != len(pvrs):
            raise SystemExit(f"--submissions: one submission per PVR and suite version, {version} has {sorted(pvrs)}")
        sources[version] = submission_cells(docs)
    result: dict = {"probe_scores": probes, "sources": {}}
    for name, cells in sources.items():
        scored = []
        for task, pvr, success, episodes in cells:
            scores = probe_task(task, pvr, probes)
            scored.append({"task": task, "pvr": pvr, "success": success, "episodes": episodes, **scores})
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(result, indent=1))  # resumable: the scores so far
        entry: dict = {"cells": scored}
        pretrained = {c["pvr"] for c in scored if not encoders.get_spec(c["pvr"]).random_weights}
        for score in ("nn_phase_error", "phase_r2"):
            cs = [Cell(c["task"], c["pvr"], c[score], c["success"], c["episodes"]) for c in scored]
            entry[score] = correlations(cs, reps=args.reps)
            print("\n".join(["", *format_summary(entry[score], score, name)]))
            if 1 < len(pretrained) < len({c.pvr for c in cs}):  # without the random floors: among real PVRs
                mine = [c for c in cs if c.pvr in pretrained]
                entry[f"{score}_pretrained"] = correlations(mine, reps=args.reps)
                print("\n".join(["", *format_summary(entry[f"{score}_pretrained"], score, f"{name}, pretrained PVRs")]))
        result["sources"][name] = entry
    # Does TE help more where the features are more entangled (the paper's reason for TE)? Positive rho.
    result["te_gain_sources"] = {}
    for d in companions:
        name, version = d["suite"]["definition"]["pairs_with"]
        key = f"{name} v{version}"
        if key in result["te_gain_sources"]:
            continue
        cells = te_gain_cells(by_version.get(key, []), [c for c in companions if c["suite"] == d["suite"]])
        scored = [{"task": t, "pvr": p, "te_gain": g, "pairs": n, **probe_task(t, p, probes)} for t, p, g, n in cells]
        cs = [Cell(c["task"], c["pvr"], c["nn_phase_error"], c["te_gain"], c["pairs"]) for c in scored]
        entry = {"cells": scored, "nn_phase_error": correlations(cs, reps=args.reps)}
        entry["by_quartile"] = te_gain_by_quartile(scored, result["sources"].get(key, {}).get("cells", []))
        for q in entry["by_quartile"]:
            print(
                f"NN phase error quartile {q['quartile']} ({q['cells']} cells, mean {q['nn_phase_error']:.3f}): "
                f"TE gain {100 * q['te_gain']:+.1f} points, global+te success {100 * q['success_te']:.1f}%"
            )
        print("\n".join(["", *format_summary(entry["nn_phase_error"], "nn_phase_error", f"{key}, TE gain")]))
        result["te_gain_sources"][key] = entry
    out.write_text(json.dumps(result, indent=1))
    if args.plot:
        panels = {}
        for name, entry in result["sources"].items():
            cells = [Cell(c["task"], c["pvr"], c["nn_phase_error"], c["success"]) for c in entry["cells"]]
            panels[f"{name}: {len(cells)} cells, rho {entry['nn_phase_error']['all']['rho']:+.2f}"] = cells
        plot(panels, args.plot)
        print(f"wrote {args.out} and {args.plot}")


if __name__ == "__main__":
    main()
