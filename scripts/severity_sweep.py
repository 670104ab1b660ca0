"""Calibrate perturbation severities on dev starts: success vs severity per factor and policy, and
how far each severity moves the PVR feature and the policy's first action.

    python scripts/severity_sweep.py --policy results/quick-efficientnet-lite2/policies/BinPicking/global+te/seed0 \\
        --policy runs/afa-te --factors texture,light --levels 1,2,3,4,5,easy --episodes 20 --out docs/severity

Every evaluation uses dev starts (``DEV_SEED_BASE`` + e: disjoint from the reported test starts and
the demos), so choosing the scale here never touches a suite's numbers. Per (policy, factor, level) it
writes success and, on the first frame of each start, the feature shift: ``|f(perturbed) - f(clean)|``
of the same start over the median ``|f(clean) - f(clean')|`` between different clean starts (1.0: the
perturbation moves the feature as far as another start does), and the first action's change
``|a(perturbed) - a(clean)|``. Results go to ``<out>.json`` (resumable: finished cells are kept),
``<out>.md`` and ``<out>.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _first_frames(cfg, seeds: list[int]) -> np.ndarray:
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    env = MetaWorldPixelEnv(**cfg.pixel_kwargs())
    frames, proprio = [], []
    try:
        for s in seeds:
            obs, _ = env.reset(seed=s)
            frames.append(obs["image"])
            proprio.append(obs["proprio"])
    finally:
        env.close()
    return np.stack(frames), np.stack(proprio).astype(np.float32)


def feature_shift(policy, env_cfg, factor: str, level: str, seeds: list[int]) -> dict[str, float]:
    """Feature and first-action shift of ``factor`` at ``level`` on the first frames of ``seeds``."""
    import torch

    from pvr_gym.pvr_env.factory import encoder_for
    from pvr_gym.pvr_env.observation import ObservationBuilder

    encoder = encoder_for(env_cfg)
    clean, proprio = _first_frames(env_cfg, seeds)
    pert, _ = _first_frames(env_cfg.replace(perturbation=factor, level=level), seeds)
    fc, fp = encoder(clean, tokens=env_cfg.tokens), encoder(pert, tokens=env_cfg.tokens)
    gc, gp = fc.global_.numpy(), fp.global_.numpy()
    between = np.linalg.norm(gc[:, None] - gc[None], axis=-1)[np.triu_indices(len(gc), 1)]
    shift = np.linalg.norm(gp - gc, axis=-1)
    builder = ObservationBuilder.for_encoder(env_cfg, encoder)

    def first_action(feats) -> np.ndarray:
        raw = {"pvr": feats.global_.numpy(), "proprio": proprio}
        if feats.tokens is not None:
            raw["tokens"] = feats.tokens.numpy()
        obs = builder.assemble(raw, np.zeros(len(seeds), np.int64), None)
        with torch.no_grad():
            return policy.predict(obs, deterministic=True)[0]

    da = np.linalg.norm(first_action(fp) - first_action(fc), axis=-1)
    return {"feature_shift": float(np.median(shift) / np.median(between)), "first_action_change": float(np.mean(da))}


def main() -> None:
    from pvr_gym.baselines import evaluate, load_policy
    from pvr_gym.pvr_env.config import PVREnvConfig
    from pvr_gym.seeds import DEV_SEED_BASE

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", action="append", required=True, help="a saved BC policy folder (repeatable)")
    ap.add_argument("--factors", default="texture,light")
    ap.add_argument("--levels", default="1,2,3,4,5")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--num-envs", type=int, default=4)
    ap.add_argument("--shift-starts", type=int, default=8, help="starts for the feature-shift diagnostic")
    ap.add_argument("--out", default="severity")
    args = ap.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = json.loads(out.with_suffix(".json").read_text()) if out.with_suffix(".json").exists() else {"cells": []}
    seeds = [DEV_SEED_BASE + 90_000 + e for e in range(args.episodes)]
    for folder in args.policy:
        policy, cfg, meta = load_policy(folder)
        env_cfg = PVREnvConfig.from_kwargs(**{**meta["env"], "perturbation": None})
        name = cfg.head if cfg.temporal == "none" else f"{cfg.head}+{cfg.temporal}"
        cells = [("clean", "-")] + [(f, lv) for f in args.factors.split(",") for lv in args.levels.split(",")]
        for factor, level in cells:
            key = {"policy": str(folder), "method": name, "task": env_cfg.task, "factor": factor, "level": level}
            if any(all(c.get(k) == v for k, v in key.items()) for c in done["cells"]):
                continue
            run_cfg = env_cfg if factor == "clean" else env_cfg.replace(perturbation=factor, level=level)
            records, secs = evaluate(policy, run_cfg, seeds, num_envs=args.num_envs)
            cell = {
                **key,
                "episodes": len(records),
                "successes": sum(r.success for r in records),
                "seeds": seeds,
                "seconds": round(secs, 1),
            }
            if factor != "clean":
                cell.update(feature_shift(policy, env_cfg, factor, level, seeds[: args.shift_starts]))
            done["cells"].append(cell)
            out.with_suffix(".json").write_text(json.dumps(done, indent=1))
            print(
                f"{name} {factor} {level}: {cell['successes']}/{cell['episodes']} "
                f"shift {cell.get('feature_shift', 0):.2f} action {cell.get('first_action_change', 0):.3f}",
                flush=True,
            )
    write_table_and_plot(done["cells"], out)


def write_table_and_plot(cells: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [
        "| method | task | factor | level | success | feature shift | first-action change |",
        "|---|---|---|---|---:|---:|---:|",
    ]
    for c in cells:
        shift = f"{c['feature_shift']:.2f}" if "feature_shift" in c else "-"
        act = f"{c['first_action_change']:.3f}" if "first_action_change" in c else "-"
        lines.append(
            f"| {c['method']} | {c['task']} | {c['factor']} | {c['level']} | {c['successes']}/{c['episodes']} "
            f"({c['successes'] / c['episodes']:.0%}) | {shift} | {act} |"
        )
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    factors = sorted({c["factor"] for c in cells if c["factor"] != "clean"})
    fig, axes = plt.subplots(1, max(1, len(factors)), figsize=(4.5 * max(1, len(factors)), 3.4), squeeze=False)
    for ax, factor in zip(axes[0], factors, strict=False):
        curves = sorted({(c["method"], c["task"]) for c in cells})
        for method, task in curves:  # one line per policy: two tasks' cells must not join into one zigzag
            mine = [c for c in cells if (c["method"], c["task"]) == (method, task)]
            clean = [c for c in mine if c["factor"] == "clean"]
            rows = [c for c in mine if c["factor"] == factor and c["level"].isdigit()]
            rows.sort(key=lambda c: int(c["level"]))
            xs = [0] * bool(clean) + [int(c["level"]) for c in rows]
            ys = [clean[0]["successes"] / clean[0]["episodes"]] * bool(clean) + [
                c["successes"] / c["episodes"] for c in rows
            ]
            label = method if len({t for _, t in curves}) == 1 else f"{method}, {task}"
            ax.plot(xs, ys, marker="o", label=label)
        ax.set_title(f"{factor} (0 = clean)")
        ax.set_xlabel("severity")
        ax.set_ylabel("success on dev starts")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)


if __name__ == "__main__":
    main()
