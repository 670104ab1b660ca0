"""How many actions of each predicted chunk should the causal transformer execute before re-planning?

The `ct` suite executes whole chunks open-loop (12 actions, ``ChunkingAgent``'s default; the paper does not
say). This evaluates one saved multitask model (``policies/_multitask/<method>/seed<k>`` of a `ct` run) on
*dev* starts of its tasks at several ``execute_steps``, so a recipe change is chosen off the test starts:

    PVR_GYM_HOME=<the run's home> .venv/bin/python scripts/ct_execute_steps.py \\
        results/ct/policies/_multitask/ct/seed0 --tasks PegInsertSide BinPicking --steps 1 4 12 --episodes 10
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="a saved causal transformer folder (save_transformer)")
    p.add_argument("--tasks", nargs="+", help="tasks to evaluate (default: every task it was trained on)")
    p.add_argument("--steps", nargs="+", type=int, default=[1, 4, 12], help="execute_steps values")
    p.add_argument("--episodes", type=int, default=10, help="dev starts per task")
    p.add_argument("--training-seed", type=int, default=0, help="the seed whose dev starts are used")
    p.add_argument("--num-envs", type=int, default=4)
    args = p.parse_args()

    from baselines.evaluate import evaluate
    from baselines.transformer import ChunkingAgent, load_transformer
    from pvr_gym.pvr_env.config import PVREnvConfig
    from pvr_gym.seeds import dev_seeds

    model, saved = load_transformer(args.policy)
    envs = saved.get("envs") or {}
    tasks = args.tasks or list(envs)
    unknown = [t for t in tasks if t not in envs]
    if unknown:
        raise SystemExit(f"--tasks: {unknown} not among the tasks this model was trained on: {sorted(envs)}")
    seeds = dev_seeds(args.training_seed, args.episodes)
    print(f"dev starts {seeds[0]}..{seeds[-1]} ({len(seeds)} a task); model {args.policy}")
    print("| task | execute_steps | successes | success | seconds |")
    print("|---|---:|---:|---:|---:|")
    for task in tasks:
        env = PVREnvConfig.from_kwargs(**envs[task])
        for k in args.steps:
            agent = ChunkingAgent(model, num_envs=args.num_envs, execute_steps=k)
            start = time.perf_counter()
            records, _ = evaluate(agent, env, seeds, num_envs=args.num_envs)
            wins = sum(r.success for r in records)
            print(
                f"| {task} | {k} | {wins}/{len(records)} | {100 * wins / len(records):.0f}% "
                f"| {time.perf_counter() - start:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
