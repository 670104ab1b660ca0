"""Training curves of a policy folder: per-batch training loss and a periodic held-out loss.

Written with stable-baselines3's logger (the formats SB3 and ``imitation`` users open): ``progress.csv``
(columns ``train/batch``, ``train/loss``, ``val/loss``; the held-out loss is blank between evaluations)
and TensorBoard event files, so ``tensorboard --logdir results/quick-efficientnet-lite2/policies`` shows
every policy of a results folder.

Examples:
    >>> write_curves("runs/p", [0.5, 0.4, 0.3], [(1, 0.6), (3, 0.45)])  # doctest: +SKIP
    >>> read_curves("runs/p")["val"]  # doctest: +SKIP
    [(1, 0.6), (3, 0.45)]
"""

from __future__ import annotations

import csv
from pathlib import Path

CURVES_CSV = "progress.csv"  # SB3's name for its CSV log
VAL_EVERY = 100  # batches between held-out evaluations (and at the first batch)


def write_curves(folder: str | Path, train: list[float], val: list[tuple[int, float]]) -> Path:
    """Write ``train[i]`` (the loss of batch ``i + 1``) and ``val`` (``(batch, loss)`` pairs) to
    ``folder`` as ``progress.csv`` plus TensorBoard events; returns the CSV's path."""
    from stable_baselines3.common.logger import configure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for old in [folder / CURVES_CSV, *folder.glob("events.out.tfevents.*")]:
        old.unlink(missing_ok=True)  # a rewritten curve replaces the old one (SB3's CSV writer would append)
    held_out = dict(val)
    logger = configure(str(folder), ["csv", "tensorboard"])
    try:
        for i, loss in enumerate(train, start=1):
            logger.record("train/batch", i)
            logger.record("train/loss", float(loss))
            if i in held_out:
                logger.record("val/loss", float(held_out[i]))
            logger.dump(step=i)
    finally:
        logger.close()
    return folder / CURVES_CSV


def read_curves(folder: str | Path) -> dict[str, list] | None:
    """``{"batch": [...], "train": [...], "val": [(batch, loss), ...]}`` from a policy folder's
    ``progress.csv``, or ``None`` when it has none (a policy trained before curves were written)."""
    path = Path(folder) / CURVES_CSV
    if not path.exists():
        return None
    batch, train, val = [], [], []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            b = int(float(row["train/batch"]))
            batch.append(b)
            train.append(float(row["train/loss"]))
            if row.get("val/loss"):
                val.append((b, float(row["val/loss"])))
    return {"batch": batch, "train": train, "val": val}
