"""Train (or reuse) a policy on cached features, then evaluate it: the one path ``pvr-gym train`` and the
benchmark's jobs both take.

A BC policy (:class:`~pvr_gym.baselines.TrainConfig`) is fitted on one task's demos; the causal
transformer (:class:`~pvr_gym.baselines.transformer.CTConfig`) on every source's demos at once. Either
acts in the env its demos were recorded in (:func:`scene_options`), saved beside it in ``policy.json``,
and is evaluated in batched vector envs on each :class:`Evaluation`: a task, a named condition (env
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
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pvr_gym.env.config import PVREnvConfig

from .bc import TrainConfig
from .evaluate import EpisodeRecord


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
    """Fit ``cfg`` on ``sources`` (``(demos, features, horizon)`` per task; BC takes one) into ``out``, or,
    with ``reuse``, load the policy saved there; then run each of ``evaluations``.

    A reused BC policy must have been trained in the scene it is evaluated in (else ``ValueError``); an
    old full-pickle ``policy.pt`` is never unpickled but retrained (same seed, same bits).
    """
    from .bc import UnsafePolicyError, is_saved_policy, load_policy, scene_mismatch
    from .fit import fit_bc, fit_transformer
    from .transformer import ChunkingAgent, CTConfig, load_transformer

    observer = observer or Observer()
    out = Path(out)
    seconds: dict[str, float] = {}
    if not sources:
        raise ValueError("train_and_evaluate needs at least one (demos, features, horizon) source")
    tasks = [d.config["task"] for d, _, _ in sources]
    if isinstance(cfg, CTConfig):
        envs = {
            t: cfg.env_config(**scene_options(d, encoder, device), horizon=h)
            for t, (d, _, h) in zip(tasks, sources, strict=True)
        }
        model = None
        if reuse and is_saved_policy(out):
            model, saved = load_transformer(out)
            mismatch = [
                f"{t}: {problem}"
                for t, env in envs.items()
                for problem in scene_mismatch({"env": (saved.get("envs") or {}).get(t)}, env)
            ]
            if mismatch:
                raise ValueError(
                    f"{out} was trained in another scene than this evaluates in ({'; '.join(mismatch)}); "
                    "use another folder"
                )
            observer.loaded(out)
            stats = None
        else:
            observer.training(cfg.n_batches, f"{cfg.batch_size} windows")
            t0 = time.perf_counter()
            model, stats = fit_transformer(
                list(sources),
                cfg,
                out,
                {"tasks": tasks, "envs": {t: e.to_dict() for t, e in envs.items()}, **(meta or {})},
                on_batch=observer.batch,
            )
            seconds["train"] = time.perf_counter() - t0
            observer.trained(stats)
        policy = model

        def agent() -> Any:  # a fresh context per evaluation
            return ChunkingAgent(model)

    elif isinstance(cfg, TrainConfig):
        if len(sources) != 1:
            raise ValueError(f"BC trains on one task's demos; got {len(sources)} sources ({', '.join(tasks)})")
        demos, features, horizon = sources[0]
        if cfg.horizon != horizon:
            raise ValueError(f"TrainConfig.horizon {cfg.horizon} is not the source's horizon {horizon}")
        env = cfg.env_config(**scene_options(demos, encoder, device))
        envs = {tasks[0]: env}
        policy = None
        if reuse and is_saved_policy(out):
            try:
                policy, _, saved = load_policy(out)
            except UnsafePolicyError as exc:  # an old full-pickle file: never unpickled; retrain it (same bits)
                warnings.warn(f"retraining {out}: {exc}", stacklevel=2)
            else:
                mismatch = scene_mismatch(saved, env)
                if mismatch:
                    raise ValueError(
                        f"{out} was trained in another scene than this evaluates in ({'; '.join(mismatch)}); "
                        "use another folder"
                    )
                observer.loaded(out)
                stats = None
        if policy is None:
            observer.training(cfg.n_batches, str(cfg.batch_size))
            t0 = time.perf_counter()
            policy, stats = fit_bc(demos, features, cfg, out, env, device=device, on_batch=observer.batch, meta=meta)
            seconds["train"] = time.perf_counter() - t0
            observer.trained(stats)
        bc_policy = policy

        def agent() -> Any:  # stateless: the same policy serves every evaluation
            return bc_policy

    else:
        raise TypeError(f"cfg must be a TrainConfig (BC) or a CTConfig (causal transformer), got {type(cfg).__name__}")
    records = _evaluate_all(agent, envs, evaluations, num_envs, observer, seconds)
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
