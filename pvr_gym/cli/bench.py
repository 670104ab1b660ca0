"""``pvr-gym bench | report | power``: run a suite (resumable), read results folders, size a comparison."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..defaults import DEFAULT_PVR
from ._common import bounded, csv, say


def _bench(args: argparse.Namespace) -> None:
    from ..bench import get_suite, plots, run_suite, tables

    suite = get_suite(args.suite)
    out = Path(args.out or f"results/{suite.name}-{args.pvr}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: a file is there; a results folder is a folder (give a new or existing one)")
    print(f"suite {suite.name} v{suite.version} ({suite.hash[:12]}): {suite.description}", flush=True)
    print(
        f"  {len(suite.tasks)} task(s), {len(suite.methods)} method(s), {len(suite.seeds)} seed(s), "
        f"{len(suite.conditions)} condition(s), {suite.episodes} episodes each; PVR {args.pvr}; results in {out}",
        flush=True,
    )
    summary = run_suite(
        suite,
        out,
        pvr=args.pvr,
        device=args.device,
        ray_address=args.ray,
        progress=say,
        dtype=args.dtype,
        runtime=args.runtime,
        tasks=csv(args.tasks),
        methods=csv(args.methods),
        seeds=csv(args.seeds, int, "--seeds"),
    )
    print(tables(summary))
    runs = json.loads((out / "timings.json").read_text())["runs"]
    stages = {k: v for k, v in runs[-1].items() if k != "inference_ms_per_step"}
    print("\nwall time per stage (this run): " + ", ".join(f"{k} {v:.0f} s" for k, v in stages.items()))
    for path in plots(summary, out):
        print(f"wrote {path}")
    print(f"wrote {out / 'summary.json'}")
    if args.check:
        from pvr_gym.board.files import find_reference

        from ..bench.reference import compare

        ref_path = Path(args.reference) if args.reference else find_reference(suite.name, suite.hash, args.pvr)
        report = compare(summary["records"], json.loads(ref_path.read_text())["records"])
        print(f"\ncompared with {ref_path}:\n{report.format()}")
        if report.verdict in ("different", "incomplete"):
            raise RuntimeError(f"this install does not reproduce {ref_path.name} ({report.verdict})")


def _report(args: argparse.Namespace) -> None:
    from ..bench.report import report_folders

    text, paths = report_folders(args.folders)
    print(text)
    for path in paths:
        print(f"wrote {path}")


def _records_of(path: str) -> tuple[str, list[dict]]:
    """(PVR name, per-episode records) of a results folder (its summary or jobs) or a submission file."""
    from ..bench.runner import all_records

    p = Path(path)
    if p.is_dir():
        if not (p / "meta.json").exists():
            raise FileNotFoundError(f"{path} is not a results folder (no meta.json)")
        return json.loads((p / "meta.json").read_text())["pvr"]["name"], all_records(p)
    if not p.is_file():
        raise FileNotFoundError(f"{path}: no results folder or submission file there")
    data = json.loads(p.read_text())
    if not isinstance(data, dict) or "records" not in data:
        raise ValueError(f"{path}: not a submission or summary (no 'records')")
    return data.get("pvr", {}).get("name", p.stem), data["records"]


def _power(args: argparse.Namespace) -> None:
    from ..bench import power

    if not (args.power == args.power and 0 < args.power < 1):  # --d, --q and --alpha are bounded by argparse
        raise ValueError(f"--power must be in (0, 1), got {args.power!r}")
    if args.compare:
        (name_a, recs_a), (name_b, recs_b) = (_records_of(p) for p in args.compare)
        m = power.discordance(recs_a, recs_b, method=args.method, condition=args.condition)
        print(
            f"{name_a} vs {name_b}: {m['n']} paired episodes, {m['only_a']} only {name_a}, {m['only_b']} only "
            f"{name_b}: discordance q = {m['q']:.3f}, observed difference {100 * m['d']:+.1f} points"
        )
        q = m["q"] if args.q is None else args.q
        if q <= 0:
            raise ValueError("the two sets of records never disagree (q = 0): no power calculation applies")
    elif args.q is None:
        raise ValueError("give a discordance (--q 0.3) or two results folders / submissions (--compare A B)")
    else:
        q = args.q
    d = args.d / 100
    n = power.pairs_needed(q, d, alpha=args.alpha, power=args.power)
    z2 = power.z_squared(args.alpha, args.power)
    print(
        f"n = (z_{{1-alpha/2}} + z_power)^2 (q - d^2) / d^2 = {z2:.2f} x ({q:.3f} - {d * d:.4f}) / {d * d:.4f} "
        f"= {n} paired episodes for {100 * args.power:g}% power to resolve d = {args.d:g} points at alpha = {args.alpha:g}"
    )
    ns = sorted({12, 60, 120, 240, 480, n, *(args.n or [])})
    print("\n".join(power.format_table(q, sorted({0.07, 0.10, 0.15, 0.25, d}), ns, alpha=args.alpha)))
    if args.between_sd is not None:
        from ..bench.task_power import format_grid

        if not (args.between_sd == args.between_sd and 0 <= args.between_sd <= 100):
            raise ValueError(f"--between-sd must be in [0, 100] points, got {args.between_sd!r}")
        costs = (args.seconds_per_task, args.seconds_per_episode)
        if (costs[0] is None) != (costs[1] is None):
            raise ValueError("give both --seconds-per-task and --seconds-per-episode, or neither")
        print()
        grid = format_grid(
            args.tasks,
            args.starts,
            q,
            d,
            args.between_sd / 100,
            alpha=args.alpha,
            sims=args.sims,
            seconds_per_task=costs[0],
            seconds_per_episode=costs[1],
        )
        print("\n".join(grid))


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    from ..bench import SUITES

    bench = sub.add_parser("bench", help="run a benchmark suite (resumable) and print results with CIs")
    bench.add_argument("--suite", default="quick", help=f"one of {', '.join(SUITES)} (see docs/benchmark.md)")
    bench.add_argument("--pvr", default=DEFAULT_PVR)
    bench.add_argument("--device", default="cpu", help="encoder device: cpu, cuda, cuda:1, ...")
    bench.add_argument(
        "--dtype",
        default=None,
        help="encoder dtype (default: the suite's, fp32); bf16 on a GPU. One per results folder",
    )
    bench.add_argument(
        "--runtime",
        default=None,
        choices=("torch", "onnx"),
        help="encoder backbone runtime (default: the suite's; records differ by float rounding between runtimes, "
        "so one per results folder)",
    )
    bench.add_argument("--out", default=None, help="results folder (default results/<suite>-<pvr>)")
    bench.add_argument(
        "--ray", default=None, help="run jobs on Ray: 'local' for a local instance, or an address ('auto')"
    )
    bench.add_argument("--tasks", default=None, help="run only these tasks of the suite (comma-separated)")
    bench.add_argument("--methods", default=None, help="run only these methods, e.g. global+te,afa+te")
    bench.add_argument("--seeds", default=None, help="run only these training seeds, e.g. 0")
    bench.add_argument(
        "--check", action="store_true", help="then compare the records with the committed reference submission"
    )
    bench.add_argument(
        "--reference", default=None, help="reference submission for --check (default: the committed one)"
    )
    bench.set_defaults(func=_bench)

    rep = sub.add_parser(
        "report", help="tables and plots from a results folder; with several, paired PVR differences too"
    )
    rep.add_argument("folders", nargs="+", metavar="folder", help="results folders (one per PVR to compare)")
    rep.set_defaults(func=_report)

    pw = sub.add_parser(
        "power",
        help="paired episodes a comparison needs: from a discordance q, or measured from two results folders",
        description=(
            "n = (z_{1-alpha/2} + z_power)^2 (q - d^2) / d^2 for a paired difference d of success rates with "
            "discordance q (the share of starts where exactly one of the two succeeds). Examples: "
            "'pvr-gym power --q 0.3 --d 15'; 'pvr-gym power --compare results/rank-a results/rank-b --d 15'."
        ),
    )
    pw.add_argument(
        "--q", type=bounded(float, 1e-4, 1), default=None, help="discordance in (0, 1] (default: measured by --compare)"
    )
    pw.add_argument(
        "--d",
        type=bounded(float, 0.1, 100),
        default=15.0,
        help="difference to resolve, in points of success (default 15)",
    )
    pw.add_argument("--compare", nargs=2, metavar=("A", "B"), help="two results folders or submission files")
    pw.add_argument("--method", default=None, help="with --compare: only this method's episodes")
    pw.add_argument("--condition", default=None, help="with --compare: only this condition's episodes")
    pw.add_argument("--power", type=float, default=0.8, help="wanted power in (0, 1) (default 0.8)")
    pw.add_argument(
        "--alpha", type=bounded(float, 1e-6, 0.5), default=0.05, help="two-sided test level in (0, 1) (default 0.05)"
    )
    pw.add_argument(
        "--n", type=bounded(int, 1, 10_000_000), nargs="*", default=None, help="more episode counts for the table"
    )
    pw.add_argument(
        "--between-sd",
        type=float,
        default=None,
        help="between-task SD of the difference, in points: then size a tasks x starts design by simulation "
        "(tasks as the sample; docs/benchmark.md gives the measured SDs)",
    )
    pw.add_argument("--tasks", type=bounded(int, 2, 1000), nargs="+", default=[6, 10, 12, 16, 20], help="task counts")
    pw.add_argument(
        "--starts",
        type=bounded(int, 1, 100_000),
        nargs="+",
        default=[18, 36, 72],
        help="paired starts per task (seeds x conditions x starts), for --between-sd",
    )
    pw.add_argument("--sims", type=bounded(int, 100, 100_000), default=2000, help="simulated suites per cell")
    pw.add_argument("--seconds-per-task", type=float, default=None, help="fixed cost per task and PVR (features, fits)")
    pw.add_argument("--seconds-per-episode", type=float, default=None, help="cost of one evaluated episode")
    pw.set_defaults(func=_power)
