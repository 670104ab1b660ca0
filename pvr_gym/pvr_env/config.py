"""One validated description of a PVR environment, shared by the single env and the vector envs.

:class:`PVREnvConfig` holds every option ``gym.make("PVR-...")`` accepts; the single-env factory
and the batched vector env both read it, so both build the same observation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pvr_gym.defaults import DEFAULT_PVR
from pvr_gym.envs.rendering import DEFAULT_RENDER_PROFILE, RENDER_PROFILES
from pvr_gym.envs.tasks import get_task
from pvr_gym.pvr_env.history import DEFAULT_HISTORY, FeatureHistory
from pvr_gym.pvr_env.temporal import (
    DEFAULT_TE_FREQUENCIES,
    DEFAULT_TE_MODE,
    DEFAULT_TE_SCALE,
    check_te_params,
)

TEMPORAL_MODES = ("none", "te", "flare", "stack")
RENDER_MODES = ("rgb_array", None)


MIN_IMAGE_SIZE, MAX_IMAGE_SIZE = 16, 1024  # 1024 px is a 3 MB frame: far past any PVR input; beyond it, a typo
MAX_HORIZON = 100_000  # MetaWorld's tasks end within 500 steps; a TE clock and a demo's steps must fit memory
MAX_HISTORY = 64  # FLARE / stack windows: the paper's is 3; 64 x 1280 floats per sub-env is already 320 kB


@dataclasses.dataclass(frozen=True)
class ObservationFields:
    """The observation's time inputs, declared once: the env config, BC's :class:`~pvr_gym.baselines.TrainConfig`
    and the causal transformer's ``CTConfig`` inherit them, so a policy's recorded fields are the env's.

    Attributes:
        temporal: ``none``, ``te`` (temporal encoding), ``flare`` or ``stack`` (feature history).
        te_frequencies: TE's T, the number of (sin, cos) pairs.
        te_scale: TE's s, the step scale of its frequencies.
        te_mode: how TE's formula is read (``paper`` or ``normalized``).
        progress: add ``progress`` = t / horizon (with ``temporal="te"`` or alone).
        history: window length for ``flare`` / ``stack``.
        token_layout: how ``tokens`` (when the env or the head has them) are laid out: ``cells``
            (``[N, C]``, one token per spatial cell or patch) or ``channels`` (``[C, N]``, one per channel).
    """

    temporal: str = "none"
    te_frequencies: int = DEFAULT_TE_FREQUENCIES
    te_scale: float = DEFAULT_TE_SCALE
    te_mode: str = DEFAULT_TE_MODE
    progress: bool = False
    history: int = DEFAULT_HISTORY
    token_layout: str = "cells"

    def observation_kwargs(self) -> dict[str, Any]:
        """These fields as ``gym.make`` options."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(ObservationFields)}


