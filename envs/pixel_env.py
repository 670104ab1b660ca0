"""A Gymnasium env over one MetaWorld v3 task whose observation is an upright RGB frame + proprio.

Observation (``gymnasium.spaces.Dict``):

* ``image``: uint8 ``(H, W, 3)``, upright (the ``corner*`` cameras render upside-down and are turned).
* ``proprio``: float32 ``(4,)``: end-effector position x, y, z (metres, world frame) and the
  gripper opening (0 closed .. 1 open), i.e. dims 0-3 of MetaWorld's 39-d state.

``info`` carries MetaWorld's metrics (``success`` is 1.0/0.0), the full 39-d state under ``state``
(what the scripted experts read), the ``episode_seed`` that reproduces the episode via
``reset(seed=episode_seed)``, and the camera and render profile in use.

Seeding follows Gymnasium: ``reset(seed=s)`` fixes the start (object and goal positions, hence
frames) in any process; ``reset()`` continues a seeded sequence of fresh starts. MetaWorld itself
ignores reset seeds and draws from 50 presampled starts; here each episode's random reset vector is
drawn from a generator seeded with that episode's seed.

Examples:
    >>> env = MetaWorldPixelEnv("bin-picking", camera="corner4", render_profile="fast")
    >>> obs, info = env.reset(seed=0)
    >>> obs["image"].shape, obs["proprio"].shape
    ((224, 224, 3), (4,))
"""

from __future__ import annotations

import copy
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .perturbations import PerturbationSet
from .rendering import DEFAULT_RENDER_PROFILE, SafeRenderer, get_render_profile
from .tasks import TaskSpec, get_task

PROPRIO_DIMS = ("hand_x", "hand_y", "hand_z", "gripper_opening")
CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV")
UPSIDE_DOWN_CAMERAS = frozenset({"corner", "corner2", "corner3", "corner4"})
_SEED_MAX = 2**31 - 1


