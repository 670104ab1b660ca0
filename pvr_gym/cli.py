"""The ``pvr-gym`` command line.

Examples::

    pvr-gym demo                       # scripted expert in PVR-BinPicking-TE-v0 + throughput table
    pvr-gym throughput --num-envs 4 --render-profile fast
    pvr-gym envs                       # the registered env ids
    pvr-gym gallery --task all --perturbation all --out gallery.png
    pvr-gym pvr list                   # the PVR zoo and whether weights are present
"""

from __future__ import annotations

import argparse
import sys


def _add_throughput_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="BinPicking", help="task display or MetaWorld name")
    p.add_argument("--pvr", default="efficientnet-lite2", help="encoder name (see `pvr-gym pvr list`)")
    p.add_argument("--num-envs", type=int, default=4, help="sub-envs in the vector env")
    p.add_argument("--seconds", type=float, default=4.0, help="seconds per measured row")
    p.add_argument("--render-profile", default="benchmark", help="benchmark (shadows) or fast")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", default="fp32", help="fp32, bf16 or fp16")


def _throughput(args: argparse.Namespace) -> None:
    from .throughput import format_table, measure

    print(
        f"throughput: task={args.task} pvr={args.pvr} envs={args.num_envs} profile={args.render_profile} "
        f"device={args.device} dtype={args.dtype} ({args.seconds:g} s per row)",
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
        progress=lambda msg: print(f"  measuring {msg} ...", file=sys.stderr, flush=True),
    )
    print(format_table(rows))


def _demo(args: argparse.Namespace) -> None:
    from .demo import expert_rollouts, format_reports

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
    from . import list_envs

    ids = list_envs(paper_only=not args.all)
    print("\n".join(ids))
    if not args.all:
        print(f"({len(ids)} ids for the paper's 10 tasks; --all lists every MetaWorld v3 task)")


def _pvr_list(args: argparse.Namespace) -> None:
    from . import encoders

    print("| name | family | architecture | global | tokens | weights present | licence |")
    print("|---|---|---|---:|---|:---:|---|")
    for s in encoders.list():
        present = "random" if s.random_weights else ("yes" if encoders.weights_available(s.name) else "no")
        print(f"| {s.name} | {s.family} | {s.architecture} | {s.global_dim} | {s.tokens} | {present} | {s.license} |")


def _gallery(args: argparse.Namespace) -> None:
    from .envs.perturbations import parse_perturbation
    from .gallery import make_gallery, resolve_tasks

    tasks = resolve_tasks(args.task)
    names = parse_perturbation(args.perturbation)
    costs = make_gallery(
        tasks, names, args.out, split=args.split, level=args.level, seed=args.seed,
        render_profile=args.render_profile, size=args.size,
    )  # fmt: skip
    print(f"wrote {args.out}: {len(tasks)} task(s) x {len(names) + 1} scenes ({args.split} split, level {args.level})")
    clean = costs.get("clean", 0.0)
    print(f"reset cost on {tasks[0]} ({args.render_profile} profile, mean of 5 resets):")
    print("| scene | ms per reset | extra vs clean |")
    print("|---|---:|---:|")
    for name, ms in costs.items():
        print(f"| {name} | {ms:.1f} | {ms - clean:+.1f} |")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pvr-gym", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="scripted-expert rollout in a PVR env, then the throughput table")
    demo.add_argument("--env-id", default="PVR-BinPicking-TE-v0")
    demo.add_argument("--episodes", type=int, default=2)
    demo.add_argument("--seed", type=int, default=0)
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
    gal.add_argument("--out", default="gallery.png")
    gal.add_argument("--split", default="eval", help="train or eval")
    gal.add_argument("--level", default="medium", help="easy, medium or hard")
    gal.add_argument("--seed", type=int, default=0)
    gal.add_argument("--size", type=int, default=224, help="tile size in pixels")
    gal.add_argument("--render-profile", default="benchmark")
    gal.set_defaults(func=_gallery)

    pvr = sub.add_parser("pvr", help="the PVR zoo")
    pvr_sub = pvr.add_subparsers(dest="pvr_command", required=True)
    pvr_sub.add_parser("list", help="registered PVRs and whether their weights are present").set_defaults(
        func=_pvr_list
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        # Bad input: say what was wrong and what is valid, without a traceback.
        print(f"pvr-gym: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
