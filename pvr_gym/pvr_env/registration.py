"""Env ids: ``PVR-<Task>[-TE|-FLARE|-Stack][-<Perturbation>]-v0``, registered on ``import pvr_gym``.

``<Task>`` is a display name from the task table (``BinPicking``, ``PegInsertSide``, and every
other MetaWorld v3 task, e.g. ``SweepInto``). The optional temporal suffix picks the temporal
input: ``TE`` (the paper's temporal encoding), ``FLARE`` (latent-flow baseline) or ``Stack``
(feature stacking). The optional perturbation suffix (``Texture``, ``Light``, ``Camera``, ``Floor``,
``Wall``, ``Color``, ``Distractors``, ``Corruption``) renders held-out (eval-split) variations of that kind, new each episode; any
combination is available through ``perturbation="texture+light"`` (and ``split``, ``level``).

Examples:
    >>> import pvr_gym
    >>> "PVR-BinPicking-TE-v0" in pvr_gym.list_envs()
    True
    >>> pvr_gym.parse_env_id("PVR-PegInsertSide-FLARE-v0")
    {'task': 'PegInsertSide', 'temporal': 'flare'}
"""

from __future__ import annotations

import re

import gymnasium as gym

from pvr_gym.envs.perturbations import ID_SUFFIXES
from pvr_gym.envs.rendering import DEFAULT_RENDER_PROFILE
from pvr_gym.envs.tasks import PAPER_TASKS, all_tasks

TEMPORAL_SUFFIXES = {"": "none", "TE": "te", "FLARE": "flare", "Stack": "stack"}
_ID_RE = re.compile(
    r"^PVR-(?P<task>[A-Za-z0-9]+)(?:-(?P<temporal>TE|FLARE|Stack))?(?:-(?P<perturbation>[A-Za-z]+))?-v0$"
)
_REGISTERED: list[str] = []


def env_id(task: str, temporal: str = "none", perturbation: str | None = None) -> str:
    """``env_id("BinPicking", "te", "texture")`` -> ``'PVR-BinPicking-TE-Texture-v0'``."""
    suffix = {v: k for k, v in TEMPORAL_SUFFIXES.items()}[temporal]
    pert = {v: k for k, v in ID_SUFFIXES.items()}[perturbation] if perturbation else ""
    return f"PVR-{task}{'-' + suffix if suffix else ''}{'-' + pert if pert else ''}-v0"


def parse_env_id(env_id_: str) -> dict[str, str]:
    """Split a ``PVR-*`` id into its parts; raises ``ValueError`` naming the valid grammar and tasks."""
    m = _ID_RE.match(env_id_)
    tasks = all_tasks()
    if (
        not m
        or m.group("task") not in tasks
        or (m.group("perturbation") and m.group("perturbation") not in ID_SUFFIXES)
    ):
        paper = ", ".join(t.display_name for t in PAPER_TASKS)
        raise ValueError(
            f"{env_id_!r} is not a pvr-gym env id. Grammar: PVR-<Task>[-TE|-FLARE|-Stack][-<Perturbation>]-v0 "
            f"with <Perturbation> one of {', '.join(ID_SUFFIXES)}; paper tasks: {paper} "
            f"(all {len(tasks)} MetaWorld v3 tasks work; see pvr_gym.list_envs())"
        )
    out = {"task": m.group("task"), "temporal": TEMPORAL_SUFFIXES[m.group("temporal") or ""]}
    if m.group("perturbation"):
        out["perturbation"] = ID_SUFFIXES[m.group("perturbation")]
    return out


def register_envs() -> None:
    """Register every ``PVR-*`` id with Gymnasium (idempotent)."""
    if _REGISTERED:
        return
    for task in all_tasks():
        for temporal in TEMPORAL_SUFFIXES.values():
            for perturbation in (None, *ID_SUFFIXES.values()):
                id_ = env_id(task, temporal, perturbation)
                kwargs = {"task": task, "temporal": temporal, "render_profile": DEFAULT_RENDER_PROFILE}
                if perturbation:
                    kwargs.update(perturbation=perturbation, split="eval")
                gym.register(
                    id=id_,
                    entry_point="pvr_gym.pvr_env.factory:make_pvr_env",
                    vector_entry_point="pvr_gym.pvr_env.vector:make_pvr_vector_env",
                    kwargs=kwargs,
                )
                _REGISTERED.append(id_)


def list_envs(paper_only: bool = False) -> list[str]:
    """All registered ``PVR-*`` ids (or only the paper's 10 tasks), sorted."""
    register_envs()
    if paper_only:
        names = {t.display_name for t in PAPER_TASKS}
        return sorted(i for i in _REGISTERED if parse_env_id(i)["task"] in names)
    return sorted(_REGISTERED)
