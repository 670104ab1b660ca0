"""pvr_gym.baselines: policy heads and training on PVR observations.

Today stable-baselines3's ``MultiInputPolicy`` (its ``CombinedExtractor``) and ``imitation``'s BC
run on the ``PVR-*`` envs as they are (see the README). The paper's heads (global MLP, AFA,
Spatial SoftMax, TokenLearner, causal transformer) are not implemented yet.
"""
