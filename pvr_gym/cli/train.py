"""``pvr-gym train``: BC or the causal transformer on cached features, saved with its curves, then evaluated.

Its options are generated from the library's configs (:class:`~pvr_gym.baselines.TrainConfig`,
:class:`~pvr_gym.baselines.transformer.CTConfig`: every field is a flag, its help the field's docstring
line, its default the config's; :mod:`~pvr_gym.cli.config_flags`); the handler builds them and calls
:func:`~pvr_gym.baselines.pipeline.train_and_evaluate`, the path the benchmark's jobs take too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pvr_gym.pvr_env.config import TEMPORAL_MODES

from ._common import NUM_ENVS, SEED, add_demo_args, add_encoder_args, bounded, demo_set, folder, say
from .config_flags import (
    add_config_file_flag,
    add_config_flags,
    add_signature_flags,
    config_from_args,
    given_fields,
    read_config_json,
)


def _printer(what: str, out: Path):
    """``pvr-gym train``'s lines: what was trained, then each task's evaluation (an Observer; built when the
    command runs, so the parser stays light to import)."""
    from ..baselines.pipeline import Observer

    class Printer(Observer):
        def trained(self, stats: dict) -> None:
            if "windows" in stats:  # the causal transformer
                val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
                print(
                    f"trained {what} on {stats['windows']} windows, {stats['batches']} batches in "
                    f"{stats['train_seconds']:.1f} s; train MSE {stats['train_loss']:.4f}, val {val}; saved {out}"
                )
            else:
                print(
                    f"trained {what} on {stats['transitions']} transitions, {stats['batches']} batches "
                    f"in {stats['train_seconds']:.1f} s; loss {stats['loss_first']:.4f} -> {stats['loss_last']:.4f}; "
                    f"saved {out}"
                )

        def evaluated(self, evaluation, records, seconds: float) -> None:
            seeds = evaluation.seeds
            print(
                f"evaluated {evaluation.task}: {len(records)} episodes (seeds {seeds[0]}..{seeds[-1]}) in "
                f"{seconds:.1f} s: success {np.mean([r.success for r in records]):.0%}"
            )

    return Printer()


def _run(args: argparse.Namespace, sources, cfg, out: Path, what: str, enc, meta: dict | None = None) -> None:
    """Fit ``cfg`` on ``sources`` into ``out``, evaluate ``--episodes`` per task, write ``eval.json``."""
    from ..baselines.pipeline import Evaluation, train_and_evaluate

    tasks = [d.config["task"] for d, _, _ in sources]
    seeds = tuple(range(args.eval_seed, args.eval_seed + args.episodes))
    overrides = given_fields(args, args.scene_flags)
    if overrides and not overrides.get("perturbation"):
        raise ValueError(f"{', '.join(args.scene_flags[k].option for k in overrides)} need --perturbation (a factor)")
    condition = "-".join(str(overrides[k]) for k in ("perturbation", "level") if k in overrides) or "clean"
    evaluations = [Evaluation(t, seeds, condition, overrides) for t in tasks] if seeds else []
    result = train_and_evaluate(
        sources,
        cfg,
        out,
        evaluations,
        encoder=enc,
        device=args.device,
        num_envs=args.num_envs,
        meta=meta,
        observer=_printer(what, out),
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

    from_file = _config_file(args)
    if from_file.get("kind") == "causal-transformer" and args.head in (None, "ct"):
        args.head = "ct"  # a transformer's policy.json
    if args.head == "ct":
        return _train_transformer(args)
    from_file = from_file.get(TrainConfig.config_section, from_file)
    head = args.head or from_file.get("head") or TrainConfig.head
    horizon = args.config_horizon or from_file.get("horizon") or get_task(args.task).horizon
    cfg = config_from_args(
        TrainConfig,
        args,
        args.config_flags,
        head=head,
        horizon=horizon,
        head_kwargs=_head_kwargs(args, head, from_file),
    )
    cfg.validate()
    demos = demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    cache = extract_features(demos, enc, tokens=needs_tokens(cfg.head), progress=say)
    out = Path(args.out or f"runs/{demos.config['task']}-{args.pvr}-{cfg.head}-{cfg.temporal}-s{cfg.seed}")
    what = f"{cfg.head} ({cfg.temporal})"
    _run(args, [(demos, cache, horizon)], cfg, out, what, enc, {"demos": str(demos.folder)})
    return None


def _config_file(args: argparse.Namespace) -> dict:
    """The ``--config`` file's JSON object (empty without one); its fields are checked when the config is built."""
    values = read_config_json(args.config) if args.config else {}
    return values if isinstance(values, dict) else {}


