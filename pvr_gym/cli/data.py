"""``pvr-gym demos collect | features extract``: the demo and feature caches."""

from __future__ import annotations

import argparse

import numpy as np

from ..defaults import DEFAULT_PVR
from ._common import add_demo_args, bounded, demo_set, say


def _demos_collect(args: argparse.Namespace) -> None:
    import time

    start = time.perf_counter()
    demos = demo_set(args)
    steps = [e["steps"] for e in demos.manifest["episodes"]]
    print(
        f"{demos.folder}: {len(demos)} successful demos ({demos.manifest.get('dropped', 0)} expert failures dropped), "
        f"{sum(steps)} steps, mean length {np.mean(steps):.0f}, in {time.perf_counter() - start:.1f} s"
    )


def _features_extract(args: argparse.Namespace) -> None:
    import time

    from .. import encoders
    from ..data import extract_features
    from ..data.features import find_cache

    demos = demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, dtype=args.dtype, runtime=args.runtime)
    cached = find_cache(demos, enc, args.tokens)
    if cached is not None:
        print(
            f"{cached.folder}: reused ({cached.index['frames']} frames, verified; built at "
            f"{cached.index['extract_img_per_s']:.1f} img/s)"
        )
        return
    frames = demos.episode(0)["frames"][: args.batch]
    enc(frames, tokens=args.tokens)  # the encoder alone on the same frames and batch size, for comparison
    t0, n = time.perf_counter(), 0
    while time.perf_counter() - t0 < 3:
        enc(frames, tokens=args.tokens)
        n += len(frames)
    alone = n / (time.perf_counter() - t0)
    cache = extract_features(demos, enc, tokens=args.tokens, batch=args.batch, progress=say)
    idx = cache.index
    tokens = None if cache.tokens is None else cache.tokens.shape
    print(f"{cache.folder}: {idx['frames']} frames, global {cache.global_.shape}, tokens {tokens}")
    print(
        f"extraction {idx['extract_img_per_s']:.1f} img/s vs encoder alone {alone:.1f} img/s "
        f"({idx['extract_img_per_s'] / alone:.0%}; target >= 90%)"
    )


def _demos_export(args: argparse.Namespace) -> None:
    import time

    from ..data.minari_export import export_minari

    if args.format != "minari":
        raise ValueError(f"--format {args.format!r}: the only export format is 'minari'")
    start = time.perf_counter()
    demos = demo_set(args)
    if args.pvr is None and args.temporal not in (None, "none"):
        raise ValueError(f"--temporal {args.temporal} needs --pvr (pixel observations have no temporal input)")
    temporal = args.temporal or ("te" if args.pvr else "none")
    dataset_id = args.dataset_id or (
        f"pvr-gym/{demos.config['task']}-{args.pvr or 'pixels'}{'-' + temporal if temporal != 'none' else ''}-v0"
    )
    ds = export_minari(
        demos,
        dataset_id,
        pvr=args.pvr,
        temporal=temporal,
        progress=say,
        author=args.author,
        author_email=args.author_email,
        code_permalink=args.code_permalink,
    )
    print(
        f"{dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps, observations "
        f"{sorted(ds.observation_space.spaces)}, env {ds.spec.env_spec.id}, in {time.perf_counter() - start:.1f} s\n"
        f"load it with: pvr-gym demos load {dataset_id}, or in Python pvr_gym.data.minari_export.load_minari("
        f"{dataset_id!r}), which opens only datasets whose env pvr-gym registers (datasets folder: "
        "$MINARI_DATASETS_PATH, default ~/.minari/datasets)"
    )


def _demos_load(args: argparse.Namespace) -> None:
    from ..data.minari_export import load_minari

    ds = load_minari(args.dataset_id)
    env = ds.spec.env_spec.id if ds.spec.env_spec is not None else "none recorded"
    print(
        f"{args.dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps, observations "
        f"{sorted(ds.observation_space.spaces) if hasattr(ds.observation_space, 'spaces') else ds.observation_space}, "
        f"env {env}"
    )


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    demos = sub.add_parser("demos", help="scripted-expert demonstrations")
    demos_sub = demos.add_subparsers(dest="demos_command", required=True)
    dc = demos_sub.add_parser("collect", help="collect (or complete) successful demos; resumable")
    add_demo_args(dc)
    dc.add_argument(
        "--workers",
        type=bounded(int, 1, 64),
        default=None,
        help="render processes (default: one per CPU core, at most 4)",
    )
    dc.set_defaults(func=_demos_collect)
    dl = demos_sub.add_parser(
        "load", help="open a Minari dataset, only if its env is one pvr-gym registers (no foreign entry point runs)"
    )
    dl.add_argument("dataset_id")
    dl.set_defaults(func=_demos_load)
    dx = demos_sub.add_parser(
        "export", help="write a demo set as a Minari dataset (pixels, or a PVR env's features with TE)"
    )
    add_demo_args(dx)
    dx.add_argument("--format", default="minari", help="minari (the only one)")
    dx.add_argument("--dataset-id", default=None, help="default pvr-gym/<Task>-<pvr or pixels>[-<temporal>]-v0")
    dx.add_argument("--pvr", default=None, help="observations are this PVR's env features (default: frames + proprio)")
    dx.add_argument(
        "--temporal",
        default=None,
        choices=("none", "te", "flare", "stack"),
        help="with --pvr: the temporal input (default te)",
    )
    dx.add_argument("--author", default=None)
    dx.add_argument("--author-email", default=None)
    dx.add_argument("--code-permalink", default=None, help="a link to the versioned code that made the data")
    dx.set_defaults(func=_demos_export)

    feats = sub.add_parser("features", help="the feature cache")
    feats_sub = feats.add_subparsers(dest="features_command", required=True)
    fe = feats_sub.add_parser("extract", help="encode a demo set once (cached, verified)")
    add_demo_args(fe)
    fe.add_argument("--pvr", default=DEFAULT_PVR)
    fe.add_argument("--tokens", action="store_true", help="also cache local tokens")
    fe.add_argument("--device", default="cpu")
    fe.add_argument("--dtype", default="fp32")
    fe.add_argument("--runtime", default="auto", choices=("auto", "torch", "onnx"), help="encoder backbone runtime")
    fe.add_argument("--batch", type=bounded(int, 1, 4096), default=32)
    fe.set_defaults(func=_features_extract)
