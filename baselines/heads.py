"""Policy heads as stable-baselines3 feature extractors over the PVR Dict observation.

Each reads what the observation has -- ``pvr`` (global feature), ``tokens`` (local features),
``proprio``, and ``te`` / ``progress`` -- and returns one vector for SB3's MLP (``net_arch``):

* :class:`GlobalExtractor`: the paper's baseline, ``[pvr, proprio, te]``;
* :class:`AFAExtractor`: Attentive Feature Aggregation, a trainable query cross-attending over the
  tokens, ``softmax(q (F W_K)^T / sqrt(d_k)) F W_V``, multi-head; the attention maps are kept in
  ``last_attention`` for inspection;
* :class:`SpatialSoftmaxExtractor`: keypoints (expected x, y of a softmax over the token grid) as in
  robomimic / Diffusion Policy;
* :class:`TokenLearnerExtractor`: RT-1's TokenLearner, a few learned spatial attention maps that
  pool the tokens into S tokens.

The PVR stays frozen (its features arrive in the observation); only these heads train.

Examples:
    >>> from stable_baselines3 import PPO
    >>> PPO("MultiInputPolicy", env, policy_kwargs=dict(features_extractor_class=AFAExtractor))
"""

from __future__ import annotations

import math

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

SIDE_KEYS = ("proprio", "te", "progress")
STANDARDIZED_KEYS = ("pvr", "tokens", "proprio", "te", "progress")


