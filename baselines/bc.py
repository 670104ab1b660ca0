"""Behaviour cloning on cached PVR features, through ``imitation``'s BC.

The training observations are built from the feature cache exactly as the env builds them at
evaluation time (same keys, TE of the step index, FLARE / stacking over the episode's history), so a
policy trained here runs in ``gym.make("PVR-...")`` unchanged.

Defaults (documented, all configurable): MLP 512-256-128 with ReLU after the head, Adam lr 1e-4,
batch 256, 2000 batches, the paper's L2 (MSE) action loss on the policy's mean action (``loss="nll"``
gives imitation's default likelihood loss).

Example:
    >>> policy, stats = train_bc(demos, cache, TrainConfig(head="afa", temporal="te", seed=0))
    >>> save_policy("runs/afa-te-0", policy, config)
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from pvr_gym.config import PVREnvConfig
from pvr_gym.observation import ObservationBuilder

from .heads import get_head, needs_tokens

_ENV_DEFAULTS = PVREnvConfig()

LOSSES = ("mse", "nll")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """BC settings. ``temporal``/``te_*``/``progress``/``history`` must match the evaluation env."""

    head: str = "global"
    temporal: str = "none"
    te_frequencies: int = _ENV_DEFAULTS.te_frequencies
    te_scale: float = _ENV_DEFAULTS.te_scale
    te_mode: str = _ENV_DEFAULTS.te_mode
    progress: bool = False
    history: int = _ENV_DEFAULTS.history
    horizon: int = 175
    loss: str = "mse"
    lr: float = 1e-4
    batch_size: int = 256
    n_batches: int = 2000
    net_arch: tuple[int, ...] = (512, 256, 128)
    head_kwargs: dict = dataclasses.field(default_factory=dict)
    seed: int = 0

    def validate(self) -> None:
        get_head(self.head)
        if self.loss not in LOSSES:
            raise ValueError(f"unknown loss {self.loss!r}; valid: {', '.join(LOSSES)}")
        if self.temporal not in ("none", "te", "flare", "stack"):
            raise ValueError(f"unknown temporal mode {self.temporal!r}; valid: none, te, flare, stack")

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` options whose observation matches this training config."""
        return dict(
            temporal=self.temporal,
            tokens=needs_tokens(self.head),
            te_frequencies=self.te_frequencies,
            te_scale=self.te_scale,
            te_mode=self.te_mode,
            progress=self.progress,
            history=self.history,
            horizon=self.horizon,
        )

    def env_config(self, **options: Any) -> PVREnvConfig:
        """The env config whose observation matches this training config (``options``: task, pvr, ...)."""
        return PVREnvConfig.from_kwargs(**{**options, **self.env_kwargs()})


def observation_builder(cfg: TrainConfig, global_dim: int, token_shape: tuple[int, int] | None = None):
    """The :class:`~pvr_gym.observation.ObservationBuilder` the evaluation env uses for ``cfg``."""
    env_cfg = cfg.env_config()
    if not needs_tokens(cfg.head):
        token_shape = None
    elif token_shape is None:  # the shape only sizes the space; offline episodes pass tokens explicitly
        env_cfg = env_cfg.replace(tokens=False)
    return ObservationBuilder(env_cfg, global_dim, token_shape)


def episode_observations(global_: np.ndarray, proprio: np.ndarray, cfg: TrainConfig) -> dict[str, np.ndarray]:
    """The env's observations for one episode (``[T, ...]`` arrays) from its cached features (no tokens)."""
    builder = observation_builder(cfg, np.asarray(global_).shape[1])
    return builder.episode(global_, proprio)


