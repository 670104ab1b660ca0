"""``pvr-gym demo | throughput | envs | gallery``: look at the envs and how fast they run."""

from __future__ import annotations

import argparse
import sys

from ..defaults import DEFAULT_PVR, DEFAULT_RENDER_PROFILE
from ._common import EPISODES, NUM_ENVS, SECONDS, SEED, bounded, output_file


def _add_throughput_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="BinPicking", help="task display or MetaWorld name")
    p.add_argument("--pvr", default=DEFAULT_PVR, help="encoder name (see `pvr-gym pvr list`)")
    p.add_argument("--num-envs", type=NUM_ENVS, default=4, help="sub-envs in the vector env")
    p.add_argument("--seconds", type=SECONDS, default=4.0, help="seconds per measured row")
    p.add_argument("--render-profile", default=DEFAULT_RENDER_PROFILE, help="benchmark (shadows) or fast")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", default="fp32", help="fp32, bf16 or fp16")
    p.add_argument(
        "--runtime",
        default=None,
        choices=("auto", "torch", "onnx"),
        help="encoder backbone runtime (default: the encoder rows show torch and onnx side by side, the env rows auto)",
    )
    p.add_argument(
        "--simulate-encoder-ms",
        type=bounded(float, 0, 60_000),
        default=None,
        metavar="MS",
        help="replace the encoder by one that sleeps MS per batch of --num-envs frames (no CPU, like an accelerator)",
    )
    p.add_argument(
        "--rows",
        default=None,
        help="comma-separated rows to measure (physics, pixel, render, encoder, naive, batched, overlapped); "
        "render and encoder are always measured",
    )


def _throughput(args: argparse.Namespace) -> None:
    from pvr_gym.perf.throughput import format_table, measure

    print(
        f"throughput: task={args.task} pvr={args.pvr} envs={args.num_envs} profile={args.render_profile} "
        f"device={args.device} dtype={args.dtype} runtime={args.runtime or 'auto'} ({args.seconds:g} s per row)",
        flush=True,
    )
    rows = measure(
        task=args.task,
        pvr=args.pvr,
        num_envs=args.num_envs,
        seconds=args.seconds,
        render_profile=args.render_profile,
        device=args.device,
        dtype=args.dtype,
        runtime=args.runtime,
        progress=lambda msg: print(f"  measuring {msg} ...", file=sys.stderr, flush=True),
        simulate_encoder_ms=args.simulate_encoder_ms,
        rows_wanted=None if args.rows is None else tuple(r.strip() for r in args.rows.split(",") if r.strip()),
    )
    print(format_table(rows))


def _demo(args: argparse.Namespace) -> None:
    from pvr_gym.pvr_env.registration import list_envs

    from ..demo import expert_rollouts, format_reports

    if args.env_id not in list_envs():
        import difflib

        close = difflib.get_close_matches(args.env_id, list_envs(), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown env id {args.env_id!r}{hint} (all ids: `pvr-gym envs --all`)")

    reports, shapes = expert_rollouts(
        args.env_id,
        episodes=args.episodes,
        seed=args.seed,
        pvr=args.pvr,
        render_profile=args.render_profile,
        tokens=True,
    )
    print(format_reports(args.env_id, reports, shapes), flush=True)
    if not args.no_throughput:
        print()
        _throughput(args)


def _envs(args: argparse.Namespace) -> None:
    from .. import list_envs

    ids = list_envs(paper_only=not args.all)
    print("\n".join(ids))
    if not args.all:
        print(f"({len(ids)} ids for the paper's 10 tasks; --all lists every MetaWorld v3 task)")


def _gallery(args: argparse.Namespace) -> None:
    from pvr_gym.analysis.gallery import make_gallery, resolve_tasks

    from ..envs.perturbations import parse_perturbation

    tasks = resolve_tasks(args.task)
    names = parse_perturbation(args.perturbation)
    costs = make_gallery(
        tasks,
        names,
        args.out,
        split=args.split,
        level=args.level,
        seed=args.seed,
        render_profile=args.render_profile,
        size=args.size,
    )
    print(f"wrote {args.out}: {len(tasks)} task(s) x {len(names) + 1} scenes ({args.split} split, level {args.level})")
    clean = costs.get("clean", 0.0)
    print(f"reset cost on {tasks[0]} ({args.render_profile} profile, mean of 5 resets):")
    print("| scene | ms per reset | extra vs clean |")
    print("|---|---:|---:|")
    for name, ms in costs.items():
        print(f"| {name} | {ms:.1f} | {ms - clean:+.1f} |")


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    demo = sub.add_parser("demo", help="scripted-expert rollout in a PVR env, then the throughput table")
    demo.add_argument("--env-id", default="PVR-BinPicking-TE-v0")
    demo.add_argument("--episodes", type=EPISODES, default=2)
    demo.add_argument("--seed", type=SEED, default=0)
    demo.add_argument("--no-throughput", action="store_true", help="skip the throughput table")
    _add_throughput_args(demo)
    demo.set_defaults(func=_demo)

    tp = sub.add_parser("throughput", help="physics / render / encoder / naive / batched throughput table")
    _add_throughput_args(tp)
    tp.set_defaults(func=_throughput)

    envs = sub.add_parser("envs", help="list the registered env ids")
    envs.add_argument("--all", action="store_true", help="every MetaWorld v3 task, not only the paper's 10")
    envs.set_defaults(func=_envs)

    gal = sub.add_parser("gallery", help="PNG grid of the perturbations (task x perturbation) and their reset cost")
    gal.add_argument("--task", default="BinPicking", help="task name, comma-separated names, or 'all' (the paper's 10)")
    gal.add_argument("--perturbation", default="all", help="e.g. texture, texture+light, all")
    gal.add_argument("--out", type=output_file, default="gallery.png")
    gal.add_argument("--split", default="eval", help="train or eval")
    gal.add_argument("--level", default="medium", help="easy, medium or hard")
    gal.add_argument("--seed", type=SEED, default=0)
    gal.add_argument("--size", type=bounded(int, 16, 512), default=224, help="tile size in pixels")
    gal.add_argument("--render-profile", default=DEFAULT_RENDER_PROFILE)
    gal.set_defaults(func=_gallery)