class InputStandardizer(nn.Module):
    """Per-dimension standardisation ``(x - mean) / std`` of each observation key, computed from the
    demos (:func:`~pvr_gym.baselines.bc.input_stats`) and set with :meth:`set_stats`.

    ViT and CNN features differ in scale by orders of magnitude, and next to them proprio and TE are
    a handful of dims; standardising makes every input dimension count the same for any PVR. The
    statistics are buffers, so they are saved with the policy and ``predict`` on raw ``gym.make``
    observations applies them. Identity until set. Tokens are standardised per channel.
    """

    def __init__(self, observation_space: gym.spaces.Dict):
        super().__init__()
        self.keys = [k for k in STANDARDIZED_KEYS if k in observation_space.spaces]
        for key in self.keys:
            width = int(observation_space[key].shape[-1])
            self.register_buffer(f"mean_{key}", torch.zeros(width))
            self.register_buffer(f"std_{key}", torch.ones(width))

    def set_stats(self, stats: dict[str, tuple]) -> None:
        for key, (mean, std) in stats.items():
            if key in self.keys:
                getattr(self, f"mean_{key}").copy_(torch.as_tensor(mean, dtype=torch.float32))
                getattr(self, f"std_{key}").copy_(torch.as_tensor(std, dtype=torch.float32))

    def forward(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        out = dict(obs)
        for key in self.keys:
            mean, std = getattr(self, f"mean_{key}"), getattr(self, f"std_{key}")
            if bool((mean == 0).all()) and bool((std == 1).all()):
                continue  # unset (the default): skip two passes over a batch of tokens
            out[key] = (obs[key].float() - mean) / std
        return out


def _side_dim(space: gym.spaces.Dict) -> int:
    return sum(int(space[k].shape[0]) for k in SIDE_KEYS if k in space.spaces)


def _side(obs: dict[str, torch.Tensor]) -> list[torch.Tensor]:
    return [obs[k].float() for k in SIDE_KEYS if k in obs]


def _require(space: gym.spaces.Dict, key: str, head: str) -> None:
    if not isinstance(space, gym.spaces.Dict) or key not in space.spaces:
        hint = " (make the env with tokens=True)" if key == "tokens" else ""
        raise ValueError(f"{head} needs the observation key {key!r}{hint}; the observation has {list(space.spaces)}")


class GlobalExtractor(BaseFeaturesExtractor):
    """``LayerNorm([pvr, proprio, te, progress])``: the paper's global-feature baseline."""

    def __init__(self, observation_space: gym.spaces.Dict):
        _require(observation_space, "pvr", "GlobalExtractor")
        dim = int(observation_space["pvr"].shape[0]) + _side_dim(observation_space)
        super().__init__(observation_space, features_dim=dim)
        self.standardize = InputStandardizer(observation_space)
        self.norm = nn.LayerNorm(dim)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        obs = self.standardize(obs)
        return self.norm(torch.cat([obs["pvr"].float(), *_side(obs)], dim=-1))


class AttentiveFeatureAggregation(nn.Module):
    """Multi-head cross-attention of ``num_queries`` trainable query tokens over ``[B, N, C]`` tokens.

    The function is ``softmax(q_h K_h^T / sqrt(d)) V_h`` per head over ``LayerNorm(tokens)`` with
    ``K_h = F W_K,h^T + b_K,h`` and ``V_h = F W_V,h^T + b_V,h`` (:meth:`reference_forward` computes it
    so). :meth:`forward` computes the same function without projecting all N tokens, exactly:

    * the logits are ``q_h . (W_K,h f_n + b_K,h) = (W_K,h^T q_h) . f_n + const``, and a constant per
      (query, head) cancels in the softmax, so one C-vector per (query, head) scores the tokens;
    * the attention weights sum to 1, so ``sum_n a_n (W_V,h f_n + b_V,h) = W_V,h (sum_n a_n f_n) + b_V,h``:
      the value projection acts once on the pooled token;
    * LayerNorm's affine ``gamma * x_hat + beta`` folds into both (its normalisation has no parameters).

    Per batch of 64 x 49 x 1280 tokens that is ~40x fewer FLOPs (the projections of all tokens were
    ~4 GFLOP forward). The parameters (and so saved policies) are those of the reference form.
    """

    def __init__(self, token_dim: int, embed_dim: int = 256, num_heads: int = 4, num_queries: int = 1):
        super().__init__()
        if embed_dim % num_heads:
            raise ValueError(f"embed_dim {embed_dim} must be divisible by num_heads {num_heads}")
        self.num_heads, self.head_dim = num_heads, embed_dim // num_heads
        self.query = nn.Parameter(torch.randn(num_queries, embed_dim) * 0.02)
        self.norm = nn.LayerNorm(token_dim)
        self.key = nn.Linear(token_dim, embed_dim)
        self.value = nn.Linear(token_dim, embed_dim)
        self.out = nn.Linear(embed_dim, embed_dim)
        self.last_attention: torch.Tensor | None = None

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        b, _, c = tokens.shape
        h, d = self.num_heads, self.head_dim
        x_hat = torch.nn.functional.layer_norm(tokens.float(), (c,), eps=self.norm.eps)  # [B, N, C], no affine
        gamma = self.norm.weight if self.norm.weight is not None else torch.ones(c, device=tokens.device)
        beta = self.norm.bias if self.norm.bias is not None else torch.zeros(c, device=tokens.device)
        q = self.query.view(-1, h, d)  # [Q, H, d]
        scorer = torch.einsum("qhd,hdc->qhc", q, self.key.weight.view(h, d, c)) * (gamma / math.sqrt(d))
        n_q = scorer.shape[0]
        # Plain matmuls over the flattened batch (einsum's batched forms are several times slower here).
        logits = (x_hat @ scorer.reshape(n_q * h, c).T).transpose(1, 2)  # [B, Q*H, N]
        attn = torch.softmax(logits, dim=-1)
        self.last_attention = attn.view(b, n_q, h, -1).transpose(1, 2).detach()  # [B, H, Q, N]
        pooled = attn @ x_hat  # [B, Q*H, C]
        w_value = (self.value.weight * gamma).view(h, d, c)
        bias = (self.value.weight @ beta + self.value.bias).view(h, d)
        v = torch.einsum("bqhc,hdc->bqhd", pooled.view(b, n_q, h, c), w_value) + bias  # [B, Q, H, d]
        return self.out(v.reshape(b, -1, h * d)).reshape(b, -1)

    def reference_forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """The textbook form (keys and values of every token); :meth:`forward` equals it up to rounding."""
        b, n, _ = tokens.shape
        f = self.norm(tokens.float())
        k = self.key(f).view(b, n, self.num_heads, self.head_dim).transpose(1, 2)  # [B, H, N, d]
        v = self.value(f).view(b, n, self.num_heads, self.head_dim).transpose(1, 2)
        q = self.query.view(1, -1, self.num_heads, self.head_dim).transpose(1, 2)  # [1, H, Q, d]
        attn = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(self.head_dim), dim=-1)  # [B, H, Q, N]
        self.last_attention = attn.detach()
        pooled = (attn @ v).transpose(1, 2).reshape(b, -1)  # [B, Q * H * d]
        return self.out(pooled.view(b, -1, self.num_heads * self.head_dim)).reshape(b, -1)


AFA_IMPLEMENTATIONS = ("fast", "reference")


