"""The evaluator's speed: batch-synchronous episodes (0.1.0), keeping every sub-env busy, parking
the sub-envs that have no start left (now), and overlapping render with encode, at one or more ``num_envs``.

All rows run the same policy on the same starts. ``batched`` resets all sub-envs together and waits for
the slowest episode of each batch; ``busy`` starts the next start in a sub-env as soon as its episode
ends, but keeps simulating, rendering and encoding sub-envs with nothing left while the last episodes
run; ``parked`` (the evaluator as it is) stops those; ``overlap`` is ``parked`` with the sub-envs in two
groups that alternate (one renders while the other is encoded: :mod:`pvr_gym.pvr_env.overlap`, on by default
only off the CPU). Prints a table with the wall time and the
machine-wide CPU seconds each row used; the last column says whether a row's records (success and
steps per start) equal the first row's.

    .venv/bin/python scripts/eval_speed.py --policy results/quick-efficientnet-lite2/policies/BinPicking/global+te/seed0 \\
        --task BinPicking --episodes 16 --num-envs 2,4,8 --rows batched,busy,parked,overlap --runtime onnx
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pvr_gym.seeds import DEV_SEED_BASE

ROWS = ("batched", "busy", "parked", "overlap")


def cpu_seconds() -> tuple[float, float]:
    """Machine-wide (busy, stolen) CPU seconds from /proc/stat: the work done, whatever the wall time
    (on a shared VM the wall time of the same work varies; steal says how much the host took)."""
    try:
        fields = [float(x) for x in open("/proc/stat").readline().split()[1:]]
    except OSError:
        return float("nan"), float("nan")
    tick = 100.0  # USER_HZ
    user, nice, system, idle, iowait, irq, softirq, steal = fields[:8]
    return (user + nice + system + irq + softirq) / tick, steal / tick


def batched(policy, cfg, seeds, n):
    from pvr_gym.pvr_env.vector import PVRVectorEnv

    vec = PVRVectorEnv(cfg, n)
    records = {}
    t0 = time.perf_counter()
    for b in range(0, len(seeds), n):
        batch = list(seeds[b : b + n])
        real = len(batch)
        batch += [batch[-1]] * (n - len(batch))
        obs, _ = vec.reset(seed=batch)
        done = np.zeros(n, bool)
        t = 0
        while not done.all():
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = vec.step(np.clip(action, -1, 1))
            t += 1
            for i in np.flatnonzero(~done & (term | trunc)):
                if i < real:  # the rest repeat the last start to fill the batch
                    records[batch[i]] = (bool(term[i]), t if term[i] else cfg.resolved_horizon)
            done |= term | trunc
    vec.close()
    return time.perf_counter() - t0, records


def busy(policy, cfg, seeds, n, park: bool, overlap: bool = False):
    from pvr_gym.baselines import evaluate
    from pvr_gym.pvr_env.vector import PVRVectorEnv

    original = PVRVectorEnv.park
    if not park:
        PVRVectorEnv.park = lambda self, mask: None  # the evaluator before parking
    try:
        out, secs = evaluate(policy, cfg, seeds, num_envs=n, overlap=overlap)
    finally:
        PVRVectorEnv.park = original
    return secs, {r.episode_seed: (r.success, r.steps) for r in out}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", required=True)
    p.add_argument("--task", default="BinPicking")
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--num-envs", default="4", help="comma-separated, e.g. 2,4")
    p.add_argument(
        "--rows", default=",".join(ROWS), help=f"comma-separated from {', '.join(ROWS)}; repeat one to rerun it"
    )
    p.add_argument("--seed-base", type=int, default=DEV_SEED_BASE, help="dev starts by default")
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch / ONNX Runtime intra-op threads in this process (default: torch's)",
    )
    p.add_argument("--runtime", default="onnx", choices=("torch", "onnx"), help="what runs the encoder's backbone")
    p.add_argument("--perturbation", default=None, help="e.g. texture (eval split); default: clean scenes")
    p.add_argument("--level", default="4", help="the perturbation's severity level (the quick suite's: 4)")
    args = p.parse_args()
    rows = args.rows.split(",")
    bad = [r for r in rows if r not in ROWS]
    if bad:
        p.error(f"unknown rows {bad}; valid: {', '.join(ROWS)}")

    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)  # ONNX Runtime sessions take torch's thread count
    from pvr_gym.baselines import load_policy

    policy, train_cfg, _ = load_policy(args.policy)
    scene = (
        {} if args.perturbation is None else {"perturbation": args.perturbation, "split": "eval", "level": args.level}
    )
    cfg = train_cfg.env_config(task=args.task, render_profile="fast").replace(
        terminate_on_success=True, runtime=args.runtime, **scene
    )
    seeds = list(range(args.seed_base, args.seed_base + args.episodes))
    print(
        f"| evaluator ({args.episodes} episodes, {args.task}, {args.perturbation or 'clean'}, {args.runtime}, {args.threads or 'default'} threads) | num_envs | wall s | episodes/min | successes | episode steps | CPU s (busy) | CPU s stolen | same records |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    first = None
    for n in [int(x) for x in args.num_envs.split(",")]:
        for row in rows:
            cpu0, steal0 = cpu_seconds()
            if row == "batched":
                secs, rec = batched(policy, cfg, seeds, n)
            else:
                secs, rec = busy(policy, cfg, seeds, n, park=row != "busy", overlap=row == "overlap")
            cpu1, steal1 = cpu_seconds()
            first = rec if first is None else first
            wins = sum(s for s, _ in rec.values())
            steps = sum(t for _, t in rec.values())
            print(
                f"| {row} | {n} | {secs:.0f} | {60 * args.episodes / secs:.1f} | {wins} | {steps} | {cpu1 - cpu0:.0f} | {steal1 - steal0:.0f} | {rec == first} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
