"""The PVR environments: config, observation builder, factory, vector env, registration, SB3 adapter.

A frame becomes an observation here: :mod:`~pvr_gym.pvr_env.config` says what the observation holds,
:mod:`~pvr_gym.pvr_env.observation` builds it from the pixel env's frame (encoder, TE, history),
:mod:`~pvr_gym.pvr_env.factory` and :mod:`~pvr_gym.pvr_env.vector` make single and batched envs, and
:mod:`~pvr_gym.pvr_env.registration` registers the ``PVR-*`` ids. Nothing here is imported eagerly.
"""
