"""Off-screen rendering with named render profiles and GL contexts that stay safe.

MuJoCo's stock ``mujoco.Renderer.close`` frees the GL context *before* the MjrContext, so the
MjrContext's GL objects are deleted in whichever context happens to be current -- often another
live env's, which then renders black. Rendering also needs the env's own context made current.
:class:`SafeRenderer` makes its context current before every GL call and frees in the right order.
"""

from __future__ import annotations

import atexit
import dataclasses
import os
import sys
import weakref

import numpy as np

_GL_LIBRARIES = (("egl", "EGL"), ("osmesa", "OSMesa"))


def select_gl_backend() -> str | None:
    """Choose a headless GL backend by setting ``MUJOCO_GL`` (EGL, else OSMesa) if it is unset.

    Must run before ``mujoco``'s GL module is first imported, which is why ``pvr_gym.envs`` calls
    it on import. An existing ``MUJOCO_GL`` is respected. Returns the backend, or None if neither
    library is installed (the first render then raises with install instructions).
    """
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    import ctypes.util

    for backend, lib in _GL_LIBRARIES:
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None


def ensure_headless_gl() -> None:
    """Raise a clear error if mujoco ended up with a GL backend that cannot work here."""
    from mujoco import gl_context

    module = getattr(gl_context.GLContext, "__module__", "")
    if module.endswith("glfw") and not os.environ.get("DISPLAY"):
        raise RuntimeError(
            "MuJoCo picked GLFW, which needs a display. Either mujoco was imported before pvr_gym with "
            "MUJOCO_GL unset (set MUJOCO_GL=egl, or import pvr_gym first), or no headless GL is installed; "
            "on Debian/Ubuntu: sudo apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 "
            "libgl1 libopengl0 libosmesa6"
        )


@dataclasses.dataclass(frozen=True)
class RenderProfile:
    """Render settings that change pixels; results record the profile's name and fields.

    Attributes:
        name: profile name, recorded in ``env.spec.kwargs`` and ``info``.
        shadows: draw shadows (needed when lighting perturbations should move them).
        shadow_size: shadow-map resolution (``model.vis.quality.shadowsize``).
        reflections: draw floor/table reflections.
        multisamples: off-screen multisampling (``model.vis.quality.offsamples``); 0 is much faster on CPU.
    """

    name: str
    shadows: bool
    shadow_size: int
    reflections: bool
    multisamples: int

    def apply_to_model(self, model) -> None:
        """Write the context-creation settings into ``model.vis`` (before a renderer is made)."""
        model.vis.quality.shadowsize = self.shadow_size
        model.vis.quality.offsamples = self.multisamples

    def apply_to_scene(self, scene) -> None:
        """Write the per-frame flags into an ``MjvScene``."""
        import mujoco

        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.reflections


RENDER_PROFILES: dict[str, RenderProfile] = {
    # The benchmark profile keeps shadows, since light perturbations must move them.
    "benchmark": RenderProfile("benchmark", shadows=True, shadow_size=1024, reflections=False, multisamples=0),
    "fast": RenderProfile("fast", shadows=False, shadow_size=1024, reflections=False, multisamples=0),
    "mujoco-default": RenderProfile("mujoco-default", shadows=True, shadow_size=4096, reflections=True, multisamples=4),
}
DEFAULT_RENDER_PROFILE = "benchmark"


def get_render_profile(name: str | RenderProfile) -> RenderProfile:
    """Look up a render profile by name; raises ``ValueError`` listing the valid names."""
    if isinstance(name, RenderProfile):
        return name
    try:
        return RENDER_PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown render profile {name!r}; valid profiles: {', '.join(RENDER_PROFILES)}") from None


