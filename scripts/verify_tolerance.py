"""How far do episode outcomes move when only the renderer changes? (sizes `verify`'s tolerance)

Re-evaluates a finished results folder's saved policies on the same episode seeds with another render
profile (a larger change of pixels than another GL driver or CPU makes) and compares the outcomes with
the folder's records the way `pvr-gym bench --check` and `pvr-gym leaderboard verify` do.

    PVR_GYM_HOME=... .venv/bin/python scripts/verify_tolerance.py results/quick-efficientnet-lite2 --profile benchmark
"""

from __future__ import annotations

import argparse
import json
import types
from pathlib import Path


def main() -> None:
    from pvr_gym.baselines import evaluate, load_policy
    from pvr_gym.bench import get_suite
    from pvr_gym.bench.jobs import _policy_dir, all_records
    from pvr_gym.bench.reference import compare
    from pvr_gym.pvr_env.config import PVREnvConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder")
    parser.add_argument("--profile", default="benchmark", help="render profile to re-evaluate in (default benchmark)")
    args = parser.parse_args()
    folder = Path(args.folder)
    meta = json.loads((folder / "meta.json").read_text())
    suite = get_suite(meta["suite"]["name"], meta["suite"]["version"])
    records = all_records(folder)
    rerun = []
    results = types.SimpleNamespace(path=folder)  # what _policy_dir reads of a ResultsFolder
    for task, method_name, seed in sorted({(r["task"], r["method"], r["seed"]) for r in records}):
        method = suite.method(method_name)
        policy, _, pmeta = load_policy(_policy_dir(results, task, method, seed))
        base = PVREnvConfig.from_kwargs(**pmeta["env"]).replace(render_profile=args.profile)
        for c in suite.conditions:
            cfg = base.replace(**c.env_overrides)
            seeds = suite.episode_seeds(seed)
            recs, secs = evaluate(policy, cfg, seeds, num_envs=suite.num_envs)
            print(
                f"{task} {method_name} s{seed} {c.name} ({args.profile}): {sum(r.success for r in recs)}/{len(recs)} in {secs:.0f} s"
            )
            rerun += [
                {
                    "task": task,
                    "method": method_name,
                    "seed": seed,
                    "condition": c.name,
                    "episode_seed": r.episode_seed,
                    "success": r.success,
                    "steps": r.steps,
                }
                for r in recs
            ]
    print(compare(rerun, records).format())


if __name__ == "__main__":
    main()
