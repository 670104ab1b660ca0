"""``pvr-gym gallery``: a PNG grid of what each perturbation looks like (task x perturbation),
and what each costs per reset."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pvr_gym.defaults import DEFAULT_RENDER_PROFILE


def _label(img: np.ndarray, text: str) -> np.ndarray:
    import cv2

    out = img.copy()
    cv2.rectangle(out, (0, 0), (out.shape[1], 16), (0, 0, 0), -1)
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def resolve_tasks(spec: str) -> list[str]:
    from pvr_gym.envs.tasks import PAPER_TASKS, get_task

    if spec == "all":
        return [t.display_name for t in PAPER_TASKS]
    return [get_task(name.strip()).display_name for name in spec.split(",")]


def make_gallery(
    tasks: list[str],
    perturbations: list[str],
    out: str | Path,
    split: str = "eval",
    level: str = "medium",
    seed: int = 0,
    render_profile: str = DEFAULT_RENDER_PROFILE,
    size: int = 224,
    cost_resets: int = 5,
) -> dict[str, float]:
    """Write the grid to ``out``; return the mean ms per reset of each scene on the first task.

    Row r uses reset seed ``seed + r``, so rows show different starts and perturbation values."""
    import cv2

    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    rows, costs = [], {}
    for row, task in enumerate(tasks):
        tiles = []
        for name in [None, *perturbations]:
            env = MetaWorldPixelEnv(
                task, perturbation=name, split=split, level=level, render_profile=render_profile, image_size=size
            )
            frame = env.reset(seed=seed + row)[0]["image"]  # one start (and set of values) per task row
            if row == 0 and cost_resets:
                start = time.perf_counter()
                for i in range(cost_resets):
                    env.reset(seed=seed + 1 + i)
                costs[name or "clean"] = (time.perf_counter() - start) / cost_resets * 1000
            env.close()
            tiles.append(_label(frame, f"{task} / {name or 'clean'}"))
        rows.append(np.concatenate(tiles, axis=1))
    grid = np.concatenate(rows, axis=0)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), grid[..., ::-1]):
        raise ValueError(f"could not write {out!r} (is the extension .png?)")
    return costs
