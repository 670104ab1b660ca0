"""``loss_curves.png``: the training curves of a results folder's policies (``pvr-gym report`` draws it).

Each policy folder (``policies/<task>/<method>/seed<k>/``) holds ``progress.csv``
(:mod:`pvr_gym.baselines.curves`); one panel per task, one colour per method, the per-batch training
loss as a moving average (solid) and the held-out loss at its evaluation points (dashed, dots), so
over-fitting shows as a falling solid line over a flat or rising dashed one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PLOT_FILE = "loss_curves.png"
SMOOTH = 20  # batches in the training loss's moving average


def policy_curves(folder: str | Path) -> dict[tuple[str, str, str], dict]:
    """``{(task, method, seed): curves}`` for every policy of the results folder that has curves."""
    from ..baselines.curves import CURVES_CSV, read_curves

    out = {}
    for csv_path in sorted((Path(folder) / "policies").glob(f"*/*/*/{CURVES_CSV}")):
        pdir = csv_path.parent
        curves = read_curves(pdir)
        if curves and curves["train"]:
            out[(pdir.parent.parent.name, pdir.parent.name, pdir.name)] = curves
    return out


def _smooth(values: list[float], k: int = SMOOTH) -> np.ndarray:
    v = np.asarray(values, float)
    if len(v) < k:
        return v
    c = np.cumsum(np.insert(v, 0, 0.0))
    return np.concatenate([c[1:k] / np.arange(1, k), (c[k:] - c[:-k]) / k])  # ramps up over the first k


def plot_loss_curves(folder: str | Path, out: str | Path | None = None) -> Path | None:
    """Draw ``loss_curves.png`` into ``out`` (default: the folder); ``None`` when no policy has curves
    (a folder trained before curves were written)."""
    curves = policy_curves(folder)
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({t for t, _, _ in curves})
    methods = sorted({m for _, m, _ in curves})
    colours = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(6.5, 5 * len(tasks)), 4.0), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for (t, method, seed), c in sorted(curves.items()):
            if t != task:
                continue
            label = method if seed == "seed0" else None
            ax.plot(c["batch"], _smooth(c["train"]), color=colours[method], lw=1.2, label=label and f"{label} train")
            if c["val"]:
                b, v = zip(*c["val"], strict=True)
                ax.plot(b, v, "--o", color=colours[method], ms=2.5, lw=1, label=label and f"{label} held-out")
        ax.set_yscale("log")
        ax.set_title(task)
        ax.set_xlabel("batch")
        ax.set_ylabel("action MSE")
        ax.grid(alpha=0.3, which="both")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"{Path(folder).name}: training loss (moving average of {SMOOTH} batches)\nand held-out loss (dots)",
        fontsize=10,
    )
    from pvr_gym.figures import save_figure

    return save_figure(fig, Path(out or folder) / PLOT_FILE)
