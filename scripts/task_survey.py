"""Survey the paper's tasks: expert success and BC success at two demo counts (the quick suite's task choice).

For each task: the scripted expert's success rate on ``--expert-starts`` dev starts (physics only: no
frames are rendered, so it is cheap), the demo collector's keep rate (successes / attempts on the demo
seeds), then BC (``--method``, seed 0, the default recipe) trained on the first ``d`` demos for each
``d`` in ``--demos`` and evaluated on the suite's dev starts (never the reported test starts). The
largest demo count is collected once; smaller counts train on its first episodes, so they share the
feature cache. Rows are appended to ``--out`` as they finish; a rerun skips finished rows (resumable).

With several ``--pvrs`` every PVR is trained on the same demos and evaluated on the same dev starts (each
PVR's policy in an env that encodes with that PVR), and a second table gives, per task, every pair of
PVRs (paired over the starts, the bench's bootstrap; one training seed, so the interval covers the starts
only) with the pair's discordance q (the share of starts where exactly one of the two succeeds, what the
power formula needs): which tasks tell PVRs apart.

``--conditions`` evaluates the policies of ``--perturbed-pvrs`` (default: the first PVR) in perturbed
scenes too (``texture-3``, ``light-2``, ...: a factor at a calibrated level, the suites' naming), on the
same dev starts: do the calibrated severities grade on this task (off the floor, below clean)?

    .venv/bin/python scripts/task_survey.py --demos 10 25 --episodes 10 --out results/task-survey.json
    .venv/bin/python scripts/task_survey.py --tasks CoffeePull BoxClose --demos 25 --episodes 20 \
        --pvrs efficientnet-lite2 random-efficientnet-lite2 --out results/pvr-task-survey.json
    .venv/bin/python scripts/task_survey.py --tasks CoffeePull --demos 25 --episodes 12 \
        --pvrs efficientnet-lite2 mobilenet-v2 --conditions clean texture-3 light-2 --out results/rank-survey.json
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np


def expert_success(task: str, seeds: list[int]) -> tuple[float, float]:
    """The scripted expert's success rate on ``seeds`` without rendering; returns (rate, seconds)."""
    from metaworld.policies import ENV_POLICY_MAP

    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv
    from pvr_gym.envs.tasks import get_task

    class PhysicsOnly(MetaWorldPixelEnv):
        def _observe(self, state):  # skip the renderer: only the success flag matters here
            return {"image": None, "proprio": state[:4].astype(np.float32)}

    spec = get_task(task)
    env = PhysicsOnly(spec, camera="corner4", image_size=64, render_profile="fast")
    policy = ENV_POLICY_MAP[spec.env_name]()
    t0 = time.perf_counter()
    wins = 0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Constant.*may be too high")
        for seed in seeds:
            _, info = env.reset(seed=seed)
            for _ in range(env.horizon):
                _, _, _, truncated, info = env.step(np.clip(policy.get_action(info["state"]), -1, 1))
                if info["success"] > 0:
                    wins += 1
                    break
                if truncated:
                    break
    env.close()
    return wins / len(seeds), time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=None, help="default: the paper's 10 tasks")
    p.add_argument("--demos", nargs="+", type=int, default=[10, 25])
    p.add_argument("--episodes", type=int, default=10, help="dev starts per BC cell")
    p.add_argument("--expert-starts", type=int, default=50)
    p.add_argument("--method", default="global+te")
    p.add_argument("--pvrs", nargs="+", default=["efficientnet-lite2"], help="the first is the reference")
    p.add_argument("--render-profile", default="fast")
    p.add_argument("--image-size", type=int, default=224)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument(
        "--conditions", nargs="+", default=["clean"], help="clean and/or FACTOR-LEVEL (texture-3, light-2, ...)"
    )
    p.add_argument("--perturbed-pvrs", nargs="+", default=None, help="PVRs evaluated off clean (default: the first)")
    p.add_argument(
        "--no-ladder",
        action="store_true",
        help="with a PVR and its floor: skip the pool rule's extra cells (fewer demos, more dev starts)",
    )
    p.add_argument(
        "--pool-conditions",
        nargs="*",
        default=None,
        help="with a PVR and its floor: the perturbed conditions the default PVR is evaluated in on each pooled "
        "task (default: the pool rule's severity checks, task_pool.SEVERITY_CHECKS)",
    )
    p.add_argument("--out", default="results/task-survey.json")
    args = p.parse_args()

    from pvr_gym import encoders
    from pvr_gym.baselines import TrainConfig, evaluate, train_bc
    from pvr_gym.baselines.bc import fitting_batch_size
    from pvr_gym.bench.sweep_row import outcome_fields, outcome_text
    from pvr_gym.bench.task_pool import DEMO_LADDER, SEVERITY_CHECKS, next_survey_step, select_pool
    from pvr_gym.data import collect_demos, extract_features
    from pvr_gym.data.demos import DemoSet
    from pvr_gym.envs.tasks import PAPER_TASKS, get_task
    from pvr_gym.seeds import DEV_SEED_BASE

    tasks = args.tasks or [t.display_name for t in PAPER_TASKS]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = json.loads(out.read_text()) if out.exists() else []
    rows = _at_table_horizons(rows, out)
    done = {_key(r) for r in rows}

    def save(row: dict) -> None:
        rows.append(row)
        out.write_text(json.dumps(rows, indent=1))

    for name in args.pvrs:
        encoders.get_spec(name)  # an unknown name fails before any work
    conditions = [parse_condition(c) for c in args.conditions]
    perturbed_pvrs = args.perturbed_pvrs or args.pvrs[:1]
    head, _, temporal = args.method.partition("+")
    expert_seeds = [DEV_SEED_BASE + 100_000 + e for e in range(args.expert_starts)]
    # Every task's expert first (physics only, ~30 s a task): the pool's first filter is known early.
    for task in tasks:
        if (task, "expert", None, DEFAULT, "clean", 0) not in done:
            rate, secs = expert_success(task, expert_seeds)
            horizon = get_task(task).horizon
            save(
                dict(
                    task=task,
                    kind="expert",
                    demos=None,
                    success=rate,
                    starts=len(expert_seeds),
                    seconds=secs,
                    horizon=horizon,
                )
            )
            print(f"{task}: expert {rate:.0%} of {len(expert_seeds)} dev starts ({secs:.0f} s)", flush=True)
    adaptive = len(args.pvrs) > 1 and not args.no_ladder
    pool_conditions = SEVERITY_CHECKS if args.pool_conditions is None else tuple(args.pool_conditions)
    ladder = (max(args.demos), *(d for d in DEMO_LADDER if d < max(args.demos)))  # the pool rule's demo counts

    def next_cells(task: str) -> list[tuple]:
        """What the pool rule needs next on ``task`` (fewer demos, or more starts for the floor test, for the
        default PVR and its floor); once the task is in the pool, the default PVR in ``--pool-conditions``
        at the task's demo count (do the suite's severities grade here?)."""
        if not adaptive:
            return []
        step = next_survey_step(rows, task, args.pvrs[0], args.pvrs[1], ladder=ladder)
        if step is not None:
            print(f"{task}: the pool rule asks for {step}", flush=True)
            clean = parse_condition("clean")
            return [(step.demos, pvr, clean, step.first_start, step.starts) for pvr in args.pvrs[:2]]
        mine = [r for r in rows if r["task"] == task]
        pool = select_pool(mine, pvr=args.pvrs[0], floor_pvr=args.pvrs[1], ladder=ladder)
        if task not in pool.tasks:
            return []
        d, have = pool.demos[task], {_key(r) for r in mine}
        return [
            (d, args.pvrs[0], parse_condition(c), 0, args.episodes)
            for c in pool_conditions
            if (task, "bc", d, args.pvrs[0], c, 0) not in have
        ]

    for task in tasks:
        horizon = get_task(task).horizon
        todo = [
            (d, pvr, cond, 0, args.episodes)
            for pvr in args.pvrs
            for d in args.demos
            for cond in conditions
            if (cond[0] == "clean" or pvr in perturbed_pvrs) and (task, "bc", d, pvr, cond[0], 0) not in done
        ]
        if not todo:
            todo = next_cells(task)
        if not todo:
            continue
        t0 = time.perf_counter()
        full = collect_demos(
            task,
            n=max(args.demos),
            camera="corner4",
            image_size=args.image_size,
            render_profile=args.render_profile,
            horizon=horizon,
        )
        collect_s = time.perf_counter() - t0
        attempted = full.manifest["attempted"]
        keep_rate = sum(v == "kept" for v in attempted.values()) / len(attempted)
        caches: dict[str, tuple] = {}
        policies: dict[tuple[int, str], tuple] = {}

        while todo:
            for d, pvr, (condition, perturbation, level), first, n in todo:
                if pvr not in caches:
                    t0 = time.perf_counter()
                    caches[pvr] = (extract_features(full, encoders.load(pvr), tokens=False), time.perf_counter() - t0)
                cache, extract_s = caches[pvr]
                if d > len(full.manifest["episodes"]):
                    raise SystemExit(f"{task}: {d} demos asked for, {len(full.manifest['episodes'])} collected")
                demos = DemoSet(full.folder, {**full.manifest, "episodes": full.manifest["episodes"][:d]})
                # As a suite's job does: a batch no larger than the training demos' transitions (5 short demos
                # hold fewer than 256).
                batch = fitting_batch_size(demos, TrainConfig.batch_size, TrainConfig.val_fraction, seed=0)
                cfg = TrainConfig(head=head, temporal=temporal or "none", horizon=horizon, seed=0, batch_size=batch)
                if (d, pvr) not in policies:
                    policies[(d, pvr)] = (*train_bc(demos, cache, cfg), True)
                policy, stats, fresh = policies[(d, pvr)]
                policies[(d, pvr)] = (policy, stats, False)  # a policy's training is charged to its first row
                scene = {} if perturbation is None else dict(perturbation=perturbation, split="eval", level=level)
                env = cfg.env_config(
                    task=task, pvr=pvr, image_size=args.image_size, render_profile=args.render_profile, **scene
                )
                seeds = [DEV_SEED_BASE + e for e in range(first, first + n)]
                records, secs = evaluate(policy, env, seeds, num_envs=args.num_envs)
                succ = [bool(r.success) for r in records]
                save(
                    dict(
                        task=task,
                        kind="bc",
                        demos=d,
                        pvr=pvr,
                        horizon=horizon,
                        condition=condition,
                        method=args.method,
                        **outcome_fields(succ, stats),
                        episode_seeds=seeds,
                        **({"first_start": first} if first else {}),
                        steps=[int(r.steps) for r in records],
                        keep_rate=keep_rate,
                        attempts=len(attempted),
                        demo_steps=[e["steps"] for e in demos.manifest["episodes"]],
                        collect_s=collect_s,
                        extract_s=extract_s,
                        train_s=stats["train_seconds"] if fresh else 0.0,
                        eval_s=secs,
                    )
                )
                print(
                    f"{task} {d} demos {pvr} {args.method} {condition} starts {first}-{first + n - 1}: "
                    f"{outcome_text(succ, stats)}, keep rate {keep_rate:.0%}; collect {collect_s:.0f} s, extract "
                    f"{extract_s:.0f} s, train {stats['train_seconds'] if fresh else 0:.0f} s, eval {secs:.0f} s",
                    flush=True,
                )
                collect_s = 0.0  # charged once per task
                caches[pvr] = (cache, 0.0)  # and extraction once per PVR
            todo = next_cells(task)
    print_table(rows, tasks, args.demos)
    if len(args.pvrs) > 1:
        print_pvr_differences(rows, tasks, max(args.demos), args.pvrs)
    if len(conditions) > 1:
        print_conditions(rows, tasks, max(args.demos), perturbed_pvrs, [c[0] for c in conditions])
    if len(args.pvrs) > 1:  # the across-task suite's pool: the default PVR and its floor only
        from pvr_gym.bench.task_pool import format_pool, select_pool

        print("\n".join(format_pool(select_pool(rows, pvr=args.pvrs[0], floor_pvr=args.pvrs[1], ladder=ladder))))