class MetaWorldPixelEnv(gym.Env):
    """Pixel observations of a MetaWorld v3 task with Gymnasium seeding (see module docstring).

    Args:
        task: display name (``BinPicking``) or MetaWorld name (``bin-picking-v3``).
        camera: one of :data:`CAMERAS`; defaults to the task table's camera.
        image_size: square frame size in pixels, or ``(height, width)``.
        horizon: steps until ``truncated``; defaults to the task table's horizon.
        render_profile: a name from ``RENDER_PROFILES`` (``benchmark`` keeps shadows, ``fast`` does not).
        terminate_on_success: end the episode (``terminated=True``) at the first success.
        perturbation: visual perturbation(s), e.g. ``"texture"``, ``"texture+light"``, ``"all"``
            (see :mod:`pvr_gym.envs.perturbations`); None for the clean scene.
        split: ``eval`` (held-out values, the default) or ``train``.
        level: ``easy``, ``medium`` or ``hard``.
        perturbation_mode: ``episode`` (new values each episode, drawn from its seed) or ``fixed``.
        perturbation_seed: the seed of the values in ``fixed`` mode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}

    def __init__(
        self,
        task: str | TaskSpec = "BinPicking",
        camera: str | None = None,
        image_size: int | tuple[int, int] | None = None,
        horizon: int | None = None,
        render_profile: str = DEFAULT_RENDER_PROFILE,
        terminate_on_success: bool = False,
        render_mode: str | None = "rgb_array",
        perturbation: str | None = None,
        split: str = "eval",
        level: str = "medium",
        perturbation_mode: str = "episode",
        perturbation_seed: int = 0,
    ):
        self.task = get_task(task)
        self.camera = camera or self.task.camera
        if self.camera not in CAMERAS:
            raise ValueError(f"unknown camera {self.camera!r}; valid cameras: {', '.join(CAMERAS)}")
        size = image_size or self.task.resolution
        self.height, self.width = (size, size) if isinstance(size, int) else tuple(size)
        if min(self.height, self.width) < 16:
            raise ValueError(f"image_size {size!r} is too small; use at least 16 pixels")
        self.horizon = int(self.task.horizon if horizon is None else horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        self.render_profile = get_render_profile(render_profile)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: 'rgb_array' or None")
        self.render_mode = render_mode
        self.terminate_on_success = bool(terminate_on_success)
        self.perturbations = PerturbationSet(perturbation, split, level, perturbation_mode, perturbation_seed)
        self._perturbation_info: dict[str, Any] | None = None

        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        self._mw = ALL_V3_ENVIRONMENTS[self.task.env_name]()
        self._mw._set_task_called = True
        self._mw._partially_observable = False  # the goal is part of info["state"]
        # MetaWorld caches its observation space (and clips every state to it) at construction, when
        # the goal is still hidden (bounds 0); drop the cache so the goal is not clipped to zero --
        # scripted experts that read the goal (peg-insert-side, ...) fail otherwise.
        self._mw.__dict__.pop("sawyer_observation_space", None)
        self._mw._freeze_rand_vec = False
        self._mw.seeded_rand_vec = True  # draw reset vectors from self._mw.np_random, which we seed
        self._mw.max_path_length = self.horizon
        self._renderer: SafeRenderer | None = None
        self.perturbations.bind(self)

        state_space = self._mw.sawyer_observation_space
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (self.height, self.width, 3), np.uint8),
                "proprio": spaces.Box(
                    state_space.low[:4].astype(np.float32), state_space.high[:4].astype(np.float32), dtype=np.float32
                ),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._seed_rng = np.random.default_rng()
        self._t = 0
        self._episode_seed: int | None = None
        self._frame: np.ndarray | None = None
        # A parked env (set by PVRVectorEnv.park for a sub-env with nothing left to run) answers
        # step and reset with its last observation, without simulating or rendering.
        self.parked = False
        self._last: tuple[dict[str, np.ndarray], dict[str, Any]] | None = None

    # -- helpers -----------------------------------------------------------------------------
    @property
    def unwrapped_metaworld(self):
        """The underlying MetaWorld env (physics, model and data)."""
        return self._mw

    @property
    def renderer(self) -> SafeRenderer:
        """This env's renderer, made on first use so each worker process gets its own GL context."""
        if self._renderer is None:
            self._renderer = SafeRenderer(
                self._mw.model,
                self.height,
                self.width,
                self.camera,
                self.render_profile,
                upright=self.camera in UPSIDE_DOWN_CAMERAS,
            )
        return self._renderer

    @property
    def elapsed_steps(self) -> int:
        """Steps taken since the last reset."""
        return self._t

    def _observe(self, state: np.ndarray) -> dict[str, np.ndarray]:
        self._frame = self.renderer.render(self._mw.data)
        if self.perturbations:
            self._frame = self.perturbations.frame(self._frame, self._t)
        return {"image": self._frame, "proprio": state[:4].astype(np.float32)}

    def _info(self, state: np.ndarray, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        info = dict(extra or {})
        info["success"] = float(info.get("success", 0.0))
        info["state"] = state
        info["episode_seed"] = self._episode_seed
        info["step"] = self._t
        info["camera"] = self.camera
        info["render_profile"] = self.render_profile.name
        if self._perturbation_info is not None:
            info["perturbation"] = copy.deepcopy(self._perturbation_info)  # a fresh dict per call
        return info

    # -- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self.parked and self._last is not None:
            return self._last[0], dict(self._last[1])
        super().reset(seed=seed)
        state = self._start(seed)
        self._last = (self._observe(state), self._info(state))
        return self._last

    def _start(self, seed: int | None) -> np.ndarray:
        """Seed and reset the simulation (and the scene's perturbation); the start state."""
        if seed is not None:
            if not 0 <= int(seed) <= _SEED_MAX:
                raise ValueError(f"seed must be in [0, {_SEED_MAX}], got {seed!r}")
            episode_seed = int(seed)
            self._seed_rng = np.random.default_rng((episode_seed, 1))
        else:
            episode_seed = int(self._seed_rng.integers(_SEED_MAX))
        self._episode_seed = episode_seed
        self._mw.np_random = np.random.default_rng(episode_seed)
        state, _ = self._mw.reset()
        self._t = 0
        if self.perturbations:
            self._perturbation_info = self.perturbations.apply(self, episode_seed)
        return state

    def replay(self, seed: int, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Step ``actions`` from ``reset(seed=seed)``'s start without rendering: the physics of the
        episode (what ``step`` returns besides the frame), at simulation speed.

        Returns ``states`` ``[T+1, 39]``, ``rewards`` ``[T]``, ``success`` ``[T]``, ``terminated`` ``[T]``
        and ``truncated`` ``[T]``, as ``step`` reports them (frames do not feed back into physics).
        Afterwards the env needs a ``reset()``.
        """
        states = [self._start(int(seed))]
        rewards, success, terminated, truncated = [], [], [], []
        for action in np.asarray(actions, dtype=np.float32):
            if self._t >= self.horizon:
                raise ValueError(f"{len(actions)} actions run past the horizon ({self.horizon})")
            state, reward, _, _, mw_info = self._mw.step(action)
            self._t += 1
            states.append(state)
            rewards.append(float(reward))
            success.append(float(mw_info.get("success", 0.0)) > 0)
            terminated.append(self.terminate_on_success and success[-1])
            truncated.append(self._t >= self.horizon)
        self._episode_seed = None  # a replay is not an episode to continue
        return {
            "states": np.stack(states),
            "rewards": np.array(rewards, np.float64),
            "success": np.array(success, bool),
            "terminated": np.array(terminated, bool),
            "truncated": np.array(truncated, bool),
        }

    def step(self, action):
        if self.parked and self._last is not None:
            return self._last[0], 0.0, False, False, dict(self._last[1])
        if self._episode_seed is None:
            raise RuntimeError("call reset() before step()")
        if self._t >= self.horizon:
            raise RuntimeError(f"episode is over (horizon {self.horizon}); call reset()")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        state, reward, _, _, mw_info = self._mw.step(action)
        self._t += 1
        info = self._info(state, mw_info)
        terminated = bool(self.terminate_on_success and info["success"] > 0)
        truncated = self._t >= self.horizon
        self._last = (self._observe(state), info)
        return self._last[0], float(reward), terminated, truncated, info

    def render(self):
        """The last observed frame (``render_mode='rgb_array'``)."""
        if self.render_mode is None:
            return None
        return None if self._frame is None else self._frame.copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


def make_pixel_env(egl_device: int | None = None, **kwargs: Any) -> MetaWorldPixelEnv:
    """A :class:`MetaWorldPixelEnv` for a render worker, on EGL device ``egl_device`` if given.

    Sets ``MUJOCO_EGL_DEVICE_ID`` in this (worker) process before its first GL context exists, so a
    multi-GPU machine can spread render workers over its GPUs (see ``PVRVectorEnv(render_devices=...)``).
    """
    if egl_device is not None:
        os.environ["MUJOCO_EGL_DEVICE_ID"] = str(int(egl_device))
    return MetaWorldPixelEnv(**kwargs)
