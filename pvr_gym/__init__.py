"""pvr-gym: visuo-motor learning on frozen pre-trained visual representations (PVRs).

``import pvr_gym`` registers the ``PVR-*`` Gymnasium ids (cheaply: MetaWorld, MuJoCo and torch
are imported only when an env or encoder is built).

Examples:
    >>> import gymnasium as gym, pvr_gym
    >>> env = gym.make("PVR-BinPicking-TE-v0")                 # offline default PVR, CPU
    >>> vec = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=4)  # batched encoding
"""

from .perf.omp import prefer_passive_omp_wait

prefer_passive_omp_wait()  # before anything imports torch: its idle OpenMP threads would spin

from .envs.rendering import select_gl_backend  # noqa: E402

select_gl_backend()  # before anything imports mujoco's GL module

from .pvr_env.registration import env_id, list_envs, parse_env_id, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()


def make_sb3_vec_env(env_id_: str, num_envs: int = 1, seed: int | None = None, **kwargs):
    """A stable-baselines3 ``VecEnv`` over the batched pipeline (see :class:`pvr_gym.pvr_env.vector.PVRSB3VecEnv`)."""
    from .pvr_env.sb3 import make_sb3_vec_env as _make

    return _make(env_id_, num_envs=num_envs, seed=seed, **kwargs)


__all__ = ["__version__", "env_id", "list_envs", "make_sb3_vec_env", "parse_env_id", "register_envs"]
