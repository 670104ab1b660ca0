"""``pvr-gym train``: BC or the causal transformer on cached features, saved with its curves, then evaluated.

The handler only builds the library's configs (:class:`~pvr_gym.baselines.TrainConfig`,
:class:`~pvr_gym.baselines.transformer.CTConfig`, whose fields give the defaults) and calls
:func:`~pvr_gym.baselines.fit.fit_bc` / :func:`~pvr_gym.baselines.fit.fit_transformer`, the fit the
benchmark's jobs call too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pvr_gym.env.config import TEMPORAL_MODES, PVREnvConfig

from ._common import NUM_ENVS, add_demo_args, add_encoder_args, bounded, demo_set, say


def _evaluate(policy, env_cfgs: dict[str, PVREnvConfig], args: argparse.Namespace, out: Path, single: bool) -> None:
    from ..baselines import evaluate

    seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
    results = {}
    for task, env_cfg in env_cfgs.items():
        records, secs = evaluate(
            policy(), env_cfg.replace(perturbation=args.perturbation), seeds, num_envs=args.num_envs
        )
        results[task] = [r.__dict__ for r in records]
        print(
            f"evaluated {task}: {len(records)} episodes (seeds {seeds[0]}..{seeds[-1]}) in {secs:.1f} s: "
            f"success {np.mean([r.success for r in records]):.0%}"
        )
    (out / "eval.json").write_text(json.dumps(next(iter(results.values())) if single else results, indent=1))


def _env_options(args: argparse.Namespace, demos, runtime: str) -> dict:
    """The env options a policy trained on ``demos`` is evaluated with: the demos' camera, size and profile."""
    return dict(
        pvr=args.pvr,
        device=args.device,
        runtime=runtime,
        camera=demos.config["camera"],
        image_size=demos.config["image_size"],
        render_profile=demos.config["render_profile"],
    )


def _train(args: argparse.Namespace) -> None:
    from .. import encoders
    from ..baselines import TrainConfig
    from ..baselines.fit import fit_bc
    from ..baselines.heads import needs_tokens
    from ..data import extract_features
    from ..envs.tasks import get_task

    temporal = "te" if args.te else args.temporal
    if args.head == "ct":
        return _train_transformer(args, temporal)
    cfg = TrainConfig(
        head=args.head,
        temporal=temporal,
        loss=args.loss,
        n_batches=args.batches,
        seed=args.seed,
        horizon=get_task(args.task).horizon,
        batch_size=args.batch_size or TrainConfig.batch_size,
        lr=args.lr,
    )
    cfg.validate()
    demos = demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    cache = extract_features(demos, enc, tokens=needs_tokens(args.head), progress=say)
    out = Path(args.out or f"runs/{demos.config['task']}-{args.pvr}-{args.head}-{temporal}-s{args.seed}")
    env_cfg = cfg.env_config(task=args.task, **_env_options(args, demos, enc.runtime))
    policy, stats = fit_bc(demos, cache, cfg, out, env_cfg, device=args.device, meta={"demos": str(demos.folder)})
    print(
        f"trained {args.head} ({temporal}) on {stats['transitions']} transitions, {stats['batches']} batches "
        f"in {stats['train_seconds']:.1f} s; loss {stats['loss_first']:.4f} -> {stats['loss_last']:.4f}; saved {out}"
    )
    if args.episodes:
        _evaluate(lambda: policy, {args.task: env_cfg}, args, out, single=True)


def _train_transformer(args: argparse.Namespace, temporal: str) -> None:
    """``pvr-gym train --head ct --task A,B``: one causal transformer over several tasks' demos."""
    from .. import encoders
    from ..baselines.fit import fit_transformer
    from ..baselines.transformer import ChunkingAgent, CTConfig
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
    sources, env_cfgs = [], {}
    for task in tasks:
        demos = demo_set(args, task)
        sources.append((demos, extract_features(demos, enc, tokens=False, progress=say), get_task(task).horizon))
        env_cfgs[task] = cfg.env_config(
            task=task, horizon=get_task(task).horizon, **_env_options(args, demos, enc.runtime)
        )
    out = Path(args.out or f"runs/ct-{'-'.join(tasks)}-{args.pvr}-{temporal}-s{args.seed}")
    envs = {t: c.to_dict() for t, c in env_cfgs.items()}
    model, stats = fit_transformer(sources, cfg, out, {"tasks": tasks, "envs": envs})
    val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
    print(
        f"trained ct ({temporal}) on {stats['windows']} windows of {len(tasks)} task(s), {stats['batches']} batches "
        f"in {stats['train_seconds']:.1f} s; train MSE {stats['train_loss']:.4f}, val {val}; saved {out}"
    )
    if args.episodes:
        _evaluate(lambda: ChunkingAgent(model), env_cfgs, args, out, single=False)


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
    tr.add_argument("--seed", type=int, default=TrainConfig.seed)
    tr.add_argument("--out", default=None, help="policy folder (default runs/<task>-<pvr>-<head>-<temporal>-s<seed>)")
    tr.add_argument(
        "--episodes", type=bounded(int, 0, 100_000), default=10, help="evaluation episodes after training (0: none)"
    )
    tr.add_argument("--eval-seed", type=int, default=0, help="first evaluation reset seed (demos use >= 1e6)")
    tr.add_argument("--num-envs", type=NUM_ENVS, default=2)
    tr.add_argument("--perturbation", default=None, help="evaluate in perturbed scenes, e.g. texture")
    tr.set_defaults(func=_train)
