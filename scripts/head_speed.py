"""How long one BC batch takes per policy head, and (``--fit``) a whole AFA fit, fast vs reference form.

    python scripts/head_speed.py                      # ms per batch (forward + backward + Adam), one run
    python scripts/head_speed.py --fit --batches 2000 # + the real AFA fit on BinPicking's demo tokens

Per-batch rows use random inputs of the default PVR's shapes (49 tokens x 1280 channels, proprio, TE)
through the same policy and loss BC trains (``make_policy``, the L2 action loss). Rows alternate in
rounds and report the median, so a shared machine's drift does not decide a comparison. ``--fit``
collects (or reuses) 25 BinPicking demos, extracts their tokens (cached), and trains ``afa+te`` with
batch 64 for ``--batches`` batches in both forms on the same data and seed.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from pvr_gym.baselines import TrainConfig
from pvr_gym.baselines.bc import make_policy

HEADS = [
    ("global", {}),
    ("afa", {"implementation": "fast"}),
    ("afa", {"implementation": "reference"}),
    ("spatial-softmax", {}),
    ("tokenlearner", {}),
]


def batch_ms(head: str, kwargs: dict, batch: int, reps: int) -> float:
    n, c = 49, 1280
    space = gym.spaces.Dict(
        {
            "pvr": gym.spaces.Box(-np.inf, np.inf, (c,), np.float32),
            "tokens": gym.spaces.Box(-np.inf, np.inf, (n, c), np.float32),
            "proprio": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
            "te": gym.spaces.Box(-1, 1, (8,), np.float32),
        }
    )
    torch.manual_seed(0)
    policy = make_policy(space, TrainConfig(head=head, temporal="te", head_kwargs=kwargs))
    opt = torch.optim.Adam(policy.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    obs = {k: torch.randn(batch, *space[k].shape, generator=g) for k in space.spaces}
    acts = torch.rand(batch, 4, generator=g) * 2 - 1

    def step() -> None:
        mean = policy.get_distribution(obs).distribution.mean
        loss = ((mean - acts) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    t0 = time.perf_counter()
    for _ in range(reps):
        step()
    return 1000 * (time.perf_counter() - t0) / reps


def per_batch_table(batch: int, reps: int, rounds: int) -> str:
    samples: dict[str, list[float]] = {}
    for _ in range(rounds):
        for head, kwargs in HEADS:
            label = head + (f" ({kwargs['implementation']})" if "implementation" in kwargs else "")
            samples.setdefault(label, []).append(batch_ms(head, kwargs, batch, reps))
    ref = float(np.median(samples["afa (reference)"]))
    lines = [
        f"| head | ms per batch of {batch} (forward + backward + Adam) | vs AFA reference |",
        "|---|---:|---:|",
    ]
    for label, ms in samples.items():
        med = float(np.median(ms))
        lines.append(f"| {label} | {med:.1f} | {ref / med:.1f}x |")
    return "\n".join(lines)


def fit_table(batches: int) -> str:
    from pvr_gym.baselines import train_bc
    from pvr_gym.data import collect_demos, extract_features
    from pvr_gym.encoders import load

    demos = collect_demos("BinPicking", n=25, image_size=224, render_profile="fast", camera="corner4")
    cache = extract_features(demos, load("efficientnet-lite2"), tokens=True)
    lines = [
        f"| AFA form | fit: {batches} batches of 64 | train MSE | held-out MSE |",
        "|---|---:|---:|---:|",
    ]
    for form in ("fast", "reference"):
        cfg = TrainConfig(
            head="afa", temporal="te", batch_size=64, n_batches=batches, seed=0, head_kwargs={"implementation": form}
        )
        _, stats = train_bc(demos, cache, cfg)
        lines.append(
            f"| {form} | {stats['train_seconds']:.1f} s | {stats['train_loss']:.4f} | {stats['val_loss']:.4f} |"
        )
        print(lines[-1], flush=True)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--fit", action="store_true", help="also time the AFA fit on real demo tokens, both forms")
    ap.add_argument("--batches", type=int, default=2000, help="batches of the --fit fits")
    args = ap.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads", flush=True)
    print(per_batch_table(args.batch, args.reps, args.rounds), flush=True)
    if args.fit:
        print(fit_table(args.batches))


if __name__ == "__main__":
    main()