def _at_table_horizons(rows: list[dict], out: Path) -> list[dict]:
    """The rows as they read at the task table's horizons (``at_horizon``): a row made at another horizon
    is derived exactly where it can be and dropped (measured again) where not; the file as it was is kept
    beside it first."""
    from pvr_gym.bench.task_pool import at_horizon
    from pvr_gym.envs.tasks import get_task

    kept, derived, dropped = [], 0, []
    for r in rows:
        new = at_horizon(r, get_task(r["task"]).horizon)
        if new is None:
            dropped.append(f"{r['task']} {r['kind']} {r.get('pvr', '')}".strip())
            continue
        derived += "derived_from_horizon" in new and "derived_from_horizon" not in r
        kept.append(new)
    if derived or dropped:
        backup = out.with_name(f"{out.stem}.before-horizons-{time.strftime('%Y%m%dT%H%M%S')}.json")
        backup.write_text(json.dumps(rows, indent=1))
        out.write_text(json.dumps(kept, indent=1))
        print(
            f"task horizons changed: {derived} row(s) derived at the shorter horizon, {len(dropped)} to measure "
            f"again ({', '.join(dropped)}); the rows as they were: {backup}",
            flush=True,
        )
    return kept


def parse_condition(name: str) -> tuple[str, str | None, str | None]:
    """``clean`` or ``FACTOR-LEVEL`` (``texture-3``) -> (name, perturbation, level); bad names fail at once."""
    from pvr_gym.envs.perturbations import PERTURBATIONS, VALID_LEVELS

    if name == "clean":
        return name, None, None
    factor, _, level = name.rpartition("-")
    if factor not in PERTURBATIONS or level not in VALID_LEVELS:
        raise SystemExit(
            f"bad condition {name!r}: use clean or FACTOR-LEVEL with FACTOR in {', '.join(PERTURBATIONS)} "
            f"and LEVEL in {', '.join(VALID_LEVELS)}"
        )
    return name, factor, level