@dataclasses.dataclass(frozen=True)
class PVREnvConfig(ObservationFields):
    """Options of a PVR env (all are keyword overrides at ``gym.make``).

    Attributes:
        task: display or MetaWorld name.
        temporal: ``none``, ``te`` (temporal encoding), ``flare`` or ``stack`` (feature history).
        pvr: encoder name in the zoo (``pvr_gym.encoders.list()``).
        pvr_weights: explicit weights file (else searched offline, see ``pvr_gym.encoders.weights``).
        allow_custom_weights: accept weights whose sha256 differs from the registry's.
        allow_unsafe_pickle: fully unpickle (or open as TorchScript) a weights file whose full hash is
            neither registered nor pinned; pickles run code, so only for files you trust.
        device: torch device for the encoder.
        dtype: ``fp32``, ``bf16`` or ``fp16`` autocast for the encoder.
        runtime: ``auto``, ``torch`` or ``onnx``: what runs the encoder's backbone
            (:mod:`pvr_gym.encoders.runtime`; ``auto`` picks ONNX Runtime for CNNs on a CPU in fp32).
        tokens: add the ``tokens`` key (local features ``[N, C]``, or ``[C, N]`` with ``token_layout="channels"``).
        camera, image_size, horizon, render_profile, terminate_on_success: pixel env options.
        te_frequencies, te_scale, te_mode: TE's T, s and formula reading.
        progress: add ``progress`` = t / horizon (with ``temporal="te"`` or alone).
        history: window length for ``flare`` / ``stack``.
        perturbation: visual perturbation factors, comma-separated (``texture``, ``light``, ``camera``,
            ...; see :mod:`pvr_gym.envs.perturbations`).
        split: which pool of perturbation values an episode draws from (``train`` or ``eval``).
        level: severity, ``1`` (mild) .. ``5`` (severe), or the named ``easy``, ``medium``, ``hard``.
        perturbation_mode: ``episode`` (new values each reset) or ``fixed`` (one draw for every episode).
        perturbation_seed: the draw's seed with ``perturbation_mode="fixed"``.
        render_mode: ``"rgb_array"`` (``env.render()`` returns the last frame) or None.
    """

    task: str = "BinPicking"
    pvr: str = DEFAULT_PVR
    pvr_weights: str | None = None
    allow_custom_weights: bool = False
    allow_unsafe_pickle: bool = False
    device: str = "cpu"
    dtype: str = "fp32"
    runtime: str = "auto"
    tokens: bool = False
    camera: str | None = None
    image_size: int | None = None
    horizon: int | None = None
    render_profile: str = DEFAULT_RENDER_PROFILE
    terminate_on_success: bool = False
    perturbation: str | None = None
    split: str = "eval"
    level: str = "medium"
    perturbation_mode: str = "episode"
    perturbation_seed: int = 0
    render_mode: str | None = "rgb_array"

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> PVREnvConfig:
        """Build and validate; an unknown option or value fails at once, listing the valid ones."""
        first = ("task", "temporal", "pvr")  # the options people set most, listed first in errors
        names = [*first, *(f.name for f in dataclasses.fields(cls) if f.name not in first)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise TypeError(
                f"unknown option(s) {', '.join(map(repr, unknown))} for a PVR env; valid options: {', '.join(names)}"
            )
        cfg = cls(**kwargs)
        cfg.validate()
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """Every option as a plain (JSON-able) dict; ``PVREnvConfig.from_kwargs(**d)`` rebuilds it."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> PVREnvConfig:
        """A validated copy with some options changed."""
        return PVREnvConfig.from_kwargs(**{**self.to_dict(), **changes})

    def _check_types(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            allowed = [t.strip() for t in str(field.type).split("|")]
            if value is None and "None" in allowed:
                continue
            ok = any(
                (t == "bool" and isinstance(value, (bool, np.bool_)))
                or (t == "int" and isinstance(value, (int, np.integer)) and not isinstance(value, bool))
                or (t == "float" and isinstance(value, (int, float, np.number)) and not isinstance(value, bool))
                or (t == "str" and isinstance(value, str))
                for t in allowed
            )
            if not ok:
                want = " or ".join(allowed)
                raise TypeError(f"option {field.name!r} must be {want}, got {value!r} ({type(value).__name__})")

    def validate(self) -> None:
        from pvr_gym import encoders
        from pvr_gym.envs.pixel_env import CAMERAS

        self._check_types()
        get_task(self.task)
        if self.temporal not in TEMPORAL_MODES:
            raise ValueError(f"unknown temporal mode {self.temporal!r}; valid: {', '.join(TEMPORAL_MODES)}")
        encoders.get_spec(self.pvr)
        if self.dtype not in encoders.DTYPES:
            raise ValueError(f"unknown dtype {self.dtype!r}; valid: {', '.join(encoders.DTYPES)}")
        spec = encoders.get_spec(self.pvr)
        encoders.resolve_runtime(self.runtime, spec.family, self.device, self.dtype, spec.frames)
        if self.camera is not None and self.camera not in CAMERAS:
            raise ValueError(f"unknown camera {self.camera!r}; valid cameras: {', '.join(CAMERAS)}")
        if self.render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {self.render_mode!r}; valid: {', '.join(map(repr, RENDER_MODES))}")
        if self.image_size is not None and not MIN_IMAGE_SIZE <= self.image_size <= MAX_IMAGE_SIZE:
            raise ValueError(
                f"image_size {self.image_size!r} is out of range: valid {MIN_IMAGE_SIZE} .. {MAX_IMAGE_SIZE} pixels "
                "(a frame's memory grows with its square)"
            )
        if self.horizon is not None and not 1 <= self.horizon <= MAX_HORIZON:
            raise ValueError(f"horizon {self.horizon!r} is out of range: valid 1 .. {MAX_HORIZON:,} steps")
        if not 1 <= self.history <= MAX_HISTORY:
            raise ValueError(
                f"history {self.history!r} is out of range: valid 1 .. {MAX_HISTORY} steps (2 or more for flare and stack)"
            )
        if self.render_profile not in RENDER_PROFILES:
            raise ValueError(f"unknown render profile {self.render_profile!r}; valid: {', '.join(RENDER_PROFILES)}")
        encoders.check_token_layout(self.token_layout)
        if self.temporal == "te":
            check_te_params(self.te_frequencies, self.te_scale, self.te_mode)
        if self.temporal in ("flare", "stack"):
            if isinstance(self.history, int) and self.history > MAX_HISTORY:
                raise ValueError(f"history {self.history!r} is out of range: valid 2 .. {MAX_HISTORY} steps")
            FeatureHistory(1, self.history, 1, self.temporal)  # validates history
        _check_device(self.device)
        from pvr_gym.envs.perturbations import PerturbationSet

        PerturbationSet(self.perturbation, self.split, self.level, self.perturbation_mode, self.perturbation_seed)

    def pixel_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :class:`~pvr_gym.envs.MetaWorldPixelEnv`."""
        return dict(
            task=self.task,
            camera=self.camera,
            image_size=self.image_size,
            horizon=self.horizon,
            render_profile=self.render_profile,
            terminate_on_success=self.terminate_on_success,
            perturbation=self.perturbation,
            split=self.split,
            level=self.level,
            perturbation_mode=self.perturbation_mode,
            perturbation_seed=self.perturbation_seed,
            render_mode=self.render_mode,
        )

    @property
    def resolved_horizon(self) -> int:
        return int(get_task(self.task).horizon if self.horizon is None else self.horizon)


def _check_device(device: str) -> None:
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"invalid device {device!r}; use 'cpu', 'cuda', 'cuda:N' or 'mps'") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available here; use device='cpu'")
