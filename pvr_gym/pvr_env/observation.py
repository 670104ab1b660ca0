"""The one place a PVR observation is assembled: from features, the step since reset and the history.

:class:`ObservationBuilder` is derived from a :class:`~pvr_gym.pvr_env.config.PVREnvConfig` and owns the
observation space. The single env (:class:`~pvr_gym.pvr_env.observation.PVRObservation`), the batched vector env,
BC's training data and the causal transformer all build their observations through it, so a policy
trained on cached features sees exactly what the env gives it at evaluation time.

Keys, in order: the pixel env's own keys except ``image`` (``proprio``), ``pvr`` (FLARE / stacked over
``history`` when ``temporal`` is ``flare`` / ``stack``), ``tokens`` (if ``tokens=True``), ``te`` (if
``temporal="te"``), ``progress`` (if ``progress=True``).

Examples:
    >>> builder = ObservationBuilder(PVREnvConfig(temporal="te"), global_dim=1280)
    >>> stream = builder.stream(num_envs=2)
    >>> stream.reset({"pvr": z0, "proprio": p0})
    >>> obs = stream.observe({"pvr": z0, "proprio": p0})          # t = 0
    >>> episode = builder.episode(global_=z[:T], proprio=p[:T])   # the same, offline, [T, ...]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.frames import FrameEncoder
from pvr_gym.pvr_env.history import FeatureHistory
from pvr_gym.pvr_env.temporal import progress, progress_space, te_space, temporal_encoding

UNBOUNDED_PROPRIO = {"proprio": spaces.Box(-np.inf, np.inf, (4,), np.float32)}


class ObservationBuilder:
    """Owns the observation space of a PVR env and turns features into observations.

    Args:
        cfg: the env options (temporal mode, TE parameters, history, tokens, progress, horizon).
        global_dim: width D of the encoder's global feature.
        token_shape: ``(N, C)`` of the tokens; needed when ``cfg.tokens``.
        base_spaces: the pixel env's non-image spaces (default: an unbounded 4-d ``proprio``).
    """

    def __init__(
        self,
        cfg: PVREnvConfig,
        global_dim: int,
        token_shape: tuple[int, int] | None = None,
        base_spaces: Mapping[str, spaces.Space] | None = None,
    ):
        self.cfg = cfg
        self.global_dim = int(global_dim)
        self.fusion = cfg.temporal if cfg.temporal in ("flare", "stack") else None
        self.horizon = cfg.resolved_horizon
        if cfg.tokens and token_shape is None:
            raise ValueError("tokens=True needs the token shape (N, C)")
        out: dict[str, spaces.Space] = {k: v for k, v in (base_spaces or UNBOUNDED_PROPRIO).items() if k != "image"}
        width = self.global_dim * (cfg.history if self.fusion else 1)
        out["pvr"] = spaces.Box(-np.inf, np.inf, (width,), np.float32)
        if cfg.tokens and token_shape is not None:
            out["tokens"] = spaces.Box(-np.inf, np.inf, tuple(int(s) for s in token_shape), np.float32)
        if cfg.temporal == "te":
            out["te"] = te_space(cfg.te_frequencies)
        if cfg.progress:
            out["progress"] = progress_space()
        self.observation_space = spaces.Dict(out)

    @classmethod
    def for_encoder(
        cls, cfg: PVREnvConfig, encoder, base_spaces: Mapping[str, spaces.Space] | None = None
    ) -> ObservationBuilder:
        """The builder for ``encoder``'s widths (reads the token count only when tokens are asked for)."""
        tokens = encoder.token_shape(cfg.token_layout) if cfg.tokens else None
        return cls(cfg, encoder.global_dim, tokens, base_spaces)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.observation_space.spaces)

    def stream(self, num_envs: int = 1) -> ObservationStream:
        """Online state (step counters, feature history) for ``num_envs`` envs stepping together."""
        return ObservationStream(self, num_envs)

    def temporal(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """The step-dependent keys (``te``, ``progress``) for steps ``t`` (any shape)."""
        out = {}
        if self.cfg.temporal == "te":
            out["te"] = temporal_encoding(t, self.cfg.te_frequencies, self.cfg.te_scale, self.cfg.te_mode)
        if self.cfg.progress:
            out["progress"] = progress(t, self.horizon)
        return out

    def assemble(self, feats: Mapping[str, np.ndarray], t: np.ndarray, fused: np.ndarray | None) -> dict:
        """The observation from this step's features (``pvr``, ``proprio``, ``tokens``), steps and fused ``pvr``."""
        obs = dict(feats)
        if fused is not None:
            obs["pvr"] = fused
        obs.update(self.temporal(np.asarray(t)))
        return {k: np.asarray(obs[k], np.float32) for k in self.keys}

    def episode(
        self, global_: np.ndarray, proprio: np.ndarray, tokens: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The env's observations for one whole episode (``[T, ...]``) from its per-step features."""
        global_ = np.asarray(global_, np.float32)
        steps = np.arange(len(global_))
        fused = None
        if self.fusion:
            hist = FeatureHistory(1, self.cfg.history, global_.shape[1], self.fusion)
            rows = []
            for t in steps:
                (hist.reset if t == 0 else hist.push)(global_[t : t + 1])
                rows.append(hist.fused()[0])
            fused = np.stack(rows)
        feats = {"pvr": global_, "proprio": np.asarray(proprio, np.float32)}
        if self.cfg.tokens:
            if tokens is None:
                raise ValueError("tokens=True: pass the episode's tokens")
            feats["tokens"] = tokens
        keys = [k for k in self.keys if k != "tokens" or tokens is not None]
        obs = self.assemble(feats, steps, fused)
        return {k: obs[k] for k in keys}


class ObservationStream:
    """Step counters and feature histories of ``num_envs`` envs; see :meth:`ObservationBuilder.stream`.

    Per step: :meth:`reset` the envs that started an episode, :meth:`advance` the ones that stepped,
    then :meth:`observe` everyone.
    """

    def __init__(self, builder: ObservationBuilder, num_envs: int):
        self.builder = builder
        self.num_envs = int(num_envs)
        self.t = np.zeros(self.num_envs, np.int64)
        cfg = builder.cfg
        self.history = (
            FeatureHistory(num_envs, cfg.history, builder.global_dim, builder.fusion) if builder.fusion else None
        )

    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        return np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)

    def reset(self, feats: Mapping[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        """Start new episodes in the masked envs (all if None): t = 0, history filled with this feature."""
        mask = self._mask(mask)
        self.t[mask] = 0
        if self.history is not None:
            self.history.reset(np.asarray(feats["pvr"]), mask)

    def advance(self, feats: Mapping[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        """The masked envs (all if None) took a step: t += 1, this feature joins the history."""
        mask = self._mask(mask)
        self.t[mask] += 1
        if self.history is not None:
            self.history.push(np.asarray(feats["pvr"]), mask)

    def observe(self, feats: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The batched observation ``{key: [num_envs, ...]}`` for this step's features."""
        fused = None if self.history is None else self.history.fused()
        return self.builder.assemble(feats, self.t, fused)


class PVRObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A pixel env's frames -> the PVR observation ``config`` describes (features, fusion, TE, progress).

    What every ``PVR-*`` id applies to its :class:`~pvr_gym.envs.MetaWorldPixelEnv`. The whole env
    configuration is recorded as the wrapper's constructor argument, so ``env.spec`` describes the
    stack and ``gym.make(env.spec)`` rebuilds it. The encoder is the process-wide cached one for
    ``config`` unless given.

    Examples:
        >>> env = PVRObservation(MetaWorldPixelEnv("BinPicking"), {"task": "BinPicking", "temporal": "te"})
        >>> obs, info = env.reset(seed=0); sorted(obs)
        ['proprio', 'pvr', 'te']
    """

    def __init__(self, env: gym.Env, config: Mapping[str, Any] | PVREnvConfig, encoder=None):
        from pvr_gym.pvr_env.encoder_cache import encoder_for

        cfg = config if isinstance(config, PVREnvConfig) else PVREnvConfig.from_kwargs(**config)
        gym.utils.RecordConstructorArgs.__init__(self, config=cfg.to_dict())
        gym.Wrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or "image" not in space.spaces:
            raise TypeError("PVRObservation needs a Dict observation with an 'image' key (a pixel env)")
        self.cfg = cfg
        self.encoder = encoder if encoder is not None else encoder_for(cfg)
        self.builder = ObservationBuilder.for_encoder(cfg, self.encoder, space.spaces)
        self.observation_space = self.builder.observation_space
        self._stream = self.builder.stream(1)
        self._frames = FrameEncoder(self.encoder, cfg.tokens, 1, space["image"].shape, cfg.token_layout)

    def _features(self, obs: dict[str, np.ndarray], new_episode: bool) -> dict[str, np.ndarray]:
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        return self._frames.features(batch, reset_mask=np.array([new_episode]))

    def _observe(self, feats: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self._stream.observe(feats).items()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        feats = self._features(obs, new_episode=True)
        self._stream.reset(feats)
        return self._observe(feats), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        feats = self._features(obs, new_episode=False)
        self._stream.advance(feats)
        return self._observe(feats), reward, terminated, truncated, info
