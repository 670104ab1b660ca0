"""The task table: the paper's 10 MetaWorld v3 tasks with their horizons, every other v3 task with a horizon
measured on dev starts, and name lookup.

Examples:
    >>> from pvr_gym.envs.tasks import get_task
    >>> get_task("BinPicking").env_name
    'bin-picking-v3'
    >>> get_task("bin-picking").horizon
    175
"""

from __future__ import annotations

import dataclasses
import functools
import re

DEFAULT_CAMERA = "corner4"
DEFAULT_RESOLUTION = 224


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One MetaWorld task as pvr-gym runs it.

    Attributes:
        display_name: CamelCase name used in env ids (``PVR-<display_name>-v0``).
        env_name: MetaWorld v3 name, e.g. ``bin-picking-v3``.
        horizon: steps per episode (the paper's horizons, inferred from its videos; for the other tasks
            :data:`MEASURED_HORIZONS`).
        camera: default camera; ``corner*`` cameras are turned upright by the pixel env.
        resolution: default square image size in pixels.
        paper: whether the task is one of the paper's 10.
    """

    display_name: str
    env_name: str
    horizon: int = 175
    camera: str = DEFAULT_CAMERA
    resolution: int = DEFAULT_RESOLUTION
    paper: bool = False


PAPER_TASKS: tuple[TaskSpec, ...] = (
    TaskSpec("Assembly", "assembly-v3", 175, paper=True),
    TaskSpec("CoffeePull", "coffee-pull-v3", 175, paper=True),
    TaskSpec("ButtonPressWall", "button-press-wall-v3", 125, paper=True),
    TaskSpec("PickPlaceWall", "pick-place-wall-v3", 175, paper=True),
    TaskSpec("BinPicking", "bin-picking-v3", 175, paper=True),
    TaskSpec("DrawerOpen", "drawer-open-v3", 125, paper=True),
    TaskSpec("PegInsertSide", "peg-insert-side-v3", 175, paper=True),
    TaskSpec("ShelfPlace", "shelf-place-v3", 175, paper=True),
    TaskSpec("Disassemble", "disassemble-v3", 175, paper=True),
    TaskSpec("BoxClose", "box-close-v3", 175, paper=True),
)


# Horizons of the 40 tasks the paper's table does not cover, chosen on dev starts (scripts/task_horizons.py;
# every start's steps in docs/task-horizons.json, 2026-12-22): the scripted expert's 95th-percentile steps to
# success at MetaWorld's own limit (500) times 1.47, the paper's median horizon / p95 ratio on its 10 tasks
# (0.95-2.06), rounded up to a multiple of 25, at least 100 and at most 500. The camera stays DEFAULT_CAMERA.
MEASURED_HORIZONS: dict[str, int] = {
    "Basketball": 175,
    "ButtonPress": 100,
    "ButtonPressTopdown": 125,
    "ButtonPressTopdownWall": 100,
    "CoffeeButton": 100,
    "CoffeePush": 100,
    "DialTurn": 125,
    "DoorClose": 125,
    "DoorLock": 200,
    "DoorOpen": 200,
    "DoorUnlock": 100,
    "DrawerClose": 125,
    "FaucetClose": 100,
    "FaucetOpen": 100,
    "Hammer": 125,
    "HandInsert": 125,
    "HandlePress": 100,
    "HandlePressSide": 100,
    "HandlePull": 200,
    "HandlePullSide": 175,
    "LeverPull": 150,
    "PegUnplugSide": 225,
    "PickOutOfHole": 200,
    "PickPlace": 100,
    "PlateSlide": 100,
    "PlateSlideBack": 125,
    "PlateSlideBackSide": 100,
    "PlateSlideSide": 100,
    "Push": 125,
    "PushBack": 500,
    "PushWall": 150,
    "Reach": 100,
    "ReachWall": 100,
    "Soccer": 175,
    "StickPull": 225,
    "StickPush": 125,
    "Sweep": 150,
    "SweepInto": 100,
    "WindowClose": 150,
    "WindowOpen": 150,
}


# MetaWorld 3.1.1's v3 task names (metaworld.env_dict.ALL_V3_ENVIRONMENTS; a test keeps them in sync),
# listed here so that registering env ids does not import MetaWorld and MuJoCo.
METAWORLD_V3_TASKS: tuple[str, ...] = (
    "assembly-v3",
    "basketball-v3",
    "bin-picking-v3",
    "box-close-v3",
    "button-press-topdown-v3",
    "button-press-topdown-wall-v3",
    "button-press-v3",
    "button-press-wall-v3",
    "coffee-button-v3",
    "coffee-pull-v3",
    "coffee-push-v3",
    "dial-turn-v3",
    "disassemble-v3",
    "door-close-v3",
    "door-lock-v3",
    "door-open-v3",
    "door-unlock-v3",
    "hand-insert-v3",
    "drawer-close-v3",
    "drawer-open-v3",
    "faucet-open-v3",
    "faucet-close-v3",
    "hammer-v3",
    "handle-press-side-v3",
    "handle-press-v3",
    "handle-pull-side-v3",
    "handle-pull-v3",
    "lever-pull-v3",
    "pick-place-wall-v3",
    "pick-out-of-hole-v3",
    "pick-place-v3",
    "plate-slide-v3",
    "plate-slide-side-v3",
    "plate-slide-back-v3",
    "plate-slide-back-side-v3",
    "peg-insert-side-v3",
    "peg-unplug-side-v3",
    "soccer-v3",
    "stick-push-v3",
    "stick-pull-v3",
    "push-v3",
    "push-wall-v3",
    "push-back-v3",
    "reach-v3",
    "reach-wall-v3",
    "shelf-place-v3",
    "sweep-into-v3",
    "sweep-v3",
    "window-open-v3",
    "window-close-v3",
)


def camel_case(env_name: str) -> str:
    """``'peg-insert-side-v3'`` -> ``'PegInsertSide'``."""
    stem = re.sub(r"-v\d+$", "", env_name)
    return "".join(part.capitalize() for part in stem.split("-"))


def _normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", re.sub(r"-v\d+$", "", name.lower()))


@functools.cache
def all_tasks() -> dict[str, TaskSpec]:
    """Every MetaWorld v3 task, keyed by display name; the paper's 10 carry their own defaults."""
    tasks = {t.display_name: t for t in PAPER_TASKS}
    for env_name in METAWORLD_V3_TASKS:
        name = camel_case(env_name)
        spec = TaskSpec(name, env_name, horizon=MEASURED_HORIZONS.get(name, 175))
        tasks.setdefault(spec.display_name, spec)
    return tasks


def get_task(name: str | TaskSpec) -> TaskSpec:
    """Look a task up by display name (``BinPicking``) or MetaWorld name (``bin-picking-v3``); a spec is returned as is.

    Raises:
        ValueError: unknown task; the message lists the valid names.
    """
    if isinstance(name, TaskSpec):
        return name
    key = _normalise(name)
    for spec in all_tasks().values():
        if _normalise(spec.display_name) == key or _normalise(spec.env_name) == key:
            return spec
    paper = ", ".join(t.display_name for t in PAPER_TASKS)
    others = ", ".join(sorted(t for t in all_tasks() if t not in {p.display_name for p in PAPER_TASKS}))
    raise ValueError(f"unknown task {name!r}. The paper's tasks: {paper}. Other MetaWorld v3 tasks: {others}.")