def _key(r: dict) -> tuple:
    """What a survey row measured: (task, kind, demos, PVR, condition, first start)."""
    return (
        r["task"],
        r["kind"],
        r.get("demos"),
        r.get("pvr", DEFAULT),
        r.get("condition", "clean"),
        r.get("first_start", 0),
    )


def _is_clean(r: dict) -> bool:
    """A clean row on the first dev starts (the tables compare those; extra starts are the pool rule's)."""
    return r.get("condition", "clean") == "clean" and not r.get("first_start")


def print_conditions(rows: list[dict], tasks: list[str], demos: int, pvrs: list[str], names: list[str]) -> None:
    """Per task and PVR: dev success in each condition (do the severities grade on this task?)."""
    by = {
        (r["task"], r["pvr"], r.get("condition", "clean")): r for r in rows if r["kind"] == "bc" and r["demos"] == demos
    }
    print(f"\n| task | PVR | {' | '.join(names)} |")
    print("|---|---|" + "---:|" * len(names))
    for t in tasks:
        for pvr in pvrs:
            cells = [by.get((t, pvr, c)) for c in names]
            if all(c is None for c in cells):
                continue
            text = ["-" if c is None else f"{sum(c['per_episode'])}/{len(c['per_episode'])}" for c in cells]
            print(f"| {t} | {pvr} | {' | '.join(text)} |")


