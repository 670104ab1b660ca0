"""Choose the corruption factor's severities: how far each kind, blended over the frame, moves a PVR's
global feature, and the blend per level that reaches each target shift.

    python scripts/corruption_scale.py --out docs/corruption-scale.json
    python scripts/corruption_scale.py --cost          # ms per frame of each kind against a render, same run

For each corruption kind, ImageNet-C's severity 5 is blended over the first frames of 8 dev starts
(``DEV_SEED_BASE + i``) of each task at a ladder of alphas; the shift is the median distance of the
blended frame's feature from the clean frame's, over the median distance between two clean starts (the
severity sweep's measure: 1.0 moves the feature as far as another start does). Per kind, the alpha of
each target shift is interpolated in log(alpha) on the tasks' mean; ``envs/corruptions.py``'s
``ALPHA_SEVERITY`` holds the result (printed at the end). Frames are 8-bit: a noise blended below
~0.003 rounds away entirely, so noise kinds start at ~+-1 grey level.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ALPHAS = (0.002, 0.003, 0.005, 0.01, 0.02, 0.04, 0.08, 0.15, 0.3, 0.6, 1.0)
TARGETS = (0.3, 0.6, 1.0, 1.8, 3.0)


def main() -> None:
    from pvr_gym import encoders
    from pvr_gym.envs import MetaWorldPixelEnv
    from pvr_gym.envs.corruptions import KINDS, blend, corrupt
    from pvr_gym.seeds import DEV_SEED_BASE

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=["CoffeePull", "Disassemble", "PegInsertSide"])
    ap.add_argument("--pvr", default="efficientnet-lite2")
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--out", default="corruption-scale.json")
    ap.add_argument("--cost", action="store_true", help="only time each kind per frame against a render")
    args = ap.parse_args()
    if args.cost:
        print_cost(args.tasks[0])
        return
    enc = encoders.load(args.pvr)
    shifts: dict[str, list[list[float]]] = {k: [] for k in KINDS}
    for task in args.tasks:
        env = MetaWorldPixelEnv(task, render_profile="fast")
        frames = np.stack([env.reset(seed=DEV_SEED_BASE + i)[0]["image"] for i in range(args.starts)])
        env.close()
        clean = enc(frames).global_.numpy()
        between = np.median(np.linalg.norm(clean[:, None] - clean[None], axis=-1)[np.triu_indices(len(clean), 1)])
        for kind in KINDS:
            full = [corrupt(f, kind, 5, np.random.RandomState(i)) for i, f in enumerate(frames)]
            row = []
            for a in ALPHAS:
                feats = enc(np.stack([blend(f, c, a) for f, c in zip(frames, full, strict=True)])).global_.numpy()
                row.append(float(np.median(np.linalg.norm(feats - clean, axis=-1)) / between))
            shifts[kind].append(row)
            print(task, f"{kind:17s}", " ".join(f"{s:5.2f}" for s in row), flush=True)
    table = {}
    for kind, rows in shifts.items():
        mean = np.maximum.accumulate(np.mean(rows, axis=0))  # monotone in alpha
        table[kind] = [
            1.0 if t >= mean[-1] else float(f"{np.exp(np.interp(t, mean, np.log(ALPHAS))):.2g}") for t in TARGETS
        ]
        print(f'    "{kind}": {tuple(table[kind])},  # mean shift at alpha 1: {mean[-1]:.2f}')
    Path(args.out).write_text(
        json.dumps(
            {
                "pvr": args.pvr,
                "tasks": args.tasks,
                "alphas": ALPHAS,
                "targets": TARGETS,
                "shifts": shifts,
                "alpha": table,
            },
            indent=1,
        )
        + "\n"
    )


def print_cost(task: str, frames: int = 20) -> None:
    """Mean ms per 224-px frame of each kind at severity 3 (the env's level-3 blend included), beside the
    render of the same frames in the same run: the cost a corruption adds to a step."""
    import time

    from pvr_gym.envs import MetaWorldPixelEnv
    from pvr_gym.envs.corruptions import KINDS

    env = MetaWorldPixelEnv(task, render_profile="fast")
    env.reset(seed=0)
    t0 = time.perf_counter()
    images = [env.step(np.zeros(4, np.float32))[0]["image"] for _ in range(frames)]
    step_ms = (time.perf_counter() - t0) / frames * 1000
    env.close()
    print(f"| kind | ms per frame | vs a fast-profile step ({step_ms:.1f} ms: simulate + render) |")
    print("|---|---:|---:|")
    for kind in KINDS:
        env = MetaWorldPixelEnv(task, render_profile="fast", perturbation=f"corruption:{kind}", level="3")
        env.reset(seed=0)
        p = env.perturbations
        t0 = time.perf_counter()
        for step, image in enumerate(images):
            p.frame(image, step)
        ms = (time.perf_counter() - t0) / frames * 1000
        env.close()
        print(f"| {kind} | {ms:.1f} | {ms / step_ms:.0%} |")


if __name__ == "__main__":
    main()
