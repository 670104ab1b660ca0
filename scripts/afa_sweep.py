"""Measure AFA recipes on dev starts (never the reported test starts): the table behind docs/benchmark.md's
"AFA recipes, measured".

For each task, the robustness suite's demos and token features (its camera, size, render profile, runtime,
25 demos) and, per variant, one policy (training seed 0) evaluated on the suite's dev starts in the given
conditions. Prints a Markdown table (train / held-out MSE, success per condition) and writes every
episode to JSON, resuming from it.

    .venv/bin/python scripts/afa_sweep.py --tasks BinPicking PegInsertSide --conditions clean texture-3 \\
        --out docs/afa-sweep.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

# name -> (method, TrainConfig overrides, head kwargs)
VARIANTS = {
    "global+te": ("global+te", {}, {}),
    "afa+te (v1)": ("afa+te", {}, {}),
    "afa+te, L2 1e-2": ("afa+te", {"weight_decay": 1e-2}, {}),
    "afa+te, dropout 0.3": ("afa+te", {}, {"dropout": 0.3}),
    "afa+te, early stop": ("afa+te", {"early_stop": True}, {}),
    "afa+te, 1 head": ("afa+te", {}, {"num_heads": 1}),
    "afa+te, channels": ("afa+te", {"token_layout": "channels"}, {}),
    "afa+te, channels, dropout 0.3": ("afa+te", {"token_layout": "channels"}, {"dropout": 0.3}),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["BinPicking", "PegInsertSide"])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--conditions", nargs="+", default=["clean", "texture-3"])
    p.add_argument("--episodes", type=int, default=10, help="dev starts per condition (at most the suite's)")
    p.add_argument("--out", default="results/afa-sweep.json")
    args = p.parse_args()

    from pvr_gym.baselines import TrainConfig, evaluate, train_bc
    from pvr_gym.bench.jobs import load_suite_encoder, prepare_task
    from pvr_gym.bench.suites import get_suite

    suite = get_suite("robustness")
    conditions = {c.name: c for c in suite.conditions}
    unknown = [c for c in args.conditions if c not in conditions]
    if unknown:
        raise SystemExit(f"unknown condition(s) {unknown}; the robustness suite has {sorted(conditions)}")
    enc = load_suite_encoder(suite, "efficientnet-lite2", "cpu")
    seeds = list(suite.dev_episode_seeds(0))[: args.episodes]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = json.loads(out.read_text()) if out.exists() else []
    done = {(r["task"], r["variant"], r["condition"]) for r in rows}
    for task in args.tasks:
        t0 = time.perf_counter()
        demos, cache = prepare_task(suite, task, enc)
        print(f"{task}: demos + token features in {time.perf_counter() - t0:.0f} s", flush=True)
        for name in args.variants:
            if all((task, name, c) in done for c in args.conditions):
                continue
            method, overrides, head_kwargs = VARIANTS[name]
            m = suite.method(method)
            cfg = TrainConfig(
                head=m.head,
                temporal=m.temporal,
                horizon=suite.horizon_for(task),
                n_batches=suite.n_batches,
                batch_size=min(suite.batch_size, sum(e["steps"] for e in demos.manifest["episodes"])),
                seed=0,
                head_kwargs=head_kwargs,
                **overrides,
            )
            policy, stats = train_bc(demos, cache, cfg)
            env = cfg.env_config(
                task=task,
                pvr="efficientnet-lite2",
                runtime=enc.runtime,
                camera=suite.camera,
                image_size=suite.image_size,
                render_profile=suite.render_profile,
            )
            for cname in args.conditions:
                if (task, name, cname) in done:
                    continue
                c = conditions[cname]
                env_c = env.replace(**c.env_overrides)
                records, secs = evaluate(policy, env_c, seeds, num_envs=suite.num_envs)
                succ = [bool(r.success) for r in records]
                rows.append(
                    dict(
                        task=task,
                        variant=name,
                        condition=cname,
                        success=float(np.mean(succ)),
                        episodes=dict(zip(seeds, succ, strict=True)),
                        train_loss=stats["train_loss"],
                        val_loss=stats["val_loss"],
                        early_stop_batch=stats.get("early_stop_batch"),
                        train_s=stats["train_seconds"],
                        eval_s=secs,
                    )
                )
                out.write_text(json.dumps(rows, indent=1))
                print(
                    f"{task} {name} {cname}: {sum(succ)}/{len(succ)}; train {stats['train_loss']:.4f} "
                    f"val {stats['val_loss']:.4f}; fit {stats['train_seconds']:.0f} s, eval {secs:.0f} s",
                    flush=True,
                )
    print_table(rows, args.conditions)


def print_table(rows: list[dict], conditions: list[str]) -> None:
    tasks = sorted({r["task"] for r in rows})
    names = list(dict.fromkeys(r["variant"] for r in rows))
    print(
        "\n| variant | "
        + " | ".join(f"{t} train / held-out MSE" for t in tasks)
        + " | "
        + " | ".join(f"{c} (pooled)" for c in conditions)
        + " |"
    )
    print("|---|" + "---:|" * (len(tasks) + len(conditions)))
    for name in names:
        mine = [r for r in rows if r["variant"] == name]
        mse = []
        for t in tasks:
            r = next((r for r in mine if r["task"] == t), None)
            mse.append("-" if r is None else f"{r['train_loss']:.4f} / {r['val_loss']:.4f}")
        succ = []
        for c in conditions:
            eps = [v for r in mine if r["condition"] == c for v in r["episodes"].values()]
            succ.append(f"{sum(eps)}/{len(eps)}" if eps else "-")
        print(f"| {name} | " + " | ".join(mse) + " | " + " | ".join(succ) + " |")


if __name__ == "__main__":
    main()
