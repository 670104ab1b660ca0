"""The evaluator's speed: batch-synchronous episodes (0.1.0) vs keeping every sub-env busy (now).

Both run the same policy on the same starts in the same vector env; the batched loop resets all
sub-envs together and waits for the slowest episode of each batch, the busy loop starts the next start
in a sub-env as soon as its episode ends. Prints a table.

    .venv/bin/python scripts/eval_speed.py --policy results/quick-efficientnet-lite2/policies/BinPicking/global+te/seed0 \
        --task BinPicking --episodes 20 --num-envs 4
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def batched(policy, cfg, seeds, n):
    from pvr_gym.vector import PVRVectorEnv

    vec = PVRVectorEnv(cfg, n)
    steps, wins = 0, 0
    t0 = time.perf_counter()
    for b in range(0, len(seeds), n):
        batch = list(seeds[b : b + n])
        batch += [batch[-1]] * (n - len(batch))
        obs, _ = vec.reset(seed=batch)
        done = np.zeros(n, bool)
        while not done.all():
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = vec.step(np.clip(action, -1, 1))
            steps += n
            wins += int((~done & term)[: len(seeds) - b].sum())
            done |= term | trunc
    vec.close()
    return time.perf_counter() - t0, steps, wins


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", required=True)
    p.add_argument("--task", default="BinPicking")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--seed-base", type=int, default=500_000, help="dev starts by default")
    args = p.parse_args()

    from pvr_gym.baselines import evaluate, load_policy

    policy, train_cfg, _ = load_policy(args.policy)
    cfg = train_cfg.env_config(task=args.task, render_profile="fast").replace(terminate_on_success=True)
    seeds = list(range(args.seed_base, args.seed_base + args.episodes))
    t_batch, steps_batch, wins_batch = batched(policy, cfg, seeds, args.num_envs)
    records, t_busy = evaluate(policy, cfg, seeds, num_envs=args.num_envs)
    wins_busy = sum(r.success for r in records)
    print(f"| evaluator ({args.episodes} episodes, {args.num_envs} envs) | wall s | episodes/min | successes |")
    print("|---|---:|---:|---:|")
    print(f"| batch-synchronous (0.1.0) | {t_batch:.0f} | {60 * args.episodes / t_batch:.1f} | {wins_batch} |")
    print(f"| every sub-env busy (now) | {t_busy:.0f} | {60 * args.episodes / t_busy:.1f} | {wins_busy} |")
    print(f"speed-up {t_batch / t_busy:.2f}x; batched loop stepped {steps_batch} sub-env steps")


if __name__ == "__main__":
    main()