class FeatureTransitions:
    """(observation, action) pairs of a demo set from its feature cache, served as shuffled batches.

    Iterating yields one epoch of ``{"obs": DictObs, "acts": array}`` batches of exactly
    ``batch_size`` (the form ``imitation``'s BC accepts as ``demonstrations``). Tokens stay
    memory-mapped and are read per batch.
    """

    def __init__(self, demos, cache, cfg: TrainConfig):
        self.cfg = cfg
        obs, acts, rows = [], [], []
        for i, episode in enumerate(demos.episodes()):
            sl = cache.episode_slice(i)
            T = len(episode["actions"])  # the last frame has no action
            ep_obs = episode_observations(cache.global_[sl], episode["proprio"], cfg)
            obs.append({k: v[:T] for k, v in ep_obs.items()})
            acts.append(episode["actions"])
            rows.append(np.arange(sl.start, sl.start + T))
        self.obs = {k: np.concatenate([o[k] for o in obs]) for k in obs[0]}
        self._pvr_width = cfg.history if cfg.temporal in ("flare", "stack") else 1
        self.acts = np.concatenate(acts).astype(np.float32)
        self.rows = np.concatenate(rows)
        self.tokens = cache.tokens if needs_tokens(cfg.head) else None
        if self.tokens is None and needs_tokens(cfg.head):
            raise ValueError(f"head {cfg.head!r} needs tokens: extract the features with tokens=True")
        self.rng = np.random.default_rng(cfg.seed)
        if len(self.acts) < cfg.batch_size:
            raise ValueError(f"{len(self.acts)} transitions are fewer than batch_size {cfg.batch_size}")

    def __len__(self) -> int:
        return len(self.acts)

    def batch(self, idx: np.ndarray) -> dict[str, Any]:
        from imitation.data.types import DictObs

        obs = {k: v[idx] for k, v in self.obs.items()}
        if self.tokens is not None:
            order = np.argsort(self.rows[idx])  # sorted reads from the memory map
            toks = np.empty((len(idx), *self.tokens.shape[1:]), np.float32)
            toks[order] = self.tokens[self.rows[idx][order]]
            obs["tokens"] = toks
        return {"obs": DictObs(obs), "acts": self.acts[idx]}

    def __iter__(self):
        perm = self.rng.permutation(len(self))
        for start in range(0, len(perm) - self.cfg.batch_size + 1, self.cfg.batch_size):
            yield self.batch(perm[start : start + self.cfg.batch_size])

    def observation_space(self) -> gym.spaces.Dict:
        """The evaluation env's observation space for this config (the shared observation builder's)."""
        tokens = tuple(self.tokens.shape[1:]) if self.tokens is not None else None
        return observation_builder(self.cfg, self.obs["pvr"].shape[1] // self._pvr_width, tokens).observation_space


class MSELossCalculator:
    """The paper's L2 action loss on the policy's mean action, in imitation's BC loss interface."""

    def __call__(self, policy, obs, acts):
        from imitation.algorithms.bc import BCTrainingMetrics

        dist = policy.get_distribution(obs)
        mean = dist.distribution.mean
        loss = torch.mean((mean - acts) ** 2)
        zero = torch.zeros((), device=loss.device)
        return BCTrainingMetrics(
            neglogp=zero, entropy=None, ent_loss=zero, prob_true_act=zero, l2_norm=zero, l2_loss=zero, loss=loss
        )


def make_policy(observation_space: gym.spaces.Dict, cfg: TrainConfig):
    """An SB3 ``ActorCriticPolicy`` with the chosen head as its features extractor."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    return ActorCriticPolicy(
        observation_space,
        action_space,
        lr_schedule=lambda _: cfg.lr,
        net_arch=dict(pi=list(cfg.net_arch), vf=[64]),
        activation_fn=torch.nn.ReLU,
        features_extractor_class=get_head(cfg.head),
        features_extractor_kwargs=dict(cfg.head_kwargs),
    )


def train_bc(demos, cache, cfg: TrainConfig, progress=None, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Train a BC policy on cached features with ``imitation``; returns the policy and timing/loss stats."""
    try:
        from imitation.algorithms import bc
    except ImportError as exc:
        raise ImportError(
            "imitation is not installed; run `bash scripts/setup.sh` (it installs imitation==1.0.1 with --no-deps, "
            "since its metadata pins gymnasium 0.29)"
        ) from exc
    cfg.validate()
    torch.manual_seed(cfg.seed)
    data = FeatureTransitions(demos, cache, cfg)
    space = data.observation_space()
    policy = make_policy(space, cfg)
    from imitation.util import logger as imit_logger

    trainer = bc.BC(
        custom_logger=imit_logger.configure(folder=None, format_strs=[]),
        observation_space=space,
        action_space=policy.action_space,
        policy=policy,
        demonstrations=data,
        rng=np.random.default_rng(cfg.seed),
        batch_size=cfg.batch_size,
        optimizer_kwargs={"lr": cfg.lr},
        device=device,
    )
    if cfg.loss == "mse":
        trainer.loss_calculator = MSELossCalculator()
    losses: list[float] = []
    trainer.loss_calculator = _Recording(trainer.loss_calculator, losses)
    start = time.perf_counter()
    with warnings.catch_warnings():  # imitation's logger converts the loss tensors with float(); harmless
        warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad")
        trainer.train(n_batches=cfg.n_batches, progress_bar=progress is not None, log_interval=10**9)
    seconds = time.perf_counter() - start
    return trainer.policy, {
        "train_seconds": seconds,
        "transitions": len(data),
        "batches": cfg.n_batches,
        "loss_first": float(np.mean(losses[:20])),
        "loss_last": float(np.mean(losses[-20:])),
    }


class _Recording:
    def __init__(self, inner, sink: list[float]):
        self.inner, self.sink = inner, sink

    def __call__(self, policy, obs, acts):
        metrics = self.inner(policy, obs, acts)
        self.sink.append(float(metrics.loss.detach()))
        return metrics


def save_policy(folder: str | Path, policy, cfg: TrainConfig, meta: dict[str, Any] | None = None) -> Path:
    """Save an SB3 policy (``policy.pt``) and its configs (``policy.json``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    policy.save(str(folder / "policy.pt"))
    (folder / "policy.json").write_text(json.dumps({"train": dataclasses.asdict(cfg), **(meta or {})}, indent=1))
    return folder


def load_policy(folder: str | Path):
    """Load what :func:`save_policy` wrote: ``(policy, TrainConfig, meta)``."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    folder = Path(folder)
    meta = json.loads((folder / "policy.json").read_text())
    train = meta.pop("train")
    train["net_arch"] = tuple(train["net_arch"])
    return ActorCriticPolicy.load(str(folder / "policy.pt"), device="cpu"), TrainConfig(**train), meta
