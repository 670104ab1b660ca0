"""``pvr-gym probe | attention | doctor``: diagnose PVRs, policies and the machine."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..defaults import DEFAULT_PVR
from ._common import IMAGE_SIZE, SEED, bounded, csv, folder, output_file, say


def _probe(args: argparse.Namespace) -> None:
    from pvr_gym.analysis.probe import format_table, run_probe

    pvrs = csv(args.pvr)
    result = run_probe(
        args.task,
        pvrs,
        demos=args.demos,
        out=args.out,
        render_profile=args.render_profile,
        image_size=args.image_size,
        device=args.device,
        held_out=args.held_out,
        k=args.k,
        progress=say,
    )
    print(f"{result['task']}: {result['demos']} demos, scores on held-out episodes")
    print(format_table(result["scores"]))
    print(f"wrote {Path(args.out) / 'probe.json'} and {Path(args.out) / 'pca.png'}")
    if args.success:
        from pvr_gym.analysis import probe_success

        rows = probe_success.join(result, [json.loads(Path(p).read_text()) for p in args.success])
        print("\n" + probe_success.format_table(rows, result["task"]))
        print(f"wrote {probe_success.plot(rows, Path(args.out) / 'probe_vs_success.png', result['task'])}")


def _attention(args: argparse.Namespace) -> None:
    if args.results:
        return _attention_of_results(args)
    if not args.policy:
        raise ValueError("give --policy (a saved AFA policy folder) or --results (a results folder with --metrics)")
    options: dict = {"image_size": args.image_size} if args.image_size else {}
    if args.allow_unrecorded_scene:
        options["allow_unrecorded_scene"] = True
    if args.metrics:
        from pvr_gym.analysis.attention_metrics import format_metrics, policy_metrics

        conditions: dict[str, dict] = {"clean": {}}
        if args.perturbation:
            level = {"level": args.level} if args.level else {}
            conditions[args.perturbation + (f"-{args.level}" if args.level else "")] = {
                "perturbation": args.perturbation,
                **level,
            }
        seeds = list(range(args.episode_seed, args.episode_seed + args.episodes))
        rows = policy_metrics(args.policy, args.task, conditions, seeds, **options)
        print(f"{args.task}, starts {seeds[0]}..{seeds[-1]}: AFA attention on the arm and task objects")
        print(format_metrics(rows))
        if args.json:
            Path(args.json).write_text(json.dumps([r.to_dict() for r in rows], indent=1))
            print(f"wrote {args.json}")
        return None
    from pvr_gym.analysis.attention import attention_maps, plot_strip

    rollouts = attention_maps(args.policy, args.task, args.episode_seed, args.perturbation, args.frames, **options)
    title = f"{args.task}, start {args.episode_seed}: AFA attention per head ({Path(args.policy).name})"
    path = plot_strip(rollouts, args.out, title)
    for r in rollouts:
        print(f"{r.condition}: steps {r.steps}, {'success' if r.success else 'no success'}")
    print(f"wrote {path}")
    return None


def _attention_of_results(args: argparse.Namespace) -> None:
    """``--results FOLDER --metrics``: every AFA policy of a results folder, then attention vs success."""
    from pvr_gym.analysis.attention_metrics import (
        ATTENTION_FILE,
        attention_vs_success,
        format_correlations,
        format_entries,
        measure_results,
    )

    if not args.metrics:
        raise ValueError("--results measures a whole folder: add --metrics (the strip takes one --policy)")
    data = measure_results(args.results, episodes=args.episodes, progress=say)
    entries = data["entries"]
    agree = sum(e["matches_records"] for e in entries)
    print(format_entries(entries))
    print(f"\n{len(entries)} (policy, condition) measurements in {Path(args.results) / ATTENTION_FILE}")
    print(f"their rollouts' successes equal the folder's records in {agree}/{len(entries)}")
    print(format_correlations(attention_vs_success(args.results)))


def _doctor(args: argparse.Namespace) -> int:
    from pvr_gym.perf.doctor import exit_code, format_checks, run_checks

    checks = run_checks(
        render_profiles=tuple(p.strip() for p in args.render_profiles.split(",") if p.strip()),
        verify_weights=not args.no_verify,
        progress=lambda m: print(f"  checking {m} ...", file=sys.stderr, flush=True),
    )
    print(format_checks(checks))
    if args.json:
        Path(args.json).write_text(json.dumps([c.__dict__ for c in checks], indent=1))
    return exit_code(checks)


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    pr = sub.add_parser("probe", help="temporal entanglement of PVRs on expert demos (no policy training)")
    pr.add_argument("--task", default="BinPicking")
    pr.add_argument("--pvr", default=DEFAULT_PVR, help="one or more PVRs, comma-separated")
    pr.add_argument(
        "--demos", type=bounded(int, 2, 10_000), default=25, help="expert demos (the last 20%% are held out)"
    )
    pr.add_argument(
        "--held-out", type=bounded(int, 1, 10_000), default=None, help="held-out episodes (default 20%% of --demos)"
    )
    pr.add_argument("--k", type=bounded(int, 1, 1000), default=5, help="neighbours for the k-NN action estimate")
    pr.add_argument("--render-profile", default="fast")
    pr.add_argument("--image-size", type=IMAGE_SIZE, default=None, help="default: the task table's")
    pr.add_argument("--device", default="cpu")
    pr.add_argument("--out", type=folder, default="probe")
    pr.add_argument(
        "--success",
        nargs="+",
        default=None,
        metavar="FILE",
        help="submissions or summary.json files (one suite version): the probe beside success and TE gain",
    )
    pr.set_defaults(func=_probe)

    at = sub.add_parser(
        "attention",
        help="PNG strip of an AFA policy's attention, clean next to perturbed; or (--metrics) its mass on the "
        "task's arm and objects and its entropy, for a policy or a whole results folder",
    )
    at.add_argument(
        "--policy", type=folder, default=None, help="a saved policy folder (policy.json + policy.pt), afa head"
    )
    at.add_argument(
        "--results",
        default=None,
        help="with --metrics: a results folder; measures each AFA policy in each of its suite's conditions "
        "(into attention.json, resumable) and correlates the measures with the records' success",
    )
    at.add_argument(
        "--metrics",
        action="store_true",
        help="measure instead of draw: per head, attention mass inside MuJoCo's segmentation of the arm and "
        "task objects, and entropy relative to uniform",
    )
    at.add_argument(
        "--episodes", type=bounded(int, 1, 1000), default=3, help="--metrics: episodes per condition (default 3)"
    )
    at.add_argument("--level", default=None, help="--metrics: the perturbation's severity, e.g. 3")
    at.add_argument(
        "--json", type=output_file, default=None, help="--metrics with --policy: also write the rows to this JSON file"
    )
    at.add_argument("--task", default="BinPicking")
    at.add_argument("--episode-seed", type=SEED, default=0)
    at.add_argument(
        "--allow-unrecorded-scene",
        action="store_true",
        help="run a policy whose policy.json records no scene (PVR, camera, ...) in the one given here",
    )
    at.add_argument("--perturbation", default=None, help="e.g. texture: a second row group in that scene")
    at.add_argument("--frames", type=bounded(int, 1, 64), default=6, help="evenly spaced steps to show")
    at.add_argument("--image-size", type=IMAGE_SIZE, default=None, help="default: the policy's env")
    at.add_argument("--out", type=output_file, default="attention.png")
    at.set_defaults(func=_attention)

    doc = sub.add_parser("doctor", help="GL backend, render speed, torch / accelerator, PVR weights; remedies")
    doc.add_argument("--render-profiles", default="fast,benchmark", help="profiles to time (comma-separated)")
    doc.add_argument("--no-verify", action="store_true", help="do not hash weights files other than the default's")
    doc.add_argument("--json", type=output_file, default=None, help="also write the checks to this JSON file")
    doc.set_defaults(func=_doctor)
