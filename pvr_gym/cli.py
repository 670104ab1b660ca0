"""The ``pvr-gym`` command line.

Examples::

    pvr-gym bench                      # the main job: the quick suite on the offline default PVR
    pvr-gym bench --suite paper --pvr dinov2-vitb14 --device cuda
    pvr-gym report results/quick-efficientnet-lite2
    pvr-gym demo                       # scripted expert in PVR-BinPicking-TE-v0 + throughput table
    pvr-gym throughput --num-envs 4 --render-profile fast
    pvr-gym envs                       # the registered env ids
    pvr-gym gallery --task all --perturbation all --out gallery.png
    pvr-gym pvr list                   # the PVR zoo and whether weights are present
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from .defaults import DEFAULT_PVR, DEFAULT_RENDER_PROFILE


def _add_throughput_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="BinPicking", help="task display or MetaWorld name")
    p.add_argument("--pvr", default=DEFAULT_PVR, help="encoder name (see `pvr-gym pvr list`)")
    p.add_argument("--num-envs", type=int, default=4, help="sub-envs in the vector env")
    p.add_argument("--seconds", type=float, default=4.0, help="seconds per measured row")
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
        type=float,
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
    from .throughput import format_table, measure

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


_UNSAFE_PICKLE_HELP = (
    "fully unpickle an unverified checkpoint that holds more than tensors (runs any code it contains: "
    "only for files you trust); its hash is then pinned"
)


def _pvr_list(args: argparse.Namespace) -> None:
    from . import encoders

    print("| name | paper name | family | global dim | token dim | frames | weights here | licence |")
    print("|---|---|---|---:|---:|---:|:---:|---|")
    for s in encoders.list():
        present = "random" if s.random_weights else ("yes" if encoders.weights_available(s.name) else "no")
        print(
            f"| {s.name} | {s.paper_name or '-'} | {s.family} | {s.global_dim} | {s.token_dim} | {s.frames} "
            f"| {present} | {s.license} |"
        )


def _pvr_sources(args: argparse.Namespace) -> None:
    from . import encoders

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
    from .encoders import download_weights

    path, digest, status = download_weights(args.name, allow_unsafe_pickle=args.allow_unsafe_pickle)
    print(f"{args.name}: {path} (sha256 {digest}, {status})")


def _pvr_import(args: argparse.Namespace) -> None:
    from .encoders import import_weights

    path, digest, status = import_weights(args.name, args.file, allow_unsafe_pickle=args.allow_unsafe_pickle)
    print(f"{args.name}: imported {args.file} -> {path} (sha256 {digest}, {status})")


def _pvr_bench(args: argparse.Namespace) -> None:
    from .encoders.bench import bench, format_rows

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


def _say(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def _demo_set(args: argparse.Namespace):
    from .data import collect_demos

    return collect_demos(
        args.task, n=args.n, camera=args.camera, image_size=args.size, render_profile=args.render_profile,
        stop=args.stop, root=args.root, progress=_say, workers=getattr(args, "workers", None),
    )  # fmt: skip


def _demos_collect(args: argparse.Namespace) -> None:
    import time

    start = time.perf_counter()
    demos = _demo_set(args)
    steps = [e["steps"] for e in demos.manifest["episodes"]]
    print(
        f"{demos.folder}: {len(demos)} successful demos ({demos.manifest.get('dropped', 0)} expert failures dropped), "
        f"{sum(steps)} steps, mean length {np.mean(steps):.0f}, in {time.perf_counter() - start:.1f} s"
    )


def _features_extract(args: argparse.Namespace) -> None:
    import time

    from . import encoders
    from .data import extract_features
    from .data.features import find_cache

    demos = _demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, dtype=args.dtype, runtime=args.runtime)
    cached = find_cache(demos, enc, args.tokens)
    if cached is not None:
        print(f"{cached.folder}: reused ({cached.index['frames']} frames, verified; built at "
              f"{cached.index['extract_img_per_s']:.1f} img/s)")  # fmt: skip
        return
    frames = demos.episode(0)["frames"][: args.batch]
    enc(frames, tokens=args.tokens)  # the encoder alone on the same frames and batch size, for comparison
    t0, n = time.perf_counter(), 0
    while time.perf_counter() - t0 < 3:
        enc(frames, tokens=args.tokens)
        n += len(frames)
    alone = n / (time.perf_counter() - t0)
    cache = extract_features(demos, enc, tokens=args.tokens, batch=args.batch, progress=_say)
    idx = cache.index
    tokens = None if cache.tokens is None else cache.tokens.shape
    print(f"{cache.folder}: {idx['frames']} frames, global {cache.global_.shape}, tokens {tokens}")
    print(
        f"extraction {idx['extract_img_per_s']:.1f} img/s vs encoder alone {alone:.1f} img/s "
        f"({idx['extract_img_per_s'] / alone:.0%}; target >= 90%)"
    )


def _train(args: argparse.Namespace) -> None:
    import json

    from . import encoders
    from .baselines import TrainConfig, evaluate, save_policy, train_bc
    from .baselines.heads import needs_tokens
    from .data import extract_features
    from .envs.tasks import get_task

    temporal = "te" if args.te else args.temporal
    if args.head == "ct":
        return _train_transformer(args, temporal)
    horizon = get_task(args.task).horizon
    cfg = TrainConfig(head=args.head, temporal=temporal, loss=args.loss, n_batches=args.batches, seed=args.seed,
                      horizon=horizon, batch_size=args.batch_size or 256, lr=args.lr)  # fmt: skip
    cfg.validate()
    demos = _demo_set(args)
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    cache = extract_features(demos, enc, tokens=needs_tokens(args.head), progress=_say)
    policy, stats = train_bc(demos, cache, cfg)
    out = Path(args.out or f"runs/{demos.config['task']}-{args.pvr}-{args.head}-{temporal}-s{args.seed}")
    env_cfg = cfg.env_config(task=args.task, pvr=args.pvr, device=args.device, runtime=enc.runtime, camera=demos.config["camera"],
                             image_size=demos.config["image_size"], render_profile=demos.config["render_profile"])  # fmt: skip
    save_policy(out, policy, cfg, {"env": env_cfg.to_dict(), "stats": stats, "demos": str(demos.folder)})
    print(f"trained {args.head} ({temporal}) on {stats['transitions']} transitions, {stats['batches']} batches "
          f"in {stats['train_seconds']:.1f} s; loss {stats['loss_first']:.4f} -> {stats['loss_last']:.4f}; saved {out}")  # fmt: skip
    if args.episodes:
        seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
        records, secs = evaluate(policy, env_cfg.replace(perturbation=args.perturbation), seeds, num_envs=args.num_envs)
        rate = np.mean([r.success for r in records])
        print(f"evaluated {len(records)} episodes (seeds {seeds[0]}..{seeds[-1]}) in {secs:.1f} s: success {rate:.0%}")
        (out / "eval.json").write_text(json.dumps([r.__dict__ for r in records], indent=1))


def _train_transformer(args: argparse.Namespace, temporal: str) -> None:
    """``pvr-gym train --head ct --task A,B``: one causal transformer over several tasks' demos."""
    import json

    from . import encoders
    from .baselines import evaluate
    from .baselines.transformer import ChunkingAgent, CTConfig, save_transformer, train_transformer
    from .data import extract_features
    from .envs.tasks import get_task

    if temporal not in ("none", "te"):
        raise ValueError(f"the causal transformer takes --temporal none or te, got {temporal!r}")
    tasks = [get_task(t).display_name for t in args.task.split(",")]
    cfg = CTConfig(
        temporal=temporal, n_batches=args.batches, batch_size=args.batch_size or 64, lr=args.lr, seed=args.seed
    )
    enc = encoders.load(args.pvr, device=args.device, runtime=args.runtime)
    sources, options = [], {}
    for task in tasks:
        demos = _demo_set(argparse.Namespace(**{**vars(args), "task": task}))
        sources.append((demos, extract_features(demos, enc, tokens=False, progress=_say), get_task(task).horizon))
        options[task] = dict(task=task, pvr=args.pvr, device=args.device, runtime=enc.runtime, camera=demos.config["camera"],
                             image_size=demos.config["image_size"], render_profile=demos.config["render_profile"],
                             horizon=get_task(task).horizon)  # fmt: skip
    model, stats = train_transformer(sources, cfg)
    out = Path(args.out or f"runs/ct-{'-'.join(tasks)}-{args.pvr}-{temporal}-s{args.seed}")
    envs = {t: model.cfg.env_config(**o).to_dict() for t, o in options.items()}
    save_transformer(out, model, {"stats": stats, "tasks": tasks, "envs": envs})
    val = "-" if stats["val_loss"] is None else f"{stats['val_loss']:.4f}"
    print(f"trained ct ({temporal}) on {stats['windows']} windows of {len(tasks)} task(s), {stats['batches']} batches "
          f"in {stats['train_seconds']:.1f} s; train MSE {stats['train_loss']:.4f}, val {val}; saved {out}")  # fmt: skip
    if args.episodes:
        seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
        results = {}
        for task, o in options.items():
            env_cfg = model.cfg.env_config(**o).replace(perturbation=args.perturbation)
            records, secs = evaluate(ChunkingAgent(model), env_cfg, seeds, num_envs=args.num_envs)
            results[task] = [r.__dict__ for r in records]
            print(
                f"{task}: {len(records)} episodes in {secs:.1f} s, success {np.mean([r.success for r in records]):.0%}"
            )
        (out / "eval.json").write_text(json.dumps(results, indent=1))


