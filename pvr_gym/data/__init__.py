"""Demonstrations and the feature cache."""

from .demos import DEMO_SEED_BASE, DemoSet, collect_demos, load_demo_set
from .features import FeatureCache, extract_features

__all__ = ["DEMO_SEED_BASE", "DemoSet", "FeatureCache", "collect_demos", "extract_features", "load_demo_set"]
