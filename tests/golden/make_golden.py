"""Regenerate the golden render thumbnails: ``python tests/golden/make_golden.py``.

Run it only when a render change is intended (new MetaWorld/MuJoCo release, new profile); look
at the frames it writes to ``tests/golden/*.png`` before committing the new JSON.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pvr_gym.envs import CAMERAS, MetaWorldPixelEnv  # noqa: E402

from conftest import thumbnail  # noqa: E402

CASES = [("BinPicking", cam, "fast") for cam in CAMERAS] + [("BinPicking", "corner4", "benchmark")]


def render_case(task: str, camera: str, profile: str) -> np.ndarray:
    env = MetaWorldPixelEnv(task, camera=camera, render_profile=profile)
    obs, _ = env.reset(seed=0)
    env.close()
    return obs["image"]


def main() -> None:
    out = {}
    here = Path(__file__).parent
    for task, cam, profile in CASES:
        frame = render_case(task, cam, profile)
        out[f"{task}/{cam}/{profile}"] = np.round(thumbnail(frame), 2).tolist()
        try:
            import cv2

            cv2.imwrite(str(here / f"{task}-{cam}-{profile}.png"), frame[..., ::-1])
        except ImportError:
            pass
    (here / "renders.json").write_text(json.dumps(out))
    print(f"wrote {len(out)} golden thumbnails")


if __name__ == "__main__":
    main()
