"""The scripted expert's steps to success on dev starts at MetaWorld's own episode limit (500 steps):
what a task's horizon must leave room for. Physics only (no frames), so it is cheap.

For each task it records, per dev start, the step of first success (or None within 500), and prints the
95th percentile with the task table's current horizon beside it. The paper's 10 tasks keep the paper's
horizons; their ratio to the expert's 95th percentile calibrates the proposal for the other 40.

    .venv/bin/python scripts/task_horizons.py --out docs/task-horizons.json            # all 50 tasks
    .venv/bin/python scripts/task_horizons.py --tasks PushBack StickPull --starts 10
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

METAWORLD_MAX_STEPS = 500  # MetaWorld v3's max_path_length


def expert_steps(task: str, seeds: list[int], limit: int = METAWORLD_MAX_STEPS) -> list[int | None]:
    """The step (1-based) at which the scripted expert first succeeds from each start, or None."""
    from metaworld.policies import ENV_POLICY_MAP

    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv
    from pvr_gym.envs.tasks import get_task

    class PhysicsOnly(MetaWorldPixelEnv):
        def _observe(self, state):  # skip the renderer: only the success flag matters here
            return {"image": None, "proprio": state[:4].astype(np.float32)}

    spec = dataclasses.replace(get_task(task), horizon=limit)
    env = PhysicsOnly(spec, camera="corner4", image_size=64, render_profile="fast")
    policy = ENV_POLICY_MAP[spec.env_name]()
    out: list[int | None] = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Constant.*may be too high")
        for seed in seeds:
            _, info = env.reset(seed=seed)
            step: int | None = None
            for t in range(1, limit + 1):
                _, _, _, truncated, info = env.step(np.clip(policy.get_action(info["state"]), -1, 1))
                if info["success"] > 0:
                    step = t
                    break
                if truncated:
                    break
            out.append(step)
    env.close()
    return out


def p95(steps: list[int | None]) -> float | None:
    done = [s for s in steps if s is not None]
    return float(np.percentile(done, 95)) if done else None


def main() -> None:
    from pvr_gym.envs.tasks import all_tasks
    from pvr_gym.seeds import dev_seeds

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=None, help="default: all 50")
    p.add_argument("--starts", type=int, default=20, help="dev starts per task (default 20)")
    p.add_argument("--out", type=Path, default=None, help="JSON rows, appended as tasks finish (resumable)")
    args = p.parse_args()
    table = all_tasks()
    tasks = args.tasks or sorted(table)
    unknown = [t for t in tasks if t not in table]
    if unknown:
        p.error(f"unknown task(s) {', '.join(unknown)}; valid: {', '.join(sorted(table))}")
    rows = json.loads(args.out.read_text()) if args.out and args.out.exists() else []
    done = {r["task"] for r in rows if r["starts"] == args.starts}
    seeds = dev_seeds(0, args.starts)  # the survey's expert starts (training seed 0)
    for task in tasks:
        if task in done:
            continue
        t0 = time.perf_counter()
        steps = expert_steps(task, seeds)
        spec = table[task]
        rows.append(
            {
                "task": task,
                "paper": spec.paper,
                "horizon": spec.horizon,
                "starts": args.starts,
                "episode_seeds": seeds,
                "steps": steps,
                "seconds": time.perf_counter() - t0,
            }
        )
        if args.out:
            args.out.write_text(json.dumps(rows, indent=1) + "\n")
        q = p95(steps)
        print(
            f"{task:26s} horizon {spec.horizon:3d}{' (paper)' if spec.paper else '        '} expert p95 "
            f"{'-' if q is None else f'{q:5.1f}'}  within horizon {sum(s is not None and s <= spec.horizon for s in steps)}"
            f"/{len(steps)}  within 500 {sum(s is not None for s in steps)}/{len(steps)}",
            flush=True,
        )
    paper = [(r["horizon"] / p95(r["steps"])) for r in rows if r["paper"] and p95(r["steps"])]
    if paper:
        ratio = float(np.median(paper))
        print(f"paper tasks: horizon / expert p95, median {ratio:.2f} (range {min(paper):.2f}-{max(paper):.2f})")
        for r in rows:
            q = p95(r["steps"])
            if not r["paper"] and q:
                proposed = min(METAWORLD_MAX_STEPS, max(100, 25 * math.ceil(ratio * q / 25)))
                print(f"  {r['task']:26s} p95 {q:5.1f} -> {proposed} (now {r['horizon']})")


if __name__ == "__main__":
    main()
