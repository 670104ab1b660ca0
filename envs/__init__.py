"""pvr_gym.envs: MetaWorld pixel environments, the task table and render profiles (no torch here)."""

from .rendering import select_gl_backend

select_gl_backend()  # must run before anything imports mujoco's GL module

from .pixel_env import CAMERAS, PROPRIO_DIMS, MetaWorldPixelEnv  # noqa: E402
from .rendering import RENDER_PROFILES, RenderProfile, SafeRenderer, get_render_profile  # noqa: E402
from .tasks import PAPER_TASKS, TaskSpec, all_tasks, get_task  # noqa: E402

__all__ = [
    "CAMERAS",
    "PAPER_TASKS",
    "PROPRIO_DIMS",
    "RENDER_PROFILES",
    "MetaWorldPixelEnv",
    "RenderProfile",
    "SafeRenderer",
    "TaskSpec",
    "all_tasks",
    "get_render_profile",
    "get_task",
]