def _bench(args: argparse.Namespace) -> None:
    from .bench import get_suite, plots, run_suite, tables

    suite = get_suite(args.suite)
    out = Path(args.out or f"results/{suite.name}-{args.pvr}")
    print(f"suite {suite.name} v{suite.version} ({suite.hash[:12]}): {suite.description}", flush=True)
    print(
        f"  {len(suite.tasks)} task(s), {len(suite.methods)} method(s), {len(suite.seeds)} seed(s), "
        f"{len(suite.conditions)} condition(s), {suite.episodes} episodes each; PVR {args.pvr}; results in {out}",
        flush=True,
    )
    summary = run_suite(
        suite, out, pvr=args.pvr, device=args.device, ray_address=args.ray, progress=_say, dtype=args.dtype,
        runtime=args.runtime,
        tasks=_csv(args.tasks), methods=_csv(args.methods), seeds=_csv(args.seeds, int, "--seeds"),
    )  # fmt: skip
    print(tables(summary))
    runs = json.loads((out / "timings.json").read_text())["runs"]
    stages = {k: v for k, v in runs[-1].items() if k != "inference_ms_per_step"}
    print("\nwall time per stage (this run): " + ", ".join(f"{k} {v:.0f} s" for k, v in stages.items()))
    for path in plots(summary, out):
        print(f"wrote {path}")
    print(f"wrote {out / 'summary.json'}")
    if args.check:
        from .bench.reference import compare, find_reference

        ref_path = Path(args.reference) if args.reference else find_reference(suite.name, suite.hash, args.pvr)
        report = compare(summary["records"], json.loads(ref_path.read_text())["records"])
        print(f"\ncompared with {ref_path}:\n{report.format()}")
        if report.verdict in ("different", "incomplete"):
            raise RuntimeError(f"this install does not reproduce {ref_path.name} ({report.verdict})")


