"""Observation wrappers: pixels -> PVR features, temporal encoding (TE), FLARE / feature stacking."""

from .features import PVRFeatures, encode_images, feature_spaces
from .flare import FLARE, FeatureFusion, FeatureStack
from .history import FeatureHistory
from .temporal import TemporalEncoding, progress, temporal_encoding

__all__ = [
    "FLARE",
    "FeatureFusion",
    "FeatureHistory",
    "FeatureStack",
    "PVRFeatures",
    "TemporalEncoding",
    "encode_images",
    "feature_spaces",
    "progress",
    "temporal_encoding",
]