def _head_kwargs(args: argparse.Namespace, head: str, from_file: dict | None = None) -> dict:
    """``--head-kwargs`` (else the config file's, ``from_file``) with the head's own flags on top; a flag
    ``head`` does not take is refused, naming the heads that do."""
    kwargs = dict(args.config_head_kwargs or (from_file or {}).get("head_kwargs") or {})
    for name, value in given_fields(args, args.head_flags).items():
        flag = args.head_flags[name]
        if head not in flag.owners:
            raise ValueError(f"{flag.option} is an option of the {', '.join(flag.owners)} head, not of {head}")
        kwargs[name] = value
    return kwargs


def _train_transformer(args: argparse.Namespace) -> None:
    """``pvr-gym train --head ct --task A,B``: one causal transformer over several tasks' demos."""
    from .. import encoders
    from ..baselines.transformer import CTConfig
    from ..data import extract_features
    from ..envs.tasks import get_task

    given_heads = given_fields(args, args.head_flags)
    if given_heads or args.config_head_kwargs:
        raise ValueError("head options (--head-kwargs, --dropout, ...) are for BC heads, not the causal transformer")
    tasks = [get_task(t).display_name for t in args.task.split(",")]
    cfg = config_from_args(CTConfig, args, args.config_flags)
    cfg.validate()
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    sources = []
    for task in tasks:
        demos = demo_set(args, task)
        horizon = args.config_horizon or get_task(task).horizon
        sources.append((demos, extract_features(demos, enc, tokens=False, progress=say), horizon))
    out = Path(args.out or f"runs/ct-{'-'.join(tasks)}-{args.pvr}-{cfg.temporal}-s{cfg.seed}")
    _run(args, sources, cfg, out, f"ct ({cfg.temporal}) of {len(tasks)} task(s)", enc)


def _learner_name(cls: type) -> str:
    return getattr(cls, "learner", cls.__name__)


def register(sub) -> None:
    """Add ``train`` to the ``pvr-gym`` subparsers: its training options are generated from
    :class:`~pvr_gym.baselines.TrainConfig` and ``CTConfig`` (every field a flag), its head options from
    the heads' constructors, its evaluation-scene options from :class:`~pvr_gym.pvr_env.config.PVREnvConfig`."""
    from ..baselines import HEADS
    from ..baselines.bc import LOSSES, TrainConfig
    from ..baselines.transformer import CTConfig
    from ..encoders.base import TOKEN_LAYOUTS
    from ..envs.perturbations import MODES, SPLITS, VALID_LEVELS
    from ..pvr_env.config import PVREnvConfig
    from ..pvr_env.temporal import TE_MODES

    tr = sub.add_parser(
        "train",
        help="BC or the causal transformer on cached features, saved with its curves, evaluated in the env",
        description="Every training option is a field of TrainConfig (BC) or CTConfig (--head ct); "
        "--config FILE gives any of them as JSON (a saved policy.json is one), flags override it.",
    )
    add_demo_args(tr)
    add_encoder_args(tr)
    tr.add_argument(
        "--head",
        default=None,
        choices=(*HEADS, "ct"),
        help=f"policy head (BC; default: {TrainConfig.head}, or the --config file's), or ct: the causal transformer "
        "(--task A,B,... trains one model over several tasks)",
    )
    tr.add_argument(
        "--te",
        dest="config_temporal",
        action="store_const",
        const="te",
        help="add the temporal encoding (same as --temporal te)",
    )
    add_config_file_flag(tr)
    config_flags = add_config_flags(
        tr,
        [TrainConfig, CTConfig],
        title="training (TrainConfig for BC, CTConfig for ct)",
        skip=("head",),
        aliases={"n_batches": ["--batches"]},
        choices={"temporal": TEMPORAL_MODES, "loss": LOSSES, "te_mode": TE_MODES, "token_layout": TOKEN_LAYOUTS},
        owner=_learner_name,
        default_help={"horizon": "the task table's"},
    )
    head_flags = add_signature_flags(
        tr, {name: cls.__init__ for name, cls in HEADS.items()}, title="head options (into head_kwargs)"
    )
    tr.add_argument(
        "--out", type=folder, default=None, help="policy folder (default runs/<task>-<pvr>-<head>-<temporal>-s<seed>)"
    )
    ev = tr.add_argument_group("evaluation")
    ev.add_argument(
        "--episodes", type=bounded(int, 0, 100_000), default=10, help="evaluation episodes after training (0: none)"
    )
    ev.add_argument("--eval-seed", type=SEED, default=0, help="first evaluation reset seed (demos use >= 1e6)")
    ev.add_argument("--num-envs", type=NUM_ENVS, default=2)
    scene_flags = add_config_flags(
        tr,
        [PVREnvConfig],
        title="evaluation scene (PVREnvConfig's perturbation fields; default: clean)",
        only=("perturbation", "level", "split", "perturbation_mode", "perturbation_seed"),
        choices={"level": VALID_LEVELS, "split": SPLITS, "perturbation_mode": MODES},
    )
    # The flags travel in the namespace: each handler builds its configs from the flags it was given.
    tr.set_defaults(func=_train, config_flags=config_flags, head_flags=head_flags, scene_flags=scene_flags)
