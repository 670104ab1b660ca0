"""pvr_gym.baselines: policy heads (SB3 feature extractors), BC through imitation, the causal transformer.

Examples:
    >>> from pvr_gym.baselines import AFAExtractor, SpatialSoftmaxExtractor, TokenLearnerExtractor, train_bc
    >>> model = PPO("MultiInputPolicy", env, policy_kwargs=dict(features_extractor_class=AFAExtractor))
"""

from .bc import FeatureTransitions, MSELossCalculator, TrainConfig, load_policy, save_policy, train_bc
from .evaluate import POLICY_BATCH, EpisodeRecord, evaluate, predict_rows
from .heads import (
    HEADS,
    AFAExtractor,
    AttentiveFeatureAggregation,
    GlobalExtractor,
    SpatialSoftmaxExtractor,
    TokenLearnerExtractor,
    get_head,
)

__all__ = [
    "HEADS",
    "POLICY_BATCH",
    "AFAExtractor",
    "AttentiveFeatureAggregation",
    "EpisodeRecord",
    "FeatureTransitions",
    "GlobalExtractor",
    "MSELossCalculator",
    "SpatialSoftmaxExtractor",
    "TokenLearnerExtractor",
    "TrainConfig",
    "evaluate",
    "get_head",
    "load_policy",
    "predict_rows",
    "save_policy",
    "train_bc",
]