def _doctor(args: argparse.Namespace) -> int:
    from .doctor import exit_code, format_checks, run_checks

    checks = run_checks(
        render_profiles=tuple(p.strip() for p in args.render_profiles.split(",") if p.strip()),
        verify_weights=not args.no_verify,
        progress=lambda m: print(f"  checking {m} ...", file=sys.stderr, flush=True),
    )
    print(format_checks(checks))
    if args.json:
        Path(args.json).write_text(json.dumps([c.__dict__ for c in checks], indent=1))
    return exit_code(checks)


def _probe(args: argparse.Namespace) -> None:
    from .probe import format_table, run_probe

    pvrs = _csv(args.pvr)
    result = run_probe(
        args.task, pvrs, demos=args.demos, out=args.out, render_profile=args.render_profile,
        image_size=args.image_size, device=args.device, held_out=args.held_out, k=args.k, progress=_say,
    )  # fmt: skip
    print(f"{result['task']}: {result['demos']} demos, scores on held-out episodes")
    print(format_table(result["scores"]))
    print(f"wrote {Path(args.out) / 'probe.json'} and {Path(args.out) / 'pca.png'}")
    if args.success:
        from . import probe_success

        rows = probe_success.join(result, [json.loads(Path(p).read_text()) for p in args.success])
        print("\n" + probe_success.format_table(rows, result["task"]))
        print(f"wrote {probe_success.plot(rows, Path(args.out) / 'probe_vs_success.png', result['task'])}")


