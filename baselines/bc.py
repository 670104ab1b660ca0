"""Behaviour cloning on cached PVR features, through ``imitation``'s BC.

The training observations are built from the feature cache exactly as the env builds them at
evaluation time (same keys, TE of the step index, FLARE / stacking over the episode's history), so a
policy trained here runs in ``gym.make("PVR-...")`` unchanged.

Defaults (documented, all configurable): MLP 512-256-128 with ReLU after the head, Adam lr 1e-4,
batch 256, 2000 batches, the paper's L2 (MSE) action loss on the policy's mean action (``loss="nll"``
gives imitation's default likelihood loss).

Examples:
    >>> policy, stats = train_bc(demos, cache, TrainConfig(head="afa", temporal="te", seed=0))
    >>> save_policy("runs/afa-te-0", policy, config)
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from pvr_gym.atomic import atomic_write_text
from pvr_gym.encoders.base import check_token_layout
from pvr_gym.pvr_env.config import TEMPORAL_MODES, ObservationFields, PVREnvConfig
from pvr_gym.pvr_env.observation import ObservationBuilder

from .heads import get_head, needs_tokens
from .learner import OptimisationFields

LOSSES = ("mse", "nll")
POLICY_FILE = "policy.json"  # a policy folder's configs; written last, so its presence means complete
TOKENS_IN_RAM_BYTES = 2 << 30  # above this, training reads tokens from the memory map per batch


@dataclasses.dataclass(frozen=True)
class TrainConfig(ObservationFields, OptimisationFields):
    """BC settings: the observation's time inputs (:class:`~pvr_gym.pvr_env.config.ObservationFields`, which must
    match the evaluation env), the optimisation (:class:`~pvr_gym.baselines.learner.OptimisationFields`) and:

    Attributes:
        head: the policy head (``pvr_gym.baselines.HEADS``): global, afa, spatial-softmax, tokenlearner.
        horizon: the task's episode length (TE's and progress's t runs over it).
        loss: mse (the paper's L2 on the mean action) or nll (imitation's likelihood loss).
        net_arch: the MLP's hidden widths after the head.
        head_kwargs: the head's constructor arguments (AFA's dropout, queries, ...).
        standardize: per-dimension input standardisation (measured worse than the head's LayerNorm).
        weight_decay: Adam's L2 penalty (0: none, the default recipe).
        early_stop: keep the weights with the lowest held-out MSE (checked every 100 batches).
    """

    learner: ClassVar[str] = "bc"
    config_section: ClassVar[str] = "train"  # where policy.json holds it

    head: str = "global"
    horizon: int = 175
    loss: str = "mse"
    net_arch: tuple[int, ...] = (512, 256, 128)
    head_kwargs: dict = dataclasses.field(default_factory=dict)
    standardize: bool = False
    weight_decay: float = 0.0
    early_stop: bool = False

    def validate(self) -> None:
        get_head(self.head)
        self.check_optimisation()
        if self.loss not in LOSSES:
            raise ValueError(f"unknown loss {self.loss!r}; valid: {', '.join(LOSSES)}")
        if self.temporal not in TEMPORAL_MODES:
            raise ValueError(f"unknown temporal mode {self.temporal!r}; valid: {', '.join(TEMPORAL_MODES)}")
        if not 0.0 <= self.weight_decay < 1.0:
            raise ValueError(f"weight_decay must be in [0, 1), got {self.weight_decay!r}")
        if not self.net_arch or any(not 1 <= w <= 1 << 16 for w in self.net_arch):
            raise ValueError(f"net_arch must be one or more widths in 1 .. 65,536, got {self.net_arch!r}")
        check_token_layout(self.token_layout)
        if self.token_layout == "channels" and self.head == "spatial-softmax":
            raise ValueError(
                "spatial-softmax takes keypoints over the spatial grid: it needs token_layout='cells', not 'channels'"
            )
        if self.early_stop and not self.val_fraction:
            raise ValueError("early_stop needs held-out demos: set val_fraction > 0")

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` options whose observation matches this training config."""
        return {**self.observation_kwargs(), "tokens": needs_tokens(self.head), "horizon": self.horizon}

    def env_config(self, **options: Any) -> PVREnvConfig:
        """The env config whose observation matches this training config (``options``: task, pvr, ...)."""
        return PVREnvConfig.from_kwargs(**{**options, **self.env_kwargs()})


def observation_builder(cfg: TrainConfig, global_dim: int, token_shape: tuple[int, int] | None = None):
    """The :class:`~pvr_gym.pvr_env.observation.ObservationBuilder` the evaluation env uses for ``cfg``."""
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

    def __init__(self, demos, cache, cfg: TrainConfig, episodes: list[int] | None = None):
        self.cfg = cfg
        obs, acts, rows = [], [], []
        keep = None if episodes is None else set(episodes)
        for i, episode in enumerate(demos.episodes(keys=("actions", "proprio"))):
            if keep is not None and i not in keep:
                continue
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
        # The cache holds the encoder's tokens [frames, N, C] once; the config's layout is applied as they are read.
        self.tokens = cache.tokens if needs_tokens(cfg.head) else None
        if self.tokens is None and needs_tokens(cfg.head):
            raise ValueError(f"head {cfg.head!r} needs tokens: extract the features with tokens=True")
        # This split's tokens as float32 in memory when they fit: a batch is then one gather, instead of a
        # read from the float16 memory map and a conversion every batch (~half of a fast AFA step here).
        self._tokens_ram = None
        if self.tokens is not None and len(self.rows) * np.prod(self.tokens.shape[1:]) * 4 <= TOKENS_IN_RAM_BYTES:
            self._tokens_ram = self._arranged(self.tokens[self.rows])
        self.rng = np.random.default_rng(cfg.seed)

    def check_batch_size(self) -> None:
        if len(self.acts) < self.cfg.batch_size:
            raise ValueError(f"{len(self.acts)} transitions are fewer than batch_size {self.cfg.batch_size}")

    def input_stats(self, max_token_rows: int = 4096) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per-dimension mean and std of every input key (tokens: per channel, on a fixed sample of rows).

        A dimension that barely varies in the demos would be blown up at test time, so each std is
        floored at 5% of the key's median std (and at 1e-6)."""
        arrays = dict(self.obs)
        if self.tokens is not None:
            rows = np.sort(
                np.random.default_rng(0).choice(self.rows, min(len(self.rows), max_token_rows), replace=False)
            )
            sample = self._arranged(self.tokens[rows])
            arrays["tokens"] = sample.reshape(-1, sample.shape[-1])
        out = {}
        for key, x in arrays.items():
            x = np.asarray(x, np.float64)
            mean, std = x.mean(axis=0), x.std(axis=0)
            floor = max(0.05 * float(np.median(std)), 1e-6)
            out[key] = (mean.astype(np.float32), np.maximum(std, floor).astype(np.float32))
        return out

    def _arranged(self, tokens: np.ndarray) -> np.ndarray:
        """Cached tokens ``[B, N, C]`` as float32 in the config's layout."""
        from pvr_gym.encoders.base import arrange_tokens

        return arrange_tokens(np.asarray(tokens, np.float32), self.cfg.token_layout)

    def __len__(self) -> int:
        return len(self.acts)

    def batch(self, idx: np.ndarray) -> dict[str, Any]:
        from imitation.data.types import DictObs

        obs = {k: v[idx] for k, v in self.obs.items()}
        if self._tokens_ram is not None:
            obs["tokens"] = self._tokens_ram[idx]
        elif self.tokens is not None:
            order = np.argsort(self.rows[idx])  # sorted reads from the memory map
            toks = np.empty((len(idx), *self.tokens.shape[1:]), np.float32)
            toks[order] = self.tokens[self.rows[idx][order]]
            obs["tokens"] = self._arranged(toks)
        return {"obs": DictObs(obs), "acts": self.acts[idx]}

    def __iter__(self):
        perm = self.rng.permutation(len(self))
        for start in range(0, len(perm) - self.cfg.batch_size + 1, self.cfg.batch_size):
            yield self.batch(perm[start : start + self.cfg.batch_size])

    def observation_space(self) -> gym.spaces.Dict:
        """The evaluation env's observation space for this config (the shared observation builder's)."""
        tokens = None
        if self.tokens is not None:
            n, c = self.tokens.shape[1:]
            tokens = (n, c) if self.cfg.token_layout == "cells" else (c, n)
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


def train_bc(
    demos,
    cache,
    cfg: TrainConfig,
    progress=None,
    device: str = "cpu",
    on_batch=None,
    on_val=None,
    val_every: int = 100,
) -> tuple[Any, dict[str, Any]]:
    """Train a BC policy on cached features with ``imitation``; returns the policy and timing/loss stats.

    ``cfg.val_fraction`` of the demo episodes are held out: ``stats`` reports the action MSE on the
    training and the held-out transitions (``train_loss``, ``val_loss``). ``on_batch(i, loss)`` is
    called with every batch's loss; ``on_val(i, mse)`` with the held-out action MSE of the weights that
    batch ``i`` was computed with, at batch 1 and every ``val_every`` batches (no randomness is drawn
    and no gradient kept, so the trained policy is the same with or without it).
    """
    try:
        from imitation.algorithms import bc
    except ImportError as exc:
        raise ImportError(
            "imitation is not installed; run `bash scripts/setup.sh` (it installs imitation==1.0.1 with --no-deps, "
            "since its metadata pins gymnasium 0.29)"
        ) from exc
    cfg.validate()
    torch.manual_seed(cfg.seed)
    train_eps, val_eps = split_episodes(len(demos), cfg.val_fraction, cfg.seed)
    data = FeatureTransitions(demos, cache, cfg, train_eps)
    data.check_batch_size()
    val = FeatureTransitions(demos, cache, cfg, val_eps) if val_eps else None
    space = data.observation_space()
    policy = make_policy(space, cfg)
    if cfg.standardize:
        set_input_stats(policy, data.input_stats())
    from imitation.util import logger as imit_logger
    from stable_baselines3.common import logger as sb_logger

    trainer = bc.BC(
        # A logger with no folder and no outputs: imitation's `configure(folder=None)` makes an empty
        # `imitation-<date>` folder in the system temp folder at every fit.
        custom_logger=imit_logger.HierarchicalLogger(sb_logger.Logger(None, []), []),
        observation_space=space,
        action_space=policy.action_space,
        policy=policy,
        demonstrations=data,
        rng=np.random.default_rng(cfg.seed),
        batch_size=cfg.batch_size,
        optimizer_kwargs={"lr": cfg.lr},
        device=device,
    )
    if cfg.weight_decay:
        # Adam's L2 term (added to the gradient). imitation refuses `weight_decay` in optimizer_kwargs and
        # puts its own `l2_weight` in the loss calculator, which the MSE loss below replaces.
        for group in trainer.optimizer.param_groups:
            group["weight_decay"] = cfg.weight_decay
    if cfg.loss == "mse":
        trainer.loss_calculator = MSELossCalculator()
    losses: list[float] = []

    best: dict[str, Any] = {}

    def held_out(i: int) -> None:
        watching = on_val is not None or cfg.early_stop
        if watching and val is not None and (i == 1 or i % val_every == 0):
            mse = action_mse(policy, val, device)
            if on_val is not None:
                on_val(i, mse)
            if cfg.early_stop and mse < best.get("mse", float("inf")):
                best.update(mse=mse, batch=i, state={k: v.detach().clone() for k, v in policy.state_dict().items()})

    trainer.loss_calculator = _Recording(trainer.loss_calculator, losses, on_batch, held_out)
    start = time.perf_counter()
    with warnings.catch_warnings():  # imitation's logger converts the loss tensors with float(); harmless
        warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad")
        trainer.train(n_batches=cfg.n_batches, progress_bar=progress is not None, log_interval=10**9)
    seconds = time.perf_counter() - start
    policy = trainer.policy
    if cfg.early_stop and best and val is not None:
        # The checks ran on the weights each checked batch was computed with; the final weights count too.
        if action_mse(policy, val, device) > best["mse"]:
            policy.load_state_dict(best["state"])
        else:
            best["batch"] = cfg.n_batches
    return policy, {
        "train_seconds": seconds,
        "transitions": len(data),
        "batches": cfg.n_batches,
        "train_episodes": train_eps,
        "val_episodes": val_eps,
        "loss_first": float(np.mean(losses[:20])),
        "loss_last": float(np.mean(losses[-20:])),
        "train_loss": action_mse(policy, data, device),
        "val_loss": action_mse(policy, val, device) if val is not None else None,
        **({"early_stop_batch": best.get("batch")} if cfg.early_stop else {}),
    }


def fitting_batch_size(demos: Any, batch_size: int, val_fraction: float, seed: int) -> int:
    """``batch_size``, or fewer when the demos that ``train_bc``'s split keeps for training hold fewer
    transitions (five short demos hold fewer than 256): what the benchmark and the task survey train with.

    >>> fitting_batch_size(demos, 256, 0.1, seed=0)  # 25 demos of ~100 steps: 256
    """
    train_eps, _ = split_episodes(len(demos), val_fraction, seed)
    episodes = demos.manifest["episodes"]
    return min(batch_size, sum(int(episodes[i]["steps"]) for i in train_eps))


def split_episodes(n: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Demo episode indices for training and validation: ``round(val_fraction * n)`` held out (at
    least one when ``n >= 5`` and ``val_fraction > 0``), chosen by ``seed``."""
    n_val = int(round(val_fraction * n))
    if val_fraction > 0 and n >= 5:
        n_val = max(n_val, 1)
    if n - n_val < 1:
        n_val = 0
    order = np.random.default_rng(10_007 + seed).permutation(n)
    return sorted(int(i) for i in order[n_val:]), sorted(int(i) for i in order[:n_val])


def set_input_stats(policy, stats: dict[str, tuple]) -> None:
    """Put standardisation statistics into every head of ``policy`` (see ``InputStandardizer``)."""
    from .heads import InputStandardizer

    for module in policy.modules():
        if isinstance(module, InputStandardizer):
            module.set_stats(stats)


@torch.no_grad()
def action_mse(policy, data: FeatureTransitions, device: str = "cpu", batch: int = 1024) -> float:
    """Mean squared error of the policy's mean action on every transition of ``data`` (eval mode)."""
    was_training = policy.training
    policy.eval()
    total, count = 0.0, 0
    for start in range(0, len(data), batch):
        b = data.batch(np.arange(start, min(start + batch, len(data))))
        obs = {k: torch.as_tensor(v, device=device) for k, v in b["obs"].items()}
        mean = policy.get_distribution(obs).distribution.mean
        total += float(((mean - torch.as_tensor(b["acts"], device=device)) ** 2).sum())
        count += mean.numel()
    policy.train(was_training)
    return total / max(count, 1)


class _Recording:
    def __init__(self, inner, sink: list[float], on_batch=None, held_out=None):
        self.inner, self.sink, self.on_batch, self.held_out = inner, sink, on_batch, held_out

    def __call__(self, policy, obs, acts):
        metrics = self.inner(policy, obs, acts)
        self.sink.append(float(metrics.loss.detach()))
        if self.on_batch is not None:
            self.on_batch(len(self.sink), self.sink[-1])
        if self.held_out is not None:
            self.held_out(len(self.sink))
        return metrics


POLICY_FORMAT = "pvr-gym-policy/2"  # policy.pt: tensors only (state dict + observation space bounds)


class UnsafePolicyError(ValueError):
    """A ``policy.pt`` that cannot be read as tensors only: an old full pickle, or a file that is not ours."""


def save_policy(folder: str | Path, policy, cfg: TrainConfig, meta: dict[str, Any] | None = None) -> Path:
    """Save a BC policy: ``policy.pt`` (its state dict and its observation space's keys and bounds, tensors
    only, so :func:`load_policy` reads it with ``weights_only=True``) and ``policy.json`` (its configs)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    space = policy.observation_space
    payload = {
        "format": POLICY_FORMAT,
        "state_dict": policy.state_dict(),
        "observation_keys": list(space.spaces),
        "observation_low": [torch.from_numpy(np.asarray(space[k].low)) for k in space.spaces],
        "observation_high": [torch.from_numpy(np.asarray(space[k].high)) for k in space.spaces],
    }
    torch.save(payload, folder / "policy.pt.tmp")
    (folder / "policy.pt.tmp").replace(folder / "policy.pt")
    atomic_write_text(folder / POLICY_FILE, json.dumps({"train": dataclasses.asdict(cfg), **(meta or {})}, indent=1))
    return folder


def _read_policy_file(path: Path, allow_unsafe_pickle: bool) -> dict[str, Any]:
    """``policy.pt`` as tensors only; an old SB3-format pickle only with ``allow_unsafe_pickle``."""
    import pickle

    try:
        saved = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if not allow_unsafe_pickle:
            raise UnsafePolicyError(
                f"{path} is not a tensors-only policy file (it is an SB3-format pickle from pvr-gym before "
                f"{POLICY_FORMAT}, or not a pvr-gym policy at all), and unpickling it can run any code it holds; "
                "it was not loaded. Retrain it (`pvr-gym bench` retrains a refused policy of its own results "
                "folder, bitwise the same), or, only for a file you made yourself, "
                f"load_policy(folder, allow_unsafe_pickle=True). ({str(exc).splitlines()[0][:200]})"
            ) from None
        saved = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(saved, dict) or "state_dict" not in saved:
        raise UnsafePolicyError(f"{path} is not a pvr-gym policy file (no state dict)")
    return saved


def load_policy(folder: str | Path, allow_unsafe_pickle: bool = False):
    """Load what :func:`save_policy` wrote: ``(policy, TrainConfig, meta)``. The policy is rebuilt from
    ``policy.json`` and filled with ``policy.pt``'s tensors, which are read with ``weights_only=True``:
    no code in a policy file someone sent runs. An old SB3-format ``policy.pt`` (a full pickle) raises
    :class:`UnsafePolicyError` unless ``allow_unsafe_pickle``."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    folder = Path(folder)
    meta = json.loads((folder / POLICY_FILE).read_text())
    train = meta.pop("train")
    train["net_arch"] = tuple(train["net_arch"])
    if "standardize" not in train:  # saved by 0.1.0: no standardisation buffers in the state dict
        train["standardize"] = False
    cfg = TrainConfig(**train)
    saved = _read_policy_file(folder / "policy.pt", allow_unsafe_pickle)
    if "data" in saved:  # the old SB3 format (allowed above): its own constructor arguments
        policy = ActorCriticPolicy(**saved["data"])
    else:
        keys, lows, highs = saved["observation_keys"], saved["observation_low"], saved["observation_high"]
        space = gym.spaces.Dict(
            {
                k: gym.spaces.Box(lo.numpy(), hi.numpy(), dtype=np.float32)
                for k, lo, hi in zip(keys, lows, highs, strict=True)
            }
        )
        policy = make_policy(space, cfg)
    result = policy.load_state_dict(saved["state_dict"], strict=False)
    unexpected = list(result.unexpected_keys)
    missing = [k for k in result.missing_keys if ".standardize." not in k]
    if missing or unexpected:
        raise KeyError(
            f"{folder / 'policy.pt'} does not match its policy: missing {missing[:5]}, unexpected {unexpected[:5]}"
        )
    return policy, cfg, meta


SCENE_FIELDS = ("pvr", "render_profile", "camera", "image_size")
UNRECORDED_SCENE = "the policy records no scene (its policy.json has no 'env')"


def scene_mismatch(meta: dict[str, Any], env: PVREnvConfig, allow_unrecorded: bool = False) -> list[str]:
    """How ``env``'s scene differs from the one the policy was trained in (``policy.json``'s ``env``):
    ``["render_profile: trained on 'fast', evaluated on 'benchmark'", ...]``; empty when it matches.
    The PVR counts as part of the scene: features of another PVR are another input. A policy that
    recorded no scene is a problem too (nothing vouches for the scene), unless ``allow_unrecorded``."""
    trained = meta.get("env")
    if not trained:
        return [] if allow_unrecorded else [UNRECORDED_SCENE]
    wanted = env.to_dict()
    out = []
    for field in SCENE_FIELDS:
        if field in trained and trained[field] != wanted.get(field):
            out.append(f"{field}: trained on {trained[field]!r}, evaluated on {wanted.get(field)!r}")
    return out


def is_saved_policy(folder: str | Path) -> bool:
    """Whether ``folder`` holds a complete saved policy (BC or transformer)."""
    return (Path(folder) / POLICY_FILE).exists()
