"""The batched PVR pipeline as a stable-baselines3 ``VecEnv``.

SB3 expects same-step autoreset with the last observation in ``infos[i]["terminal_observation"]``
and ``infos[i]["TimeLimit.truncated"]``; this adapter runs :class:`~pvr_gym.pvr_env.vector.PVRVectorEnv`
in ``SameStep`` mode and translates.

Examples:
    >>> from stable_baselines3 import PPO
    >>> venv = pvr_gym.make_sb3_vec_env("PVR-BinPicking-TE-v0", num_envs=4, seed=0)
    >>> PPO("MultiInputPolicy", venv, n_steps=64).learn(256)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from pvr_gym.pvr_env.config import PVREnvConfig
from pvr_gym.pvr_env.registration import parse_env_id
from pvr_gym.pvr_env.vector import PVRVectorEnv


def _split_infos(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's dict-of-arrays vector info -> SB3's list of per-env dicts."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        mask = info.get(f"_{key}", np.ones(num_envs, bool))
        for i in range(num_envs):
            if mask[i]:
                out[i][key] = _split_infos(value, num_envs)[i] if isinstance(value, dict) else value[i]
    return out


class PVRSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over the batched PVR pipeline (workers render, one encoder forward per step)."""

    def __init__(self, cfg: PVREnvConfig, num_envs: int = 1, **vector_kwargs: Any):
        self.venv = PVRVectorEnv(cfg, num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **vector_kwargs)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self.render_mode = cfg.render_mode
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, info = self.venv.reset(seed=seeds)
        self.reset_infos = _split_infos(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = np.logical_or(terminated, truncated)
        infos = _split_infos(info, self.num_envs)
        for i in np.flatnonzero(dones):
            final_info = info["final_info"]
            infos[i].update(_split_infos(final_info, self.num_envs)[i])
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self):
        return list(self.venv.render())

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        values = self.venv.pixel_envs.get_attr(attr_name)
        return [values[i] for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if indices is not None:
            raise NotImplementedError("set_attr on a subset of sub-envs is not supported")
        self.venv.pixel_envs.set_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        values = self.venv.pixel_envs.call(method_name, *method_args, **method_kwargs)
        return [values[i] for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]


def make_sb3_vec_env(env_id: str, num_envs: int = 1, seed: int | None = None, **kwargs: Any) -> PVRSB3VecEnv:
    """An SB3 ``VecEnv`` for a ``PVR-*`` id; ``kwargs`` are the same options as ``gym.make``.

    The options start from the id's registered spec (``gym.spec(env_id).kwargs``), as ``gym.make`` does.
    """
    vector_opts = {k: kwargs.pop(k) for k in ("context", "max_concurrency") if k in kwargs}
    parse_env_id(env_id)  # a clear error for ids that are not pvr-gym's
    spec = gym.spec(env_id)
    cfg = PVREnvConfig.from_kwargs(**{**spec.kwargs, **kwargs})
    venv = PVRSB3VecEnv(cfg, num_envs, **vector_opts)
    if seed is not None:
        venv.seed(seed)
    return venv
