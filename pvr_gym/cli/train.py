"""``pvr-gym train``: BC or the causal transformer on cached features, saved with its curves, then evaluated.

The handler only builds the library's configs (:class:`~pvr_gym.baselines.TrainConfig`,
:class:`~pvr_gym.baselines.transformer.CTConfig`, whose fields give the defaults) and calls
:func:`~pvr_gym.baselines.pipeline.train_and_evaluate`, the path the benchmark's jobs take too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pvr_gym.env.config import TEMPORAL_MODES

from ._common import NUM_ENVS, SEED, add_demo_args, add_encoder_args, bounded, demo_set, folder, say


class _Printer:
    """``pvr-gym train``'s lines: what was trained, then each task's evaluation (an Observer's hooks)."""

    def __init__(self, what: str, out: Path):
        self.what, self.out = what, out

    def training(self, n_batches: int, batch: str) -> None:
        pass

    def batch(self, i: int, loss: float) -> None:
        pass

    def loaded(self, folder: Path) -> None:
        pass

    def evaluating(self, evaluation) -> None:
        pass

    def episodes(self, evaluation, records) -> None:
        pass

    def trained(self, stats: dict) -> None:
        if "windows" in stats:  # the causal transformer
            val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
            print(
                f"trained {self.what} on {stats['windows']} windows, {stats['batches']} batches in "
                f"{stats['train_seconds']:.1f} s; train MSE {stats['train_loss']:.4f}, val {val}; saved {self.out}"
            )
        else:
            print(
                f"trained {self.what} on {stats['transitions']} transitions, {stats['batches']} batches "
                f"in {stats['train_seconds']:.1f} s; loss {stats['loss_first']:.4f} -> {stats['loss_last']:.4f}; "
                f"saved {self.out}"
            )

    def evaluated(self, evaluation, records, seconds: float) -> None:
        seeds = evaluation.seeds
        print(
            f"evaluated {evaluation.task}: {len(records)} episodes (seeds {seeds[0]}..{seeds[-1]}) in {seconds:.1f} s: "
            f"success {np.mean([r.success for r in records]):.0%}"
        )


def _run(args: argparse.Namespace, sources, cfg, out: Path, what: str, enc, meta: dict | None = None) -> None:
    """Fit ``cfg`` on ``sources`` into ``out``, evaluate ``--episodes`` per task, write ``eval.json``."""
    from ..baselines.pipeline import Evaluation, train_and_evaluate

    tasks = [d.config["task"] for d, _, _ in sources]
    seeds = tuple(range(args.eval_seed, args.eval_seed + args.episodes))
    overrides = {"perturbation": args.perturbation}
    evaluations = [Evaluation(t, seeds, args.perturbation or "clean", overrides) for t in tasks] if seeds else []
    result = train_and_evaluate(
        sources,
        cfg,
        out,
        evaluations,
        encoder=enc,
        device=args.device,
        num_envs=args.num_envs,
        meta=meta,
        observer=_Printer(what, out),
    )
    if evaluations:
        per_task = {
            t: [r.__dict__ for r in result.records[(t, e.condition)]] for t, e in zip(tasks, evaluations, strict=True)
        }
        (out / "eval.json").write_text(json.dumps(per_task[tasks[0]] if len(tasks) == 1 else per_task, indent=1))


def _train(args: argparse.Namespace) -> None:
    from .. import encoders
    from ..baselines import TrainConfig
    from ..baselines.heads import needs_tokens
    from ..data import extract_features
    from ..envs.tasks import get_task

    temporal = "te" if args.te else args.temporal
    if args.head == "ct":
        return _train_transformer(args, temporal)
    horizon = get_task(args.task).horizon
    cfg = TrainConfig(
        head=args.head,
        temporal=temporal,
        loss=args.loss,
        n_batches=args.batches,
        seed=args.seed,
        horizon=horizon,
        batch_size=args.batch_size or TrainConfig.batch_size,
        lr=args.lr,
    )
    cfg.validate()
    demos = demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    cache = extract_features(demos, enc, tokens=needs_tokens(args.head), progress=say)
    out = Path(args.out or f"runs/{demos.config['task']}-{args.pvr}-{args.head}-{temporal}-s{args.seed}")
    _run(args, [(demos, cache, horizon)], cfg, out, f"{args.head} ({temporal})", enc, {"demos": str(demos.folder)})
    return None


def _train_transformer(args: argparse.Namespace, temporal: str) -> None:
    """``pvr-gym train --head ct --task A,B``: one causal transformer over several tasks' demos."""
    from .. import encoders
    from ..baselines.transformer import CTConfig
    from ..data import extract_features
    from ..envs.tasks import get_task

    if temporal not in ("none", "te"):
        raise ValueError(f"the causal transformer takes --temporal none or te, got {temporal!r}")
    tasks = [get_task(t).display_name for t in args.task.split(",")]
    cfg = CTConfig(
        temporal=temporal,
        n_batches=args.batches,
        batch_size=args.batch_size or CTConfig.batch_size,
        lr=args.lr,
        seed=args.seed,
    )
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    sources = []
    for task in tasks:
        demos = demo_set(args, task)
        sources.append((demos, extract_features(demos, enc, tokens=False, progress=say), get_task(task).horizon))
    out = Path(args.out or f"runs/ct-{'-'.join(tasks)}-{args.pvr}-{temporal}-s{args.seed}")
    _run(args, sources, cfg, out, f"ct ({temporal}) of {len(tasks)} task(s)", enc)


def register(sub) -> None:
    """Add ``train`` to the ``pvr-gym`` subparsers."""
    from ..baselines import HEADS, TrainConfig
    from ..baselines.bc import LOSSES

    tr = sub.add_parser("train", help="BC on cached features (imitation), save with its curves, evaluate in the env")
    add_demo_args(tr)
    add_encoder_args(tr)
    tr.add_argument(
        "--head",
        default=TrainConfig.head,
        choices=(*HEADS, "ct"),
        help="policy head, or ct (the causal transformer; --task A,B,... trains one model over several tasks)",
    )
    tr.add_argument("--te", action="store_true", help="add the temporal encoding (same as --temporal te)")
    tr.add_argument("--temporal", default=TrainConfig.temporal, choices=TEMPORAL_MODES)
    tr.add_argument(
        "--loss",
        default=TrainConfig.loss,
        choices=tuple(LOSSES),
        help="mse (the paper's L2) or nll (imitation's default)",
    )
    tr.add_argument("--batches", type=bounded(int, 1, 10_000_000), default=TrainConfig.n_batches)
    tr.add_argument(
        "--batch-size", type=bounded(int, 1, 1 << 20), default=None, help="default: 256 (BC), 64 windows (ct)"
    )
    tr.add_argument("--lr", type=bounded(float, 1e-12, 10.0), default=TrainConfig.lr)
    tr.add_argument("--seed", type=SEED, default=TrainConfig.seed)
    tr.add_argument(
        "--out", type=folder, default=None, help="policy folder (default runs/<task>-<pvr>-<head>-<temporal>-s<seed>)"
    )
    tr.add_argument(
        "--episodes", type=bounded(int, 0, 100_000), default=10, help="evaluation episodes after training (0: none)"
    )
    tr.add_argument("--eval-seed", type=SEED, default=0, help="first evaluation reset seed (demos use >= 1e6)")
    tr.add_argument("--num-envs", type=NUM_ENVS, default=2)
    tr.add_argument("--perturbation", default=None, help="evaluate in perturbed scenes, e.g. texture")
    tr.set_defaults(func=_train)
