"""``pvr-gym bench | report``: run a suite (resumable), read results folders."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..defaults import DEFAULT_PVR
from ._common import csv, say


def _bench(args: argparse.Namespace) -> None:
    from ..bench import get_suite, plots, run_suite, tables

    suite = get_suite(args.suite)
    out = Path(args.out or f"results/{suite.name}-{args.pvr}")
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
        from ..bench.reference import compare, find_reference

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


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    from ..bench import SUITES

    bench = sub.add_parser("bench", help="run a benchmark suite (resumable) and print results with CIs")
    bench.add_argument("--suite", default="quick", help=f"one of {', '.join(SUITES)} (see README: Benchmark suites)")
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
