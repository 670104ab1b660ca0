"""The observation's building blocks: the temporal encoding (TE) and progress, and the feature history
behind FLARE / feature stacking. :class:`~pvr_gym.env.observation.PVRObservation` (one Gymnasium wrapper
over any pixel env with a Dict ``image`` observation) assembles them with the PVR features.

``PVRFeatures``, ``TemporalEncoding``, ``FeatureFusion``, ``FLARE`` and ``FeatureStack`` were a second
way to build the same observation, wrapper by wrapper, that no library code used. They still import from
here, with a ``DeprecationWarning``, for one release (0.2); use instead::

    PVRObservation(pixel_env, PVREnvConfig(temporal="flare"))   # or "te", "stack"; tokens=True, progress=True
"""

from __future__ import annotations

import importlib
import warnings

from .history import FeatureHistory
from .temporal import progress, temporal_encoding

__all__ = ["FeatureHistory", "encode_images", "progress", "temporal_encoding"]

DEPRECATED = {
    "PVRFeatures": ".features",
    "feature_spaces": ".features",
    "TemporalEncoding": ".temporal",
    "FeatureFusion": ".flare",
    "FLARE": ".flare",
    "FeatureStack": ".flare",
}
REPLACEMENT = (
    "use pvr_gym.env.observation.PVRObservation(env, PVREnvConfig(temporal=..., tokens=..., progress=...)), "
    "the one wrapper every PVR-* env is"
)


def __getattr__(name: str):
    if name == "encode_images":  # lazily: it brings the encoders (and torch) with it
        from ..env.frames import encode_images

        return encode_images
    if name in DEPRECATED:
        warnings.warn(
            f"pvr_gym.wrappers.{name} is deprecated and will be removed after 0.2: {REPLACEMENT}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(DEPRECATED[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