class SafeRenderer:
    """One camera's off-screen renderer with its own GL context.

    Every GL call happens with this renderer's context current, and ``close`` frees the MuJoCo
    render context before the GL context it lives in, so closing one env never corrupts another.

    Examples:
        >>> r = SafeRenderer(model, 224, 224, "corner4", RENDER_PROFILES["fast"], upright=True)
        >>> frame = r.render(data)   # uint8 (224, 224, 3)
    """

    def __init__(self, model, height: int, width: int, camera: str, profile: RenderProfile, upright: bool):
        ensure_headless_gl()
        import mujoco

        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"unknown camera {camera!r}; valid cameras: {', '.join(names)}")
        profile.apply_to_model(model)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        _guard_against_llvm_clash()
        self._camera_id = cam_id
        self._profile = profile
        self._upright = upright
        self._closed = False
        self._finalizer = weakref.finalize(self, _free_renderer, self._renderer)
        self._finalizer.atexit = False  # exit is handled by _close_all_at_exit, before EGL terminates
        _LIVE_RENDERERS.add(self)
        _register_exit_hook()

    def make_current(self) -> None:
        """Make this renderer's GL context current (needed before any direct ``mjr_*`` call)."""
        ctx = self._renderer._gl_context
        if ctx is not None:
            ctx.make_current()

    @property
    def mjr_context(self):
        """The underlying ``MjrContext`` (for texture uploads)."""
        return self._renderer._mjr_context

    def render(self, data) -> np.ndarray:
        """Render ``data`` from this camera; returns a fresh uint8 ``(H, W, 3)`` array."""
        if self._closed:
            raise RuntimeError("render() called on a closed renderer")
        self._renderer.update_scene(data, camera=self._camera_id)
        self._profile.apply_to_scene(self._renderer.scene)
        frame = self._renderer.render()  # makes its own context current first
        if self._upright:
            frame = np.ascontiguousarray(frame[::-1, ::-1])
        return frame

    def segmentation(self, data) -> np.ndarray:
        """Per-pixel geom id (``-1`` for background), oriented like :meth:`render` (for tests and masks)."""
        import mujoco

        self._renderer.update_scene(data, camera=self._camera_id)
        self._renderer.enable_segmentation_rendering()
        try:
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        ids = np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, seg[..., 0], -1)
        return np.ascontiguousarray(ids[::-1, ::-1]) if self._upright else ids

    def close(self) -> None:
        """Free the render context inside its own GL context, then the GL context."""
        self._closed = True
        self._finalizer()


def _guard_against_llvm_clash() -> None:
    """Keep triton from loading after Mesa's software renderer (llvmpipe) in this process.

    Both bundle LLVM; importing triton (which ``torch._dynamo``, and so timm/torchvision, pull in)
    after a llvmpipe context exists segfaults. torch runs fine without triton on a CPU, and on an
    NVIDIA EGL context there is no clash, so this only acts on software GL.
    """
    if "triton" in sys.modules:
        return
    try:
        from OpenGL import GL

        renderer = (GL.glGetString(GL.GL_RENDERER) or b"").decode(errors="replace").lower()
    except Exception:  # no PyOpenGL or no current context: assume software GL to be safe
        renderer = "unknown"
    if any(name in renderer for name in ("llvmpipe", "softpipe", "unknown", "swrast")):
        sys.modules["triton"] = None  # type: ignore[assignment]  # `import triton` now raises ImportError; torch treats it as absent


_exit_hook_registered = False
_LIVE_RENDERERS: weakref.WeakSet[SafeRenderer] = weakref.WeakSet()


def _register_exit_hook() -> None:
    # Registered after MuJoCo's first GL context (whose module registers eglTerminate at exit), so
    # it runs first (atexit is LIFO) and frees every live renderer while EGL is still initialised.
    global _exit_hook_registered
    if not _exit_hook_registered:
        atexit.register(_close_all_at_exit)
        _exit_hook_registered = True


def _close_all_at_exit() -> None:
    for renderer in list(_LIVE_RENDERERS):
        try:
            renderer.close()
        except Exception:  # nothing useful to do about a GL error at exit
            pass


def _free_renderer(renderer) -> None:
    """Free in the right order: the MjrContext with its own GL context current, then that context.

    Runs on ``close()``, on garbage collection and at interpreter exit (``weakref.finalize``
    runs before modules are torn down, so EGL is still there).
    """
    if renderer._mjr_context is not None:
        if renderer._gl_context is not None:
            renderer._gl_context.make_current()
        renderer._mjr_context.free()
        renderer._mjr_context = None
    if renderer._gl_context is not None:
        renderer._gl_context.free()
        renderer._gl_context = None