def _attention(args: argparse.Namespace) -> None:
    from .attention import attention_maps, plot_strip

    options = {"image_size": args.image_size} if args.image_size else {}
    rollouts = attention_maps(args.policy, args.task, args.episode_seed, args.perturbation, args.frames, **options)
    title = f"{args.task}, start {args.episode_seed}: AFA attention per head ({Path(args.policy).name})"
    path = plot_strip(rollouts, args.out, title)
    for r in rollouts:
        print(f"{r.condition}: steps {r.steps}, {'success' if r.success else 'no success'}")
    print(f"wrote {path}")


def _csv(text: str | None, kind=str, option: str = ""):
    if text is None:
        return None
    try:
        return [kind(x.strip()) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{option} takes comma-separated integers, got {text!r}") from None


def _report(args: argparse.Namespace) -> None:
    from .bench.report import report_folders

    text, paths = report_folders(args.folders)
    print(text)
    for path in paths:
        print(f"wrote {path}")


def _lb_validate(args: argparse.Namespace) -> None:
    from .leaderboard import SubmissionError, validate

    bad = 0
    for path in args.files:
        problems = validate(path)
        if problems:
            bad += 1
            print(SubmissionError(path, problems), file=sys.stderr)
        else:
            print(f"{path}: valid")
    if bad:
        raise ValueError(f"{bad} of {len(args.files)} submission(s) refused")


def _lb_submit(args: argparse.Namespace) -> None:
    from .leaderboard import submit

    print(f"submitted: {submit(args.file)}; now run `pvr-gym leaderboard build`")


def _lb_verify(args: argparse.Namespace) -> int:
    from .bench.verify import EXIT_CODES, VerificationRefused, record, verify

    try:
        v = verify(
            args.file, jobs=args.jobs, episodes=args.episodes, seed=args.seed, workdir=args.workdir, progress=_say
        )
    except VerificationRefused as exc:
        print(f"pvr-gym: cannot verify: {exc}", file=sys.stderr)
        return 2
    print(v.format())
    if not args.no_record:
        print(f"recorded in {record(v)}; run `pvr-gym leaderboard build` to show it on the board")
    return EXIT_CODES[v.verdict]


def _lb_build(args: argparse.Namespace) -> None:
    from .leaderboard import build

    for path in build(check=args.check):
        print(f"{'up to date' if args.check else 'wrote'}: {path}")


def _add_demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="BinPicking")
    p.add_argument("--n", type=int, default=25, help="successful demos")
    p.add_argument("--camera", default=None)
    p.add_argument("--size", type=int, default=None, help="image size (default: the task table's)")
    p.add_argument("--render-profile", default=DEFAULT_RENDER_PROFILE)
    p.add_argument("--stop", default="success", help="success (end at first success) or horizon")
    p.add_argument("--root", default=None, help="demo root (default $PVR_GYM_HOME/demos)")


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
    gal.add_argument("--render-profile", default=DEFAULT_RENDER_PROFILE)
    gal.set_defaults(func=_gallery)

    demos = sub.add_parser("demos", help="scripted-expert demonstrations")
    demos_sub = demos.add_subparsers(dest="demos_command", required=True)
    dc = demos_sub.add_parser("collect", help="collect (or complete) successful demos; resumable")
    _add_demo_args(dc)
    dc.add_argument("--workers", type=int, default=None, help="render processes (default: one per CPU core, at most 4)")
    dc.set_defaults(func=_demos_collect)

    feats = sub.add_parser("features", help="the feature cache")
    feats_sub = feats.add_subparsers(dest="features_command", required=True)
    fe = feats_sub.add_parser("extract", help="encode a demo set once (cached, verified)")
    _add_demo_args(fe)
    fe.add_argument("--pvr", default=DEFAULT_PVR)
    fe.add_argument("--tokens", action="store_true", help="also cache local tokens")
    fe.add_argument("--device", default="cpu")
    fe.add_argument("--dtype", default="fp32")
    fe.add_argument("--runtime", default="auto", choices=("auto", "torch", "onnx"), help="encoder backbone runtime")
    fe.add_argument("--batch", type=int, default=32)
    fe.set_defaults(func=_features_extract)

    tr = sub.add_parser("train", help="BC on cached features (imitation), save, and evaluate in the env")
    _add_demo_args(tr)
    tr.add_argument("--pvr", default=DEFAULT_PVR)
    tr.add_argument("--head", default="global",
                    help="global, afa, spatial-softmax, tokenlearner, or ct (the causal transformer; --task A,B,... "
                         "trains one model over several tasks)")  # fmt: skip
    tr.add_argument("--te", action="store_true", help="add the temporal encoding (same as --temporal te)")
    tr.add_argument("--temporal", default="none", help="none, te, flare or stack")
    tr.add_argument("--loss", default="mse", help="mse (the paper's L2) or nll (imitation's default)")
    tr.add_argument("--batches", type=int, default=2000)
    tr.add_argument("--batch-size", type=int, default=None, help="default: 256 (BC), 64 windows (ct)")
    tr.add_argument("--lr", type=float, default=1e-4)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--device", default="cpu")
    tr.add_argument("--runtime", default="auto", choices=("auto", "torch", "onnx"), help="encoder backbone runtime")
    tr.add_argument("--out", default=None)
    tr.add_argument("--episodes", type=int, default=10, help="evaluation episodes after training (0: none)")
    tr.add_argument("--eval-seed", type=int, default=0, help="first evaluation reset seed (demos use >= 1e6)")
    tr.add_argument("--num-envs", type=int, default=2)
    tr.add_argument("--perturbation", default=None, help="evaluate in perturbed scenes, e.g. texture")
    tr.set_defaults(func=_train)

    bench = sub.add_parser("bench", help="run a benchmark suite (resumable) and print results with CIs")
    bench.add_argument("--suite", default="quick", help="smoke, quick, standard, robustness, paper, ct or video")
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

    pr = sub.add_parser("probe", help="temporal entanglement of PVRs on expert demos (no policy training)")
    pr.add_argument("--task", default="BinPicking")
    pr.add_argument("--pvr", default=DEFAULT_PVR, help="one or more PVRs, comma-separated")
    pr.add_argument("--demos", type=int, default=25, help="expert demos (the last 20%% are held out)")
    pr.add_argument("--held-out", type=int, default=None, help="held-out episodes (default 20%% of --demos)")
    pr.add_argument("--k", type=int, default=5, help="neighbours for the k-NN action estimate")
    pr.add_argument("--render-profile", default="fast")
    pr.add_argument("--image-size", type=int, default=None, help="default: the task table's")
    pr.add_argument("--device", default="cpu")
    pr.add_argument("--out", default="probe")
    pr.add_argument(
        "--success",
        nargs="+",
        default=None,
        metavar="FILE",
        help="submissions or summary.json files (one suite version): the probe beside success and TE gain",
    )
    pr.set_defaults(func=_probe)

    at = sub.add_parser("attention", help="PNG strip of an AFA policy's attention, clean next to perturbed")
    at.add_argument("--policy", required=True, help="a saved policy folder (policy.json + policy.pt), afa head")
    at.add_argument("--task", default="BinPicking")
    at.add_argument("--episode-seed", type=int, default=0)
    at.add_argument("--perturbation", default=None, help="e.g. texture: a second row group in that scene")
    at.add_argument("--frames", type=int, default=6, help="evenly spaced steps to show")
    at.add_argument("--image-size", type=int, default=None, help="default: the policy's env")
    at.add_argument("--out", default="attention.png")
    at.set_defaults(func=_attention)

    doc = sub.add_parser("doctor", help="GL backend, render speed, torch / accelerator, PVR weights; remedies")
    doc.add_argument("--render-profiles", default="fast,benchmark", help="profiles to time (comma-separated)")
    doc.add_argument("--no-verify", action="store_true", help="do not hash weights files other than the default's")
    doc.add_argument("--json", default=None, help="also write the checks to this JSON file")
    doc.set_defaults(func=_doctor)

    rep = sub.add_parser(
        "report", help="tables and plots from a results folder; with several, paired PVR differences too"
    )
    rep.add_argument("folders", nargs="+", metavar="folder", help="results folders (one per PVR to compare)")
    rep.set_defaults(func=_report)

    lb = sub.add_parser("leaderboard", help="validate, submit and build the leaderboard")
    lb_sub = lb.add_subparsers(dest="lb_command", required=True)
    v = lb_sub.add_parser("validate", help="schema, recomputed aggregates, protocol coverage, provenance")
    v.add_argument("files", nargs="+")
    v.set_defaults(func=_lb_validate)
    sbm = lb_sub.add_parser("submit", help="validate and copy into leaderboard/submissions/")
    sbm.add_argument("file")
    sbm.set_defaults(func=_lb_submit)
    ver = lb_sub.add_parser(
        "verify",
        help="rerun a random sample of a submission's jobs and episodes and compare (exit 0 identical, "
        "3 within tolerance, 1 refuted, 2 cannot verify)",
    )
    ver.add_argument("file", help="a submission (leaderboard/submissions/*.json or a summary.json)")
    ver.add_argument("--jobs", type=int, default=1, help="(task, method, seed) jobs to draw (default 1)")
    ver.add_argument(
        "--episodes", type=int, default=4, help="episode seeds per drawn job, in every condition (default 4)"
    )
    ver.add_argument("--seed", type=int, default=None, help="the verifier's seed (default: random, printed)")
    ver.add_argument("--workdir", default=None, help="results folder of the rerun (default $PVR_GYM_HOME/verify/...)")
    ver.add_argument("--no-record", action="store_true", help="do not add the outcome to leaderboard/verifications/")
    ver.set_defaults(func=_lb_verify)
    b = lb_sub.add_parser("build", help="write leaderboard/README.md and index.html")
    b.add_argument("--check", action="store_true", help="only check that the built board is up to date")
    b.set_defaults(func=_lb_build)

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
    dl.add_argument("--allow-unsafe-pickle", action="store_true", help=_UNSAFE_PICKLE_HELP)
    dl.set_defaults(func=_pvr_download)
    imp = pvr_sub.add_parser("import", help="register a weights file you already have (verified, then copied)")
    imp.add_argument("name")
    imp.add_argument("file")
    imp.add_argument("--allow-unsafe-pickle", action="store_true", help=_UNSAFE_PICKLE_HELP)
    imp.set_defaults(func=_pvr_import)
    bn = pvr_sub.add_parser("bench", help="img/s at batch 1 and N, fp32 / bf16, vs a plain forward")
    bn.add_argument("names", nargs="+")
    bn.add_argument("--batch", type=int, default=8)
    bn.add_argument("--dtypes", default="fp32,bf16")
    bn.add_argument("--seconds", type=float, default=3.0)
    bn.add_argument("--device", default="cpu")
    bn.set_defaults(func=_pvr_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
    except (ValueError, TypeError, FileNotFoundError, KeyError, ImportError, RuntimeError) as exc:
        # Bad input: say what was wrong and what is valid, without a traceback (PVR_GYM_DEBUG=1 shows it).
        if os.environ.get("PVR_GYM_DEBUG"):
            raise
        print(f"pvr-gym: error: {exc}", file=sys.stderr)
        return 2
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
