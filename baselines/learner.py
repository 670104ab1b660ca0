"""Learners: what fits a policy on cached features, saves it, loads it back and acts, registered by name.

BC (``"bc"``, :class:`~pvr_gym.baselines.TrainConfig`) and the causal transformer (``"ct"``,
:class:`~pvr_gym.baselines.transformer.CTConfig`) implement :class:`Learner`; a config names its learner
(``cfg.learner``), so :func:`~pvr_gym.baselines.pipeline.train_and_evaluate` never switches on a type.
Both configs take their optimisation settings from :class:`OptimisationFields` and their observation's
time inputs from :class:`~pvr_gym.pvr_env.config.ObservationFields`, each declared once.

Examples:
    >>> from pvr_gym.baselines.learner import get_learner, learner_names
    >>> learner_names()
    ('bc', 'ct')
    >>> get_learner("bc").config_type.__name__
    'TrainConfig'
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from pvr_gym.pvr_env.config import PVREnvConfig

OnBatch = Callable[[int, float], None]
Source = tuple[Any, Any, int]  # (demos, feature cache, the task's horizon)

MAX_BATCHES = 10_000_000
MAX_BATCH_SIZE = 1 << 20


@dataclasses.dataclass(frozen=True)
class OptimisationFields:
    """The optimisation settings every learner takes, declared once (a learner's config may change a default).

    Attributes:
        lr: Adam's learning rate.
        batch_size: transitions (BC) or context windows (the transformer) per batch.
        n_batches: optimiser steps.
        seed: the training seed (initialisation, batch order, held-out split).
        val_fraction: share of demo episodes held out for the validation loss (at least 1 of >= 5).
    """

    lr: float = 1e-4
    batch_size: int = 256
    n_batches: int = 2000
    seed: int = 0
    val_fraction: float = 0.1

    def check_optimisation(self) -> None:
        """Refuse an optimisation setting no fit can use, naming it and the valid range."""
        if not (isinstance(self.lr, (int, float)) and math.isfinite(self.lr) and 0 < self.lr <= 10):
            raise ValueError(f"lr must be in (0, 10], got {self.lr!r}")
        if not 1 <= self.batch_size <= MAX_BATCH_SIZE:
            raise ValueError(f"batch_size must be in 1 .. {MAX_BATCH_SIZE:,}, got {self.batch_size!r}")
        if not 1 <= self.n_batches <= MAX_BATCHES:
            raise ValueError(f"n_batches must be in 1 .. {MAX_BATCHES:,}, got {self.n_batches!r}")
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"seed must be in 0 .. 2**32 - 1, got {self.seed!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction!r}")


class Learner(Protocol):
    """What a learner does for the pipeline; BC and the causal transformer implement it.

    ``scene`` maps a demo set to the env options it was recorded in (task, camera, PVR, ...).
    """

    @property
    def name(self) -> str:
        """The name a config gives as its ``learner``."""
        ...

    @property
    def config_type(self) -> type:
        """The learner's config dataclass."""
        ...

    def env_configs(
        self, sources: Sequence[Source], cfg: Any, scene: Callable[[Any], dict[str, Any]]
    ) -> dict[str, PVREnvConfig]:
        """Per task: the env the policy acts in (checks that ``sources`` suit this learner)."""
        ...

    def batch_label(self, cfg: Any) -> str:
        """What one batch holds, for progress lines (``"256"``, ``"64 windows"``)."""
        ...

    def fit(
        self,
        sources: Sequence[Source],
        cfg: Any,
        out: Path,
        envs: dict[str, PVREnvConfig],
        *,
        device: str,
        meta: dict[str, Any] | None,
        on_batch: OnBatch | None,
    ) -> tuple[Any, dict[str, Any]]:
        """Train on ``sources``, save into ``out`` with its curves; returns ``(policy, stats)``."""
        ...

    def load(self, out: Path, envs: dict[str, PVREnvConfig]) -> Any | None:
        """The policy saved in ``out``; ``ValueError`` if it was trained in another scene than ``envs``,
        ``None`` if it must be retrained (a file this version refuses to read)."""
        ...

    def agent(self, policy: Any) -> Any:
        """What acts in an evaluation (``predict`` / ``reset``): a fresh one per evaluation."""
        ...


_LEARNERS: dict[str, Learner] = {}
_BUILT_IN = ("pvr_gym.baselines.fit",)  # registers "bc" and "ct"


def register_learner(learner: Learner) -> Learner:
    """Add ``learner`` under ``learner.name`` (its config names it as ``learner``); returns it.

    >>> register_learner(MyLearner())  # doctest: +SKIP
    """
    if learner.name in _LEARNERS and _LEARNERS[learner.name] is not learner:
        raise ValueError(f"a learner named {learner.name!r} is registered already")
    if getattr(learner.config_type, "learner", None) != learner.name:
        raise ValueError(
            f"{learner.config_type.__name__}.learner must be {learner.name!r} to be trained by this learner"
        )
    _LEARNERS[learner.name] = learner
    return learner


def _load_built_ins() -> None:
    for module in _BUILT_IN:
        importlib.import_module(module)


def learner_names() -> tuple[str, ...]:
    """The registered learners' names."""
    _load_built_ins()
    return tuple(sorted(_LEARNERS))


def get_learner(name: str) -> Learner:
    """The learner registered as ``name``; an unknown name lists the valid ones."""
    _load_built_ins()
    try:
        return _LEARNERS[name]
    except KeyError:
        raise ValueError(f"unknown learner {name!r}; valid: {', '.join(sorted(_LEARNERS))}") from None


def learner_for(cfg: Any) -> Learner:
    """The learner ``cfg`` (a learner's config) belongs to."""
    name = getattr(type(cfg), "learner", None)
    if name is None:
        valid = ", ".join(get_learner(n).config_type.__name__ for n in learner_names())
        raise TypeError(f"{type(cfg).__name__} is not a learner's config (one with a 'learner' name): {valid}")
    return get_learner(name)


def learner_config(learner: str, **fields: Any) -> Any:
    """The config of learner ``learner`` from named fields (the rest at their defaults), checked by its
    ``validate``: the one way both ``pvr-gym train`` and the benchmark's jobs build a learner's config.

    >>> learner_config("ct", temporal="te", n_batches=100).batch_size  # the transformer's own default
    64
    """
    return build_config(get_learner(learner).config_type, **fields)


def build_config(cls: type, **fields: Any) -> Any:
    """``cls(**fields)`` checked by its ``validate``; a field ``cls`` does not have is refused, naming the
    ones it has (``learner_config`` with the class given: the CLI passes a learner's config class)."""
    import dataclasses

    valid = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(fields) - valid)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field {', '.join(unknown)}; its fields: {', '.join(sorted(valid))}")
    cfg = cls(**fields)
    cfg.validate()
    return cfg
