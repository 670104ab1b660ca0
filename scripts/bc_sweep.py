"""Measure BC recipes on dev starts: the sweep behind the recipe table in docs/learning.md.

For each task: collect (or reuse) scripted demos, extract features through the cache, train each
(recipe, method) with seed 0, and evaluate on the suite's *dev* episode seeds (never the reported
test seeds), clean and optionally texture-perturbed. Prints a Markdown table and writes JSON.

    .venv/bin/python scripts/bc_sweep.py --tasks BinPicking PegInsertSide --demos 25 --episodes 20 \
        --recipes v0.1 std std-lr3e-4 --methods global global+te --out results/bc-sweep.json

Recipes are named presets (see RECIPES); a method is ``head`` or ``head+temporal``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

RECIPES = {
    "v0.1": dict(standardize=False, val_fraction=0.0, lr=1e-4, n_batches=2000, batch_size=256),
    "ln-val": dict(standardize=False, val_fraction=0.1, lr=1e-4, n_batches=2000, batch_size=256),
    "std": dict(standardize=True, lr=1e-4, n_batches=2000, batch_size=256),
    "std-lr3e-4": dict(standardize=True, lr=3e-4, n_batches=2000, batch_size=256),
    "std-lr1e-3": dict(standardize=True, lr=1e-3, n_batches=2000, batch_size=256),
    "std-4k": dict(standardize=True, lr=3e-4, n_batches=4000, batch_size=256),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["BinPicking", "PegInsertSide"])
    p.add_argument("--demos", type=int, default=25)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--recipes", nargs="+", default=["v0.1", "std"])
    p.add_argument("--methods", nargs="*", default=["global", "global+te"])
    p.add_argument("--texture", nargs="*", default=[], help="method names also evaluated under texture")
    p.add_argument("--te", nargs="*", default=[], help="extra TE variants of global+te: MODE:T:S or 'progress'")
    p.add_argument("--render-profile", default="fast")
    p.add_argument("--image-size", type=int, default=224)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--dtype", default="fp32")
    p.add_argument("--stop", default="success")
    p.add_argument("--out", default="results/bc-sweep.json")
    args = p.parse_args()

    from pvr_gym import encoders
    from pvr_gym.baselines import TrainConfig, evaluate, train_bc
    from pvr_gym.bench.sweep_row import outcome_fields, outcome_text
    from pvr_gym.data import collect_demos, extract_features
    from pvr_gym.envs.tasks import get_task
    from pvr_gym.seeds import DEV_SEED_BASE

    enc = encoders.load("efficientnet-lite2", dtype=args.dtype)
    seeds = [DEV_SEED_BASE + e for e in range(args.episodes)]
    rows = []
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for task in args.tasks:
        horizon = get_task(task).horizon
        t0 = time.perf_counter()
        demos = collect_demos(
            task,
            n=args.demos,
            camera="corner4",
            image_size=args.image_size,
            render_profile=args.render_profile,
            horizon=horizon,
            stop=args.stop,
        )
        cache = extract_features(demos, enc, tokens=False)
        print(f"{task}: demos + features in {time.perf_counter() - t0:.0f} s", flush=True)
        variants = [(m, None) for m in args.methods] + [("global+te", te) for te in args.te]
        for recipe in args.recipes:
            for method, te in variants:
                head, _, temporal = method.partition("+")
                te_kwargs = {}
                if te == "progress":
                    temporal, te_kwargs = "none", {"progress": True}
                elif te is not None:
                    mode, freqs, scale = te.split(":")
                    te_kwargs = {"te_mode": mode, "te_frequencies": int(freqs), "te_scale": float(scale)}
                label = method if te is None else f"{method}[{te}]"
                cfg = TrainConfig(
                    head=head, temporal=temporal or "none", horizon=horizon, seed=0, **te_kwargs, **RECIPES[recipe]
                )
                method = label
                policy, stats = train_bc(demos, cache, cfg)
                env = cfg.env_config(
                    task=task, image_size=args.image_size, render_profile=args.render_profile, dtype=args.dtype
                )
                conditions = ["clean"] + (["texture"] if method in args.texture else [])
                for cond in conditions:
                    env_c = env.replace(perturbation="texture") if cond == "texture" else env
                    records, secs = evaluate(policy, env_c, seeds, num_envs=args.num_envs)
                    succ = [bool(r.success) for r in records]
                    row = dict(
                        task=task,
                        recipe=recipe,
                        method=method,
                        condition=cond,
                        demos=args.demos,
                        **outcome_fields(succ, stats),
                        train_s=stats["train_seconds"],
                        eval_s=secs,
                        recipe_kwargs=RECIPES[recipe],
                    )
                    rows.append(row)
                    print(
                        f"{task} {recipe} {method} {cond}: {outcome_text(succ, stats)}, "
                        f"train {stats['train_seconds']:.0f} s, eval {secs:.0f} s",
                        flush=True,
                    )
                    out.write_text(json.dumps(rows, indent=1))
    print("\n| task | recipe | method | condition | success | train MSE | val MSE |")
    print("|---|---|---|---|---:|---:|---:|")
    for r in rows:
        val = "-" if r["val_loss"] is None else f"{r['val_loss']:.4f}"
        print(
            f"| {r['task']} | {r['recipe']} | {r['method']} | {r['condition']} | {r['success']:.0%} "
            f"| {r['train_loss']:.4f} | {val} |"
        )


if __name__ == "__main__":
    main()
