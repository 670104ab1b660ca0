"""Train (or reuse) a policy on cached features, then evaluate it: the one path ``pvr-gym train`` and the
benchmark's jobs both take.

The config names its learner (:mod:`~pvr_gym.baselines.learner`): a BC policy
(:class:`~pvr_gym.baselines.TrainConfig`) is fitted on one task's demos, the causal transformer
(:class:`~pvr_gym.baselines.transformer.CTConfig`) on every source's demos at once. Either acts in the env
its demos were recorded in (:func:`scene_options`), saved beside it in ``policy.json``, and is evaluated in batched vector envs on each :class:`Evaluation`: a task, a named condition (env
overrides such as a perturbation) and the starts.

Examples:
    >>> result = train_and_evaluate(
    ...     [(demos, cache, 150)], TrainConfig(temporal="te", horizon=150), "runs/bc",
    ...     [Evaluation("BinPicking", seeds=(0, 1, 2))], encoder=enc)  # doctest: +SKIP
    >>> [r.success for r in result.records[("BinPicking", "clean")]]  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pvr_gym.pvr_env.config import PVREnvConfig

from .evaluate import EpisodeRecord
from .learner import learner_for


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Episodes to evaluate on: ``task`` from ``seeds`` in the condition ``condition`` (its env overrides)."""

    task: str
    seeds: tuple[int, ...]
    condition: str = "clean"
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)


class Observer:
    """What :func:`train_and_evaluate` reports while it runs; every hook here does nothing."""

    def training(self, n_batches: int, batch: str) -> None:
        """A fit starts: ``n_batches`` batches of ``batch`` (e.g. ``"256"`` or ``"64 windows"``)."""

    def batch(self, i: int, loss: float) -> None:
        """Batch ``i`` of the fit ended with this loss."""

    def trained(self, stats: dict[str, Any]) -> None:
        """The fit ended; ``stats`` has ``train_loss``, ``val_loss``, ``train_seconds``, ..."""

    def loaded(self, folder: Path) -> None:
        """A saved policy in ``folder`` is reused: nothing is trained."""

    def evaluating(self, evaluation: Evaluation) -> None:
        """``evaluation``'s episodes start."""

    def episodes(self, evaluation: Evaluation, records: list[EpisodeRecord]) -> None:
        """Some of ``evaluation``'s episodes ended (called as they end: a caller logs them at once)."""

    def evaluated(self, evaluation: Evaluation, records: list[EpisodeRecord], seconds: float) -> None:
        """Every episode of ``evaluation`` ended."""


@dataclasses.dataclass
class TrainedPolicy:
    """The outcome of :func:`train_and_evaluate`."""

    policy: Any  # the SB3 policy (BC) or the CausalTransformer (which a ChunkingAgent runs)
    env_configs: dict[str, PVREnvConfig]  # per task: the env the policy acts in
    stats: dict[str, Any] | None  # the fit's; None when a saved policy was reused
    records: dict[tuple[str, str], list[EpisodeRecord]]  # (task, condition) -> episodes
    seconds: dict[str, float]  # wall seconds per stage run ("train", "evaluate")


def scene_options(demos, encoder, device: str = "cpu") -> dict[str, Any]:
    """The env options a policy trained on ``demos``' features from ``encoder`` acts with: the demos' task,
    camera, image size and render profile; the encoder's PVR, dtype and runtime."""
    c = demos.config
    return dict(
        task=c["task"],
        pvr=encoder.name,
        device=device,
        dtype=encoder.dtype_name,
        runtime=encoder.runtime,
        camera=c["camera"],
        image_size=c["image_size"],
        render_profile=c["render_profile"],
    )


def train_and_evaluate(
    sources: Sequence[tuple[Any, Any, int]],
    cfg,
    out: str | Path,
    evaluations: Sequence[Evaluation] = (),
    *,
    encoder,
    device: str = "cpu",
    num_envs: int = 2,
    meta: dict[str, Any] | None = None,
    reuse: bool = False,
    observer: Observer | None = None,
) -> TrainedPolicy:
    """Fit ``cfg`` (a learner's config) on ``sources`` (``(demos, features, horizon)`` per task; BC takes
    one) into ``out``, or, with ``reuse``, load the policy saved there; then run each of ``evaluations``.

    A reused policy must have been trained in the scene it is evaluated in (else ``ValueError``); an
    old full-pickle BC ``policy.pt`` is never unpickled but retrained (same seed, same bits).
    """
    from .bc import is_saved_policy

    observer = observer or Observer()
    out = Path(out)
    seconds: dict[str, float] = {}
    if not sources:
        raise ValueError("train_and_evaluate needs at least one (demos, features, horizon) source")
    learner = learner_for(cfg)
    envs = learner.env_configs(sources, cfg, lambda demos: scene_options(demos, encoder, device))
    policy = learner.load(out, envs) if reuse and is_saved_policy(out) else None
    stats = None
    if policy is None:
        observer.training(cfg.n_batches, learner.batch_label(cfg))
        t0 = time.perf_counter()
        policy, stats = learner.fit(sources, cfg, out, envs, device=device, meta=meta, on_batch=observer.batch)
        seconds["train"] = time.perf_counter() - t0
        observer.trained(stats)
    else:
        observer.loaded(out)
    records = _evaluate_all(lambda: learner.agent(policy), envs, evaluations, num_envs, observer, seconds)
    return TrainedPolicy(policy, envs, stats, records, seconds)


def _evaluate_all(agent, envs, evaluations, num_envs, observer, seconds) -> dict[tuple[str, str], list]:
    from .evaluate import evaluate

    out = {}
    for e in evaluations:
        if e.task not in envs:
            raise ValueError(f"evaluation task {e.task!r} is not one the policy was trained on: {', '.join(envs)}")
        observer.evaluating(e)
        records, secs = evaluate(
            agent(),
            envs[e.task].replace(**e.overrides),
            list(e.seeds),
            num_envs=num_envs,
            on_records=functools.partial(observer.episodes, e),
        )
        seconds["evaluate"] = seconds.get("evaluate", 0.0) + secs
        out[(e.task, e.condition)] = records
        observer.evaluated(e, records, secs)
    return out
