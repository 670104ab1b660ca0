"""``pvr-gym pvr list | sources | download | import | bench``: the PVR zoo."""

from __future__ import annotations

import argparse
import sys

from ._common import SECONDS, UNSAFE_PICKLE_HELP, bounded


def _pvr_list(args: argparse.Namespace) -> None:
    from .. import encoders

    print("| name | paper name | family | global dim | token dim | frames | weights here | licence |")
    print("|---|---|---|---:|---:|---:|:---:|---|")
    for s in encoders.list():
        present = "random" if s.random_weights else ("yes" if encoders.weights_available(s.name) else "no")
        print(
            f"| {s.name} | {s.paper_name or '-'} | {s.family} | {s.global_dim} | {s.token_dim} | {s.frames} "
            f"| {present} | {s.license} |"
        )


def _pvr_sources(args: argparse.Namespace) -> None:
    from .. import encoders

    print(
        "| name | paper name | upstream file | source | hash | where the hash comes from | known differences / notes |"
    )
    print("|---|---|---|---|---|---|---|")
    for s in encoders.list():
        w = s.weights
        if s.random_weights or w is None:
            continue
        if w.package:
            where = f"PyPI `{w.package}`"
        elif w.urls:
            where = " ; ".join(w.urls)
        elif w.hf_repo:
            where = f"HF `{w.hf_repo}`"
        else:
            where = w.where or "-"
        if w.hf_repo and w.urls:
            where += f" ; HF `{w.hf_repo}`"
        if w.sha256:
            status = f"registered `{w.sha256[:12]}...`" + (f", {w.size:,} B" if w.size else "")
        elif w.sha256_prefix or w.md5_prefix:
            status = f"prefix ({'sha256' if w.sha256_prefix else 'md5'} `{w.sha256_prefix or w.md5_prefix}`)"
        else:
            status = "trust on first use"
        origin = w.hash_source or ("- (pinned at the first import or download, after a layout check)")
        print(
            f"| {s.name} | {s.paper_name or '-'} | `{w.filename}` | {where} | {status} | {origin} | {w.notes or '-'} |"
        )


def _pvr_download(args: argparse.Namespace) -> None:
    from ..encoders import download_weights

    path, digest, status = download_weights(args.name, allow_unsafe_pickle=args.allow_unsafe_pickle)
    print(f"{args.name}: {path} (sha256 {digest}, {status})")


def _pvr_import(args: argparse.Namespace) -> None:
    from ..encoders import import_weights

    path, digest, status = import_weights(args.name, args.file, allow_unsafe_pickle=args.allow_unsafe_pickle)
    print(f"{args.name}: imported {args.file} -> {path} (sha256 {digest}, {status})")


def _pvr_bench(args: argparse.Namespace) -> None:
    from ..encoders.bench import bench, format_rows

    rows = []
    for name in args.names:
        print(f"  measuring {name} ...", file=sys.stderr, flush=True)
        rows += bench(
            name,
            batches=(1, args.batch),
            dtypes=tuple(args.dtypes.split(",")),
            seconds=args.seconds,
            device=args.device,
        )
    print(format_rows(rows))


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    pvr = sub.add_parser("pvr", help="the PVR zoo")
    pvr_sub = pvr.add_subparsers(dest="pvr_command", required=True)
    pvr_sub.add_parser("list", help="registered PVRs and whether their weights are present").set_defaults(
        func=_pvr_list
    )
    pvr_sub.add_parser("sources", help="where each PVR's weights come from and how they are verified").set_defaults(
        func=_pvr_sources
    )
    dl = pvr_sub.add_parser("download", help="fetch a PVR's weights, verify its sha256, put it in the cache")
    dl.add_argument("name")
    dl.add_argument("--allow-unsafe-pickle", action="store_true", help=UNSAFE_PICKLE_HELP)
    dl.set_defaults(func=_pvr_download)
    imp = pvr_sub.add_parser("import", help="register a weights file you already have (verified, then copied)")
    imp.add_argument("name")
    imp.add_argument("file")
    imp.add_argument("--allow-unsafe-pickle", action="store_true", help=UNSAFE_PICKLE_HELP)
    imp.set_defaults(func=_pvr_import)
    bn = pvr_sub.add_parser("bench", help="img/s at batch 1 and N, fp32 / bf16, vs a plain forward")
    bn.add_argument("names", nargs="+")
    bn.add_argument("--batch", type=bounded(int, 1, 4096), default=8)
    bn.add_argument("--dtypes", default="fp32,bf16")
    bn.add_argument("--seconds", type=SECONDS, default=3.0)
    bn.add_argument("--device", default="cpu")
    bn.set_defaults(func=_pvr_bench)
