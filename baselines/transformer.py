"""The causal transformer of the paper's Table 2: context 12, action chunks of 12, rotary positions.

Input tokens are the per-step observation vectors ``[pvr, proprio, te?]`` (one token per step);
rotary embeddings encode the position *inside the context window*, while TE (when on) encodes the
position in the rollout -- the distinction the paper draws. Every position predicts the chunk of the
next ``chunk`` actions; the loss is L2 over the valid (within-episode) actions. Trained multitask
over several tasks' demos (the task is not given: the features must tell).

Execution (the paper does not say): each predicted chunk is executed open-loop for
``execute_steps`` actions (default: the whole chunk, 12), then the model re-plans from the latest
context; ``execute_steps=1`` is receding-horizon control.

Each source may carry its task's horizon (``(demos, cache, horizon)``), so the ``progress`` input of
tasks with different horizons is built as each task's env builds it; TE does not depend on it.

Examples:
    >>> model, stats = train_transformer([(demos_a, cache_a), (demos_b, cache_b)], CTConfig(temporal="te"))
    >>> save_transformer("runs/ct", model, stats); model, meta = load_transformer("runs/ct")
    >>> agent = ChunkingAgent(model); records, secs = evaluate(agent, model.cfg.env_config(task="BinPicking"), seeds)
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from pvr_gym.atomic import atomic_path, atomic_write_text
from pvr_gym.pvr_env.config import ObservationFields, PVREnvConfig

from .bc import POLICY_FILE, TrainConfig, episode_observations, split_episodes
from .learner import OptimisationFields

OBS_KEYS = ("pvr", "proprio", "te", "progress")
CT_TEMPORAL_MODES = ("none", "te")  # the model builds its own history from its context


@dataclasses.dataclass(frozen=True)
class CTConfig(ObservationFields, OptimisationFields):
    """The causal transformer's settings: the observation's time inputs, the optimisation (its batches are
    context windows, 64 by default) and:

    Attributes:
        horizon: the default episode length (each source's own horizon wins).
        context: steps of context the model attends over.
        chunk: actions predicted (and executed) per step.
        d_model: the width of the model.
        depth: transformer blocks.
        heads: attention heads per block.
    """

    learner: ClassVar[str] = "ct"
    config_section: ClassVar[str] = "ct"  # where policy.json holds it

    temporal: str = "te"  # the observation fields are ObservationFields' (the env's); this default differs
    batch_size: int = 64
    horizon: int = 175
    context: int = 12
    chunk: int = 12
    d_model: int = 256
    depth: int = 4
    heads: int = 4

    def validate(self) -> None:
        """Refuse a setting the model cannot be built or trained with, naming it."""
        self.check_optimisation()
        if self.temporal not in CT_TEMPORAL_MODES:
            raise ValueError(
                f"the causal transformer takes temporal {' or '.join(CT_TEMPORAL_MODES)}, got {self.temporal!r}"
            )
        for name in ("context", "chunk", "d_model", "depth", "heads"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= 4096:
                raise ValueError(f"{name} must be an integer in 1 .. 4,096, got {value!r}")
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} must be divisible by heads {self.heads}")

    def obs_config(self, horizon: int | None = None) -> TrainConfig:
        return TrainConfig(**self.observation_kwargs(), horizon=horizon or self.horizon)

    def env_kwargs(self, horizon: int | None = None) -> dict:
        return self.obs_config(horizon).env_kwargs() | {"tokens": False}

    def env_config(self, **options: Any) -> PVREnvConfig:
        """The env config whose observation matches this model (``options``: task, pvr, horizon, ...)."""
        return PVREnvConfig.from_kwargs(**{**options, **self.env_kwargs(options.get("horizon"))})


def _rotate_half(x: torch.Tensor) -> torch.Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat([-x2, x1], dim=-1)


class Rotary(nn.Module):
    """Rotary position embedding (RoFormer) for positions 0..L-1 of the context window."""

    def __init__(self, head_dim: int, base: float = 10000.0):
        super().__init__()
        inv = 1.0 / (base ** (torch.arange(0, head_dim, 2).float() / head_dim))
        self.register_buffer("inv_freq", inv, persistent=False)

    def forward(self, q: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pos = torch.arange(q.shape[-2], device=q.device, dtype=self.inv_freq.dtype)
        angles = torch.outer(pos, self.inv_freq)
        cos, sin = torch.cat([angles, angles], -1).cos(), torch.cat([angles, angles], -1).sin()
        return q * cos + _rotate_half(q) * sin, k * cos + _rotate_half(k) * sin


class Block(nn.Module):
    def __init__(self, d: int, heads: int):
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.qkv, self.proj = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.rotary = Rotary(d // heads)
        self.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))

    def forward(self, x: torch.Tensor, key_padding: torch.Tensor | None) -> torch.Tensor:
        b, L, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, L, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        q, k = self.rotary(q, k)
        mask = torch.ones(L, L, dtype=torch.bool, device=x.device).tril()
        if key_padding is not None:  # padded (pre-episode) positions are never attended to
            mask = mask & ~key_padding[:, None, None, :]
            mask = mask | torch.eye(L, dtype=torch.bool, device=x.device)  # keep rows non-empty
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        x = x + self.proj(att.transpose(1, 2).reshape(b, L, d))
        return x + self.mlp(self.norm2(x))


class CausalTransformer(nn.Module):
    """``[B, L, obs_dim] -> [B, L, chunk, action_dim]``, causal over the L steps of the context."""

    def __init__(self, obs_dim: int, cfg: CTConfig, action_dim: int = 4):
        super().__init__()
        self.cfg = cfg
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.inp = nn.Sequential(nn.LayerNorm(obs_dim), nn.Linear(obs_dim, cfg.d_model))
        self.blocks = nn.ModuleList(Block(cfg.d_model, cfg.heads) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(cfg.d_model)
        self.out = nn.Linear(cfg.d_model, cfg.chunk * action_dim)

    def forward(self, obs: torch.Tensor, key_padding: torch.Tensor | None = None) -> torch.Tensor:
        x = self.inp(obs)
        for block in self.blocks:
            x = block(x, key_padding)
        b, L, _ = x.shape
        return self.out(self.norm(x)).view(b, L, self.cfg.chunk, self.action_dim)


def flatten_obs(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(obs[k], np.float32) for k in OBS_KEYS if k in obs], axis=-1)


class _Windows:
    """Training windows: for each step t, the observations t-L+1..t and the action chunks of each."""

    def __init__(self, sources, cfg: CTConfig, split: str = "all"):
        self.cfg = cfg
        self.episodes = []
        for source in sources:
            demos, cache = source[0], source[1]  # (demos, cache) or (demos, cache, horizon)
            horizon = source[2] if len(source) > 2 else None
            ocfg = cfg.obs_config(horizon)
            train_eps, val_eps = split_episodes(len(demos), cfg.val_fraction, cfg.seed)
            keep = set({"all": range(len(demos)), "train": train_eps, "val": val_eps}[split])
            for i, ep in enumerate(demos.episodes(keys=("actions", "proprio"))):
                if i not in keep:
                    continue
                T = len(ep["actions"])
                obs = flatten_obs(episode_observations(cache.global_[cache.episode_slice(i)], ep["proprio"], ocfg))[:T]
                self.episodes.append((obs, ep["actions"].astype(np.float32)))
        self.index = [(e, t) for e, (o, _) in enumerate(self.episodes) for t in range(len(o))]
        self.obs_dim = self.episodes[0][0].shape[1] if self.episodes else 0

    def windows(self, picks) -> tuple[torch.Tensor, ...]:
        """The windows ending at ``self.index[p]`` for each ``p`` in ``picks``."""
        L, C = self.cfg.context, self.cfg.chunk
        obs = np.zeros((len(picks), L, self.obs_dim), np.float32)
        pad = np.ones((len(picks), L), bool)
        acts = np.zeros((len(picks), L, C, 4), np.float32)
        valid = np.zeros((len(picks), L, C), bool)
        for b, p in enumerate(picks):
            e, t = self.index[p]
            o, a = self.episodes[e]
            for j in range(L):
                s = t - L + 1 + j
                if s < 0:
                    continue
                obs[b, j], pad[b, j] = o[s], False
                n = min(C, len(a) - s)
                acts[b, j, :n], valid[b, j, :n] = a[s : s + n], True
        return tuple(map(torch.from_numpy, (obs, pad, acts, valid)))

    def batch(self, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        return self.windows(rng.integers(len(self.index), size=self.cfg.batch_size))


def _chunk_mse(model: CausalTransformer, obs, pad, acts, valid) -> torch.Tensor:
    err = ((model(obs, pad) - acts) ** 2).mean(-1)
    return (err * valid).sum() / valid.sum().clamp(min=1)


@torch.no_grad()
def _mean_mse(model: CausalTransformer, data: _Windows, batch: int = 256) -> float:
    """The chunk MSE over every window of ``data`` (weighted by valid actions)."""
    total, count = 0.0, 0
    for lo in range(0, len(data.index), batch):
        obs, pad, acts, valid = data.windows(range(lo, min(lo + batch, len(data.index))))
        err = ((model(obs, pad) - acts) ** 2).mean(-1)
        total, count = total + float((err * valid).sum()), count + int(valid.sum())
    return total / max(count, 1)


def train_transformer(
    sources, cfg: CTConfig, on_batch=None, on_val=None, val_every: int = 100
) -> tuple[CausalTransformer, dict]:
    """Train on ``[(demos, cache[, horizon]), ...]`` (several tasks: multitask). Returns the model and
    stats, with the chunk MSE on the training windows and on held-out demo episodes (``val_loss``;
    ``None`` when no episode is held out). ``on_batch(i, loss)`` is called after every batch;
    ``on_val(i, mse)`` with the held-out MSE of the weights batch ``i`` used, at batch 1 and every
    ``val_every`` batches (as in :func:`~pvr_gym.baselines.bc.train_bc`)."""
    cfg.validate()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = _Windows(sources, cfg, "train")
    val = _Windows(sources, cfg, "val")
    model = CausalTransformer(data.obs_dim, cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    losses, start = [], time.perf_counter()
    for i in range(cfg.n_batches):
        if on_val is not None and val.index and (i == 0 or (i + 1) % val_every == 0):
            model.eval()
            on_val(i + 1, _mean_mse(model, val))
            model.train()
        loss = _chunk_mse(model, *data.batch(rng))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        if on_batch is not None:
            on_batch(i + 1, losses[-1])
    train_seconds = time.perf_counter() - start
    model.eval()
    stats = {
        "train_seconds": train_seconds,
        "windows": len(data.index),
        "val_windows": len(val.index),
        "batches": cfg.n_batches,
        "loss_first": float(np.mean(losses[:20])),
        "loss_last": float(np.mean(losses[-20:])),
        "train_loss": _mean_mse(model, data),
        "val_loss": _mean_mse(model, val) if val.index else None,
    }
    return model, stats


def save_transformer(folder: str | Path, model: CausalTransformer, meta: dict[str, Any] | None = None) -> Path:
    """Save a model as ``model.pt`` (a plain state dict: loads with ``weights_only=True``) and ``policy.json``
    (its :class:`CTConfig`, input width and ``meta``). ``policy.json`` is written last: its presence
    means the folder is complete."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "model.pt", suffix=".pt") as tmp:
        torch.save(model.state_dict(), tmp)
    info = {
        "kind": "causal-transformer",
        "ct": dataclasses.asdict(model.cfg),
        "obs_dim": model.obs_dim,
        "action_dim": model.action_dim,
        **(meta or {}),
    }
    atomic_write_text(folder / POLICY_FILE, json.dumps(info, indent=1))
    return folder


def load_transformer(folder: str | Path) -> tuple[CausalTransformer, dict]:
    """Load what :func:`save_transformer` wrote: ``(model in eval mode, meta)``."""
    folder = Path(folder)
    meta = json.loads((folder / POLICY_FILE).read_text())
    if meta.get("kind") != "causal-transformer":
        raise ValueError(f"{folder} holds a {meta.get('kind', 'BC')!r} policy, not a causal transformer")
    cfg = CTConfig(**meta.pop("ct"))
    model = CausalTransformer(meta.pop("obs_dim"), cfg, meta.pop("action_dim"))
    model.load_state_dict(torch.load(folder / "model.pt", map_location="cpu", weights_only=True))
    return model.eval(), meta


class ChunkingAgent:
    """Runs a :class:`CausalTransformer` in a vector env: keeps each env's context, executes chunks.

    Call :meth:`reset` with the reset mask (all at the start), then :meth:`act` each step. Without
    ``num_envs`` the agent takes its size from the first reset mask (what the evaluator passes).
    """

    def __init__(self, model: CausalTransformer, num_envs: int | None = None, execute_steps: int | None = None):
        self.model = model
        self.execute = execute_steps or model.cfg.chunk
        if not 1 <= self.execute <= model.cfg.chunk:
            raise ValueError(f"execute_steps must be in 1..{model.cfg.chunk}, got {execute_steps}")
        self.n = 0
        if num_envs is not None:
            self._resize(num_envs)

    def _resize(self, num_envs: int) -> None:
        L = self.model.cfg.context
        self.n = num_envs
        self.ctx = np.zeros((num_envs, L, self.model.obs_dim), np.float32)
        self.pad = np.ones((num_envs, L), bool)
        self.plan = np.zeros((num_envs, self.model.cfg.chunk, 4), np.float32)
        self.cursor = np.full(num_envs, self.execute)

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is not None and len(mask) != self.n:
            if self.n and not np.all(mask):
                raise ValueError(f"reset mask has {len(mask)} entries, the agent runs {self.n} envs")
            self._resize(len(mask))  # a full reset may change the number of envs
        mask = np.ones(self.n, bool) if mask is None else np.asarray(mask, bool)
        self.pad[mask] = True
        self.cursor[mask] = self.execute

    def predict(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3-style ``predict``, so :func:`pvr_gym.baselines.evaluate` can roll the agent out."""
        return self.act(obs), None

    @torch.inference_mode()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        flat = flatten_obs(obs)
        if self.n == 0:
            self._resize(len(flat))
        if flat.shape[1] != self.model.obs_dim:
            raise ValueError(
                f"observation has {flat.shape[1]} values, the model was trained on {self.model.obs_dim} "
                f"(keys {sorted(obs)}): build the env with the model's CTConfig.env_kwargs()"
            )
        self.ctx = np.concatenate([self.ctx[:, 1:], flat[:, None]], axis=1)
        self.pad = np.concatenate([self.pad[:, 1:], np.zeros((self.n, 1), bool)], axis=1)
        replan = self.cursor >= self.execute
        if replan.any():
            pred = self.model(torch.from_numpy(self.ctx[replan]), torch.from_numpy(self.pad[replan]))
            self.plan[replan] = pred[:, -1].numpy()
            self.cursor[replan] = 0
        actions = self.plan[np.arange(self.n), self.cursor]
        self.cursor += 1
        return np.clip(actions, -1, 1)