DEFAULT = "efficientnet-lite2"  # rows written before --pvrs existed are this PVR's


def print_table(rows: list[dict], tasks: list[str], demo_counts: list[int]) -> None:
    by = {(r["task"], r["kind"], r.get("demos")): r for r in rows if r.get("pvr", DEFAULT) == DEFAULT and _is_clean(r)}
    head = " | ".join(f"BC {d} demos" for d in demo_counts)
    print(f"\n| task | expert (physics) | demo keep rate | {head} |")
    print("|---|---:|---:|" + "---:|" * len(demo_counts))
    for t in tasks:
        e = by.get((t, "expert", None))
        bc = [by.get((t, "bc", d)) for d in demo_counts]
        keep = next((b["keep_rate"] for b in bc if b), None)
        cells = " | ".join("-" if b is None else f"{b['success']:.0%}" for b in bc)
        print(
            f"| {t} | {'-' if e is None else format(e['success'], '.0%')} | "
            f"{'-' if keep is None else format(keep, '.0%')} | {cells} |"
        )


def print_pvr_differences(rows: list[dict], tasks: list[str], demos: int, pvrs: list[str]) -> None:
    """Per task and pooled: every pair of PVRs, paired over the shared dev starts, with its discordance."""
    from itertools import combinations

    from pvr_gym.bench.stats import ScoreTable

    records = [
        dict(task=r["task"], method=r["pvr"], seed=0, condition="clean", episode_seed=e, success=s)
        for r in rows
        if r["kind"] == "bc"
        and _is_clean(r)
        and r.get("demos") == demos
        and r.get("pvr") in pvrs
        and r["task"] in tasks
        for e, s in zip(r["episode_seeds"], r["per_episode"], strict=True)
    ]
    print(f"\n| task | {' | '.join(pvrs)} |")
    print("|---|" + "---:|" * len(pvrs))
    for task in tasks:
        by = {
            r["pvr"]: r
            for r in rows
            if r["kind"] == "bc" and _is_clean(r) and r["task"] == task and r.get("demos") == demos
        }
        print(
            f"| {task} | " + " | ".join("-" if p not in by else f"{100 * by[p]['success']:.0f}%" for p in pvrs) + " |"
        )
    print("\n| task | A | B | A - B (points) | discordance q | starts |")
    print("|---|---|---|---:|---:|---:|")
    for task in [*tasks, "all (stratified by task)"]:
        sub = [r for r in records if task.startswith("all") or r["task"] == task]
        if not sub:
            continue
        table = ScoreTable.from_records(sub)
        for a, b in combinations(pvrs, 2):
            if (a, "clean") not in table.data or (b, "clean") not in table.data:
                continue
            est, lo, hi = table.difference((a, "clean"), (b, "clean"))["mean_diff"]
            xa, xb = table.data[(a, "clean")], table.data[(b, "clean")]
            q = float(np.mean(xa != xb))
            print(f"| {task} | {a} | {b} | {100 * est:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] | {q:.2f} | {xa.size} |")


if __name__ == "__main__":
    main()