class AFAExtractor(BaseFeaturesExtractor):
    """AFA over ``tokens``, concatenated with proprio and TE (see module docstring).

    ``implementation="reference"`` computes the textbook form (for timing and checks; same parameters).

    ``last_attention`` (``[B, heads, queries, N]``) holds the latest attention maps; reshape N to the
    token grid to see where the policy looks.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        embed_dim: int = 256,
        num_heads: int = 4,
        num_queries: int = 1,
        implementation: str = "fast",
        dropout: float = 0.0,
    ):
        if implementation not in AFA_IMPLEMENTATIONS:
            raise ValueError(f"unknown AFA implementation {implementation!r}; valid: {', '.join(AFA_IMPLEMENTATIONS)}")
        _require(observation_space, "tokens", "AFAExtractor")
        token_dim = int(observation_space["tokens"].shape[-1])
        dim = embed_dim * num_queries + _side_dim(observation_space)
        super().__init__(observation_space, features_dim=dim)
        self.standardize = InputStandardizer(observation_space)
        self.afa = AttentiveFeatureAggregation(token_dim, embed_dim, num_heads, num_queries)
        self.implementation = implementation
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout!r}")
        # Dropout on the pooled vector (not on the attention weights: the fast form needs them to sum to 1).
        self.dropout = nn.Dropout(dropout) if dropout else nn.Identity()
        self.norm = nn.LayerNorm(dim)

    @property
    def last_attention(self) -> torch.Tensor | None:
        return self.afa.last_attention

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        obs = self.standardize(obs)
        aggregate = self.afa if self.implementation == "fast" else self.afa.reference_forward
        return self.norm(torch.cat([self.dropout(aggregate(obs["tokens"])), *_side(obs)], dim=-1))


class SpatialSoftmax(nn.Module):
    """Keypoints from a feature map: per keypoint, the softmax-weighted mean (x, y) over the grid."""

    def __init__(
        self, channels: int, grid: tuple[int, int], num_keypoints: int = 32, learnable_temperature: bool = True
    ):
        super().__init__()
        self.grid = grid
        self.conv = nn.Conv2d(channels, num_keypoints, kernel_size=1)
        self.log_temperature = nn.Parameter(torch.zeros(1), requires_grad=learnable_temperature)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, grid[0]), torch.linspace(-1, 1, grid[1]), indexing="ij")
        self.register_buffer("pos", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=-1), persistent=False)

    def forward(self, fmap: torch.Tensor) -> torch.Tensor:
        b = fmap.shape[0]
        logits = self.conv(fmap).flatten(2) / self.log_temperature.exp()  # [B, K, h*w]
        attn = torch.softmax(logits, dim=-1)
        return (attn @ self.pos).reshape(b, -1)  # [B, 2K]


def _grid(num_tokens: int) -> tuple[int, int]:
    side = int(round(math.sqrt(num_tokens)))
    if side * side != num_tokens:
        raise ValueError(f"{num_tokens} tokens do not form a square grid; Spatial SoftMax needs a token grid")
    return side, side


class SpatialSoftmaxExtractor(BaseFeaturesExtractor):
    """Spatial SoftMax keypoints of the token grid (the paper's pooling baseline)."""

    def __init__(self, observation_space: gym.spaces.Dict, num_keypoints: int = 32):
        _require(observation_space, "tokens", "SpatialSoftmaxExtractor")
        n, c = (int(x) for x in observation_space["tokens"].shape)
        dim = 2 * num_keypoints + _side_dim(observation_space)
        super().__init__(observation_space, features_dim=dim)
        self.standardize = InputStandardizer(observation_space)
        self.grid = _grid(n)
        self.keypoints = SpatialSoftmax(c, self.grid, num_keypoints)
        self.norm = nn.LayerNorm(dim)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        obs = self.standardize(obs)
        tokens = obs["tokens"].float()
        fmap = tokens.transpose(1, 2).reshape(tokens.shape[0], tokens.shape[2], *self.grid)
        return self.norm(torch.cat([self.keypoints(fmap), *_side(obs)], dim=-1))


class TokenLearner(nn.Module):
    """RT-1's TokenLearner: S spatial attention maps from an MLP over tokens pool ``[B, N, C]`` to ``[B, S, C]``."""

    def __init__(self, token_dim: int, num_output_tokens: int = 8, hidden: int = 64):
        super().__init__()
        self.norm = nn.LayerNorm(token_dim)
        self.mlp = nn.Sequential(nn.Linear(token_dim, hidden), nn.GELU(), nn.Linear(hidden, num_output_tokens))

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        f = self.norm(tokens.float())
        attn = torch.softmax(self.mlp(f).transpose(1, 2), dim=-1)  # [B, S, N]
        return attn @ f


class TokenLearnerExtractor(BaseFeaturesExtractor):
    """TokenLearner over the tokens, the S learned tokens projected and flattened."""

    def __init__(self, observation_space: gym.spaces.Dict, num_output_tokens: int = 8, token_proj: int = 64):
        _require(observation_space, "tokens", "TokenLearnerExtractor")
        c = int(observation_space["tokens"].shape[-1])
        dim = num_output_tokens * token_proj + _side_dim(observation_space)
        super().__init__(observation_space, features_dim=dim)
        self.standardize = InputStandardizer(observation_space)
        self.learner = TokenLearner(c, num_output_tokens)
        self.proj = nn.Linear(c, token_proj)
        self.norm = nn.LayerNorm(dim)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        obs = self.standardize(obs)
        pooled = self.proj(self.learner(obs["tokens"])).flatten(1)
        return self.norm(torch.cat([pooled, *_side(obs)], dim=-1))


HEADS = {
    "global": GlobalExtractor,
    "afa": AFAExtractor,
    "spatial-softmax": SpatialSoftmaxExtractor,
    "tokenlearner": TokenLearnerExtractor,
}


def get_head(name: str) -> type[BaseFeaturesExtractor]:
    try:
        return HEADS[name]
    except KeyError:
        raise ValueError(f"unknown head {name!r}; valid heads: {', '.join(HEADS)}") from None


def needs_tokens(name: str) -> bool:
    return get_head(name) is not GlobalExtractor
