"""One shared frozen encoder per process and setting: what the env, the vector env and the evaluator use.

Below both :mod:`pvr_gym.pvr_env.factory` and :mod:`pvr_gym.pvr_env.observation` (which each need it), so neither
imports the other for it.

Examples:
    >>> enc = encoder_for(PVREnvConfig(task="BinPicking"))  # doctest: +SKIP
    >>> enc is encoder_for(PVREnvConfig(task="DrawerOpen"))  # doctest: +SKIP
    True
"""

from __future__ import annotations

import functools

from pvr_gym.pvr_env.config import PVREnvConfig


@functools.lru_cache(maxsize=4)
def _cached_encoder(name, device, dtype, weights, allow_custom, runtime="auto", allow_unsafe_pickle=False):
    from pvr_gym import encoders

    return encoders.load(
        name,
        device=device,
        dtype=dtype,
        weights=weights,
        allow_custom_weights=allow_custom,
        runtime=runtime,
        allow_unsafe_pickle=allow_unsafe_pickle,
    )


def encoder_for(cfg: PVREnvConfig):
    """The encoder ``cfg`` asks for; one shared frozen copy per process and setting."""
    return _cached_encoder(
        cfg.pvr, cfg.device, cfg.dtype, cfg.pvr_weights, cfg.allow_custom_weights, cfg.runtime, cfg.allow_unsafe_pickle
    )
