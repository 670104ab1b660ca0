"""Visual perturbations of MetaWorld scenes: seeded, with disjoint train / eval splits and levels
(severities ``"1"`` .. ``"5"``, calibrated on dev starts, and the named points easy / medium / hard).

Each perturbation has a parameter space, a sampler ``sample(rng, split, level) -> params`` (plain,
JSON-able values reported in ``info["perturbation"]``), and ``apply(env, params)``, which changes
only what is rendered -- never the physics (image-level ones, ``corruption``, change the rendered
frame instead: ``frame(image, params, step)``). The pixel env applies them at reset: per episode (the
default; values are drawn from the episode seed, so ``reset(seed=info["episode_seed"])`` replays the
same scene) or fixed per env. Perturbations compose: ``"texture+light"``.

Splits are disjoint by construction, so a policy is never evaluated on a value it could have been
trained with: textures use even seeds for ``train`` and odd seeds for ``eval``; continuous values
(light azimuth, hues, camera offsets) come from interleaved sectors or magnitude bands.

| name | what changes | levels change |
|---|---|---|
| ``texture`` | table-top texture: realistic materials (mild) or vibrant patterns (severe) | severities 1-5: see ``TEXTURE_SEVERITY``; easy / medium / hard: vivid at 0.5 / 0.8 / 1.0 |
| ``light`` | direction of the shadow-casting light, brightness, colour, ambient, headlight | severities: how far from the scene's own light (``LIGHT_MIX_SEVERITY``); named: range of each |
| ``camera`` | small camera position / orientation jitter (the task stays in view) | up to 1.5 / 3 / 4.5 cm, 2 / 4 / 6 deg |
| ``floor``, ``wall`` | floor and table-wall textures | as ``texture`` |
| ``color`` | colours of the task objects | saturation of the new colours |
| ``distractors`` | 1-5 visual-only objects on the table, away from the task objects and goal | how many |
| ``corruption`` | a camera fault on the rendered frame (noise, blur, JPEG, exposure, fog: ImageNet-C) | ImageNet-C's severities |

Examples:
    >>> env = MetaWorldPixelEnv("BinPicking", perturbation="texture+light", split="eval", level="hard")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(info["perturbation"]["values"])
    ['light', 'texture']
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from .textures import MATERIAL_FAMILIES, TEXTURE_FAMILIES, make_texture

LEVELS = ("easy", "medium", "hard")  # the 0.1 named points (kept: their scenes are unchanged)
SEVERITIES = ("1", "2", "3", "4", "5")  # the calibrated scale (ImageNet-C style): 1 mild .. 5 severe
VALID_LEVELS = SEVERITIES + LEVELS
SPLITS = ("train", "eval")
MODES = ("episode", "fixed")
_ROBOT_ROOTS = ("base", "mocap")
_SCENE_BODIES = ("world", "tablelink", "RetainingWall")


def _check(split: str, level: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    if level not in VALID_LEVELS:
        raise ValueError(
            f"unknown level {level!r}; valid: severities {', '.join(SEVERITIES)} (1 mild .. 5 severe) or the "
            f"named points {', '.join(LEVELS)}"
        )


def _at(split: str, level: str, named: tuple, severities: tuple):
    """The value of a level: ``named[i]`` for easy / medium / hard, ``severities[k - 1]`` for severity k."""
    _check(split, level)
    if level in LEVELS:
        return named[LEVELS.index(level)]
    return severities[SEVERITIES.index(level)]


# Texture severities: (families, alpha of the blend over the original table). Chosen on dev starts
# (scripts/severity_sweep.py, docs/perturbations.md "Severities, measured"): realistic materials are the mild end, the vivid
# patterns (the paper's "vibrant" tabletops) the severe end.
TEXTURE_SEVERITY = (
    (("wood", "laminate"), 0.05),
    (("wood", "laminate"), 0.1),
    (MATERIAL_FAMILIES, 0.2),
    (MATERIAL_FAMILIES, 0.4),
    (TEXTURE_FAMILIES, 1.0),
)
TEXTURE_NAMED = tuple((TEXTURE_FAMILIES, a) for a in (0.5, 0.8, 1.0))
# Light severities: how far every light field moves from the scene's own values towards a draw of the
# widest range (``mix``). The named points draw absolute values instead, none of which is the default:
# even ``easy`` moves the default policy's feature as far as severity 5 does (docs/perturbations.md).
LIGHT_MIX_SEVERITY = (0.1, 0.2, 0.35, 0.6, 1.0)


def _split_sector(rng: np.random.Generator, split: str, sectors: int, low: float, high: float) -> float:
    """A value in [low, high) from the even (train) or odd (eval) of ``sectors`` equal sectors."""
    width = (high - low) / sectors
    k = 2 * int(rng.integers(sectors // 2)) + (0 if split == "train" else 1)
    return float(low + (k + rng.uniform()) * width)


@functools.lru_cache(maxsize=64)
def _texture(family: str, seed: int, size: int) -> np.ndarray:
    return make_texture(family, seed, size)


class Perturbation:
    """Base class: subclasses define ``name``, ``sample`` and ``apply`` (and ``bind`` if they keep state)."""

    name = "base"

    def bind(self, env) -> None:
        """Called once per env before the first reset (remember defaults, edit the model)."""

    def sample(self, rng: np.random.Generator, split: str, level: str) -> dict[str, Any]:
        raise NotImplementedError

    def apply(self, env, params: dict[str, Any]) -> None:
        raise NotImplementedError

    def frame(self, image: np.ndarray, params: dict[str, Any], step: int) -> np.ndarray:
        """The rendered frame as the camera delivers it (image-level perturbations; scene ones: as is)."""
        return image


class TextureSwap(Perturbation):
    """Replace a model texture's pixels (no recompile) and upload it to the env's GL context."""

    def __init__(self, name: str, texture: str):
        self.name = name
        self.texture = texture

    def bind(self, env) -> None:
        import mujoco

        model = env.unwrapped_metaworld.model
        self._id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, self.texture)
        if self._id < 0:
            raise ValueError(f"the {env.task.env_name} scene has no texture {self.texture!r}")
        adr = model.tex_adr[self._id]
        self._shape = (
            int(model.tex_height[self._id]),
            int(model.tex_width[self._id]),
            int(model.tex_nchannel[self._id]),
        )
        self._slice = slice(adr, adr + int(np.prod(self._shape)))
        self._original = model.tex_data[self._slice].reshape(self._shape).copy()

    def sample(self, rng, split, level):
        families, alpha = _at(split, level, TEXTURE_NAMED, TEXTURE_SEVERITY)
        family = families[int(rng.integers(len(families)))]
        seed = 2 * int(rng.integers(2**30)) + (0 if split == "train" else 1)
        return {"family": family, "seed": seed, "alpha": alpha}

    def pixels(self, params) -> np.ndarray:
        h, w, c = self._shape
        pattern = _texture(params["family"], params["seed"], max(h, w))[:h, :w, :c]
        alpha = params["alpha"]
        return (alpha * pattern + (1 - alpha) * self._original).astype(np.uint8)

    def apply(self, env, params):
        import mujoco

        model = env.unwrapped_metaworld.model
        model.tex_data[self._slice] = (self._original if params is None else self.pixels(params)).reshape(-1)
        renderer = env.renderer
        renderer.make_current()
        mujoco.mjr_uploadTexture(model, renderer.mjr_context, self._id)


class Lighting(Perturbation):
    """Direction (moves the shadows), brightness, colour and ambient of the scene's lights."""

    name = "light"

    def bind(self, env) -> None:
        model = env.unwrapped_metaworld.model
        self._defaults = {
            f: getattr(model, f).copy() for f in ("light_dir", "light_diffuse", "light_ambient", "light_specular")
        }
        self._headlight = (model.vis.headlight.ambient.copy(), model.vis.headlight.diffuse.copy())
        casters = np.flatnonzero(model.light_castshadow)
        self._main = int(casters[0]) if len(casters) else 0

    def sample(self, rng, split, level):
        spread, mix = _at(
            split, level, ((0.35, None), (0.6, None), (0.85, None)), [(1.0, m) for m in LIGHT_MIX_SEVERITY]
        )
        params = self._draw(rng, split, spread)
        if mix is not None:
            params["mix"] = mix
        return params

    @staticmethod
    def _draw(rng, split, spread: float) -> dict[str, Any]:
        return {
            "azimuth_deg": _split_sector(rng, split, 8, 0.0, 360.0),
            "elevation_deg": float(rng.uniform(90 - 55 * spread - 10, 90 - 10 * spread)),
            "brightness": float(np.exp(rng.uniform(-1, 1) * spread * 1.2)),
            "ambient": float(rng.uniform(0.0, 0.25 + 0.3 * spread)),
            "specular": float(rng.uniform(0.0, 0.6 * spread)),
            "color": [float(c) for c in 1.0 - rng.uniform(0, 0.45 * spread, 3)],
            "headlight": float(rng.uniform(0.1, 0.4 + 0.4 * spread)),
        }

    def apply(self, env, params):
        model = env.unwrapped_metaworld.model
        for field, value in self._defaults.items():
            getattr(model, field)[:] = value
        model.vis.headlight.ambient[:], model.vis.headlight.diffuse[:] = self._headlight
        if params is None:
            return
        before = self._fields(model)
        az, el = math.radians(params["azimuth_deg"]), math.radians(params["elevation_deg"])
        model.light_dir[self._main] = [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)]
        model.light_diffuse[:] = np.clip(
            self._defaults["light_diffuse"] * params["brightness"] * np.array(params["color"]), 0, 1
        )
        model.light_ambient[:] = params["ambient"] / max(1, model.nlight)
        model.light_specular[:] = params["specular"]
        model.vis.headlight.diffuse[:] = params["headlight"]
        model.vis.headlight.ambient[:] = params["headlight"] / 2
        mix = params.get("mix")
        if mix is not None:  # a severity: only part of the way from the scene's own lighting
            after = self._fields(model)
            for name, old in before.items():
                self._set(model, name, old + mix * (after[name] - old))
            d = model.light_dir[self._main]
            model.light_dir[self._main] = d / max(float(np.linalg.norm(d)), 1e-9)

    @staticmethod
    def _fields(model) -> dict[str, np.ndarray]:
        out = {f: getattr(model, f).copy() for f in ("light_dir", "light_diffuse", "light_ambient", "light_specular")}
        out["headlight_diffuse"] = model.vis.headlight.diffuse.copy()
        out["headlight_ambient"] = model.vis.headlight.ambient.copy()
        return out

    @staticmethod
    def _set(model, name: str, value: np.ndarray) -> None:
        if name.startswith("headlight_"):
            getattr(model.vis.headlight, name.split("_", 1)[1])[:] = value
        else:
            getattr(model, name)[:] = value


class CameraPose(Perturbation):
    """Small jitter of the observing camera's position and orientation."""

    name = "camera"

    def bind(self, env) -> None:
        import mujoco

        model = env.unwrapped_metaworld.model
        self._cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, env.camera)
        self._pos = model.cam_pos[self._cam].copy()
        self._quat = model.cam_quat[self._cam].copy()

    def sample(self, rng, split, level):
        max_shift, max_angle = _at(
            split,
            level,
            ((0.015, 2.0), (0.03, 4.0), (0.045, 6.0)),
            ((0.01, 1.5), (0.02, 3.0), (0.03, 4.0), (0.045, 6.0), (0.06, 8.0)),
        )
        band = (0.0, 0.5) if split == "train" else (0.5, 1.0)  # disjoint magnitude bands
        direction = rng.normal(size=3)
        axis = rng.normal(size=3)
        return {
            "shift_m": (direction / np.linalg.norm(direction) * max_shift * rng.uniform(*band)).round(5).tolist(),
            "axis": (axis / np.linalg.norm(axis)).round(5).tolist(),
            "angle_deg": float(max_angle * rng.uniform(*band)),
        }

    def apply(self, env, params):
        import mujoco

        model = env.unwrapped_metaworld.model
        model.cam_pos[self._cam] = self._pos
        model.cam_quat[self._cam] = self._quat
        if params is None:
            return
        model.cam_pos[self._cam] = self._pos + np.array(params["shift_m"])
        rot = np.zeros(4)
        mujoco.mju_axisAngle2Quat(rot, np.array(params["axis"]), math.radians(params["angle_deg"]))
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, self._quat, rot)
        model.cam_quat[self._cam] = quat


def _object_geoms(model) -> list[int]:
    """Geoms of the task objects: not the robot (under base / mocap), not the table, floor or walls."""
    import mujoco

    robot = set()
    for root in _ROBOT_ROOTS:
        rid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root)
        if rid >= 0:
            robot |= {b for b in range(model.nbody) if _has_ancestor(model, b, rid)}
    scene = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in _SCENE_BODIES}
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] not in robot | scene and model.geom_rgba[g, 3] > 0]


def _has_ancestor(model, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return ancestor == 0


class ObjectColor(Perturbation):
    """New colours for the task objects (materials dropped so the colour shows)."""

    name = "color"
    MAX_OBJECTS = 6

    def bind(self, env) -> None:
        model = env.unwrapped_metaworld.model
        self._geoms = _object_geoms(model)
        self._rgba = model.geom_rgba[self._geoms].copy()
        self._matid = model.geom_matid[self._geoms].copy()
        self._bodies = sorted({int(model.geom_bodyid[g]) for g in self._geoms})

    def sample(self, rng, split, level):
        sat = _at(split, level, (0.45, 0.7, 0.95), (0.3, 0.45, 0.6, 0.75, 0.95))
        # One hue per task-object body, in body order (MetaWorld tasks have at most MAX_OBJECTS).
        return {"hues": [_split_sector(rng, split, 12, 0.0, 1.0) for _ in range(self.MAX_OBJECTS)], "saturation": sat}

    def apply(self, env, params):
        import colorsys

        model = env.unwrapped_metaworld.model
        model.geom_rgba[self._geoms] = self._rgba
        model.geom_matid[self._geoms] = self._matid
        if params is None:
            return
        hues = params["hues"] * (1 + len(self._bodies) // len(params["hues"]))
        colour = {
            b: colorsys.hsv_to_rgb(h, params["saturation"], 0.9) for b, h in zip(self._bodies, hues, strict=False)
        }
        for g, alpha in zip(self._geoms, self._rgba[:, 3], strict=True):
            model.geom_matid[g] = -1
            model.geom_rgba[g] = [*colour[int(model.geom_bodyid[g])], alpha]


class Distractors(Perturbation):
    """Visual-only objects on the table (no collisions, no joints: physics is untouched).

    ``bind`` adds ``MAX_DISTRACTORS`` static bodies to the scene through ``mujoco.MjSpec`` and swaps
    the recompiled model into the env (the state is carried over); each episode then shows some of
    them at free spots of the table, at least ``CLEARANCE`` from the task objects and the goal.
    """

    name = "distractors"
    MAX_DISTRACTORS = 5
    CLEARANCE = 0.12
    TABLE_X, TABLE_Y, TABLE_Z = (-0.4, 0.4), (0.42, 0.85), 0.0
    SHAPES = ("box", "sphere", "cylinder", "capsule")

    def bind(self, env) -> None:
        import mujoco

        if env._renderer is not None:
            raise RuntimeError("distractors must be bound before the env's renderer exists")
        mw = env.unwrapped_metaworld
        spec = mujoco.MjSpec.from_file(mw.fullpath)
        for i in range(self.MAX_DISTRACTORS):
            body = spec.worldbody.add_body(name=f"pvr_distractor_{i}", pos=[0, 0, -2])
            body.add_geom(
                name=f"pvr_distractor_geom_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.02, 0.02, 0.02],
                rgba=[1, 0, 0, 1],
                contype=0,
                conaffinity=0,
            )
        model = spec.compile()
        old_model, old_data = mw.model, mw.data
        model.vis.global_.offwidth = old_model.vis.global_.offwidth
        model.vis.global_.offheight = old_model.vis.global_.offheight
        data = mujoco.MjData(model)
        for field in ("qpos", "qvel", "act", "mocap_pos", "mocap_quat"):
            getattr(data, field)[:] = getattr(old_data, field)
        data.time = old_data.time
        mw.model, mw.data = model, data
        mw.reset_mocap_welds()
        mujoco.mj_forward(model, data)
        self._bodies = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"pvr_distractor_{i}")
            for i in range(self.MAX_DISTRACTORS)
        ]
        self._geoms = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"pvr_distractor_geom_{i}")
            for i in range(self.MAX_DISTRACTORS)
        ]

    def sample(self, rng, split, level):
        low, high = _at(split, level, ((1, 2), (2, 3), (4, 5)), ((1, 1), (1, 2), (2, 3), (3, 4), (4, 5)))
        count = int(rng.integers(low, high + 1))
        items = []
        for _ in range(count):
            shape = self.SHAPES[int(rng.integers(len(self.SHAPES)))]
            items.append(
                {
                    "shape": shape,
                    "size": float(rng.uniform(0.015, 0.035)),
                    "hue": _split_sector(rng, split, 12, 0.0, 1.0),
                    "spot_seed": int(rng.integers(2**31)),  # candidate spots, resolved at apply
                }
            )
        return {"items": items}

    def _keep_out(self, env) -> np.ndarray:
        mw = env.unwrapped_metaworld
        state = mw._get_curr_obs_combined_no_goal()  # (no side effects, unlike _get_obs)
        points = [state[0:3], state[4:7], state[11:14], mw._get_pos_goal()]  # hand, object(s), goal
        return np.array([p[:2] for p in points if np.abs(p).sum() > 0])

    def apply(self, env, params):
        import colorsys

        import mujoco

        mw = env.unwrapped_metaworld
        model = mw.model
        for b in self._bodies:
            model.body_pos[b] = [0, 0, -2]
        if params is not None:
            taken = list(self._keep_out(env))
            for b, g, item in zip(self._bodies, self._geoms, params["items"], strict=False):
                spots = np.random.default_rng(item["spot_seed"]).uniform(size=(16, 2))
                xy = None
                for u in spots:  # the first candidate spot clear of everything placed so far
                    cand = np.array([np.interp(u[0], (0, 1), self.TABLE_X), np.interp(u[1], (0, 1), self.TABLE_Y)])
                    if all(np.linalg.norm(cand - p) >= self.CLEARANCE for p in taken):
                        xy = cand
                        break
                if xy is None:
                    item["xy"] = None  # no free spot: show fewer distractors rather than block the task
                    continue
                taken.append(xy)
                item["xy"] = [round(float(xy[0]), 4), round(float(xy[1]), 4)]
                size = item["size"]
                shape = getattr(mujoco.mjtGeom, f"mjGEOM_{item['shape'].upper()}")
                model.geom_type[g] = shape
                model.geom_size[g] = [size, size, size] if item["shape"] in ("box", "sphere") else [size, size * 1.5, 0]
                half_height = size * (2.5 if item["shape"] == "capsule" else 1.5 if item["shape"] == "cylinder" else 1)
                model.body_pos[b] = [xy[0], xy[1], self.TABLE_Z + half_height]
                model.geom_rgba[g] = [*colorsys.hsv_to_rgb(item["hue"], 0.9, 0.95), 1.0]
                model.geom_rbound[g] = 3 * size


class Corruption(Perturbation):
    """A camera fault (:mod:`pvr_gym.envs.corruptions`: ImageNet-C's formulas) on each rendered frame,
    after the scene is drawn and before the encoder sees it; nothing in the scene or physics changes.

    Per episode it draws a kind from its split's kinds (``eval``: the eight common camera faults;
    ``train``: ImageNet-C's held-out speckle noise, Gaussian blur and saturation, so no eval kind is
    ever trained on) or uses the one named (``perturbation="corruption:motion_blur"``). Severities
    1-5 are pvr-gym's (:data:`~pvr_gym.envs.corruptions.ALPHA_SEVERITY`, calibrated on dev starts);
    easy / medium / hard are ImageNet-C's own severities 1 / 3 / 5.
    Noise is drawn anew for every frame (from the episode's draw and the step: replayable); the fog
    pattern and the shake direction stay for the episode.
    """

    name = "corruption"

    def __init__(self, kind: str | None = None):
        from .corruptions import KINDS

        if kind is not None and kind not in KINDS:
            raise ValueError(f"unknown corruption kind {kind!r}; valid: {', '.join(KINDS)}")
        self.kind = kind

    def sample(self, rng, split, level):
        from .corruptions import ALPHA_SEVERITY, EVAL_KINDS, TRAIN_KINDS

        _check(split, level)
        kinds = (self.kind,) if self.kind else (EVAL_KINDS if split == "eval" else TRAIN_KINDS)
        kind = kinds[int(rng.integers(len(kinds)))]
        if level in LEVELS:  # the named points: ImageNet-C's severities 1 / 3 / 5, unblended
            imagenet_c, alpha = (1, 3, 5)[LEVELS.index(level)], 1.0
        else:
            imagenet_c, alpha = 5, ALPHA_SEVERITY[kind][SEVERITIES.index(level)]
        return {"kind": kind, "imagenet_c_severity": imagenet_c, "alpha": alpha, "seed": int(rng.integers(2**31))}

    def apply(self, env, params):
        pass  # image-level: see frame()

    def frame(self, image, params, step):
        from .corruptions import EPISODE_STATIC, blend, corrupt

        key = params["seed"] if params["kind"] in EPISODE_STATIC else [params["seed"], int(step)]
        out = corrupt(image, params["kind"], params["imagenet_c_severity"], np.random.RandomState(key))
        return blend(image, out, params["alpha"])


PERTURBATIONS: dict[str, type[Perturbation] | functools.partial] = {
    "texture": functools.partial(TextureSwap, "texture", "T_table"),
    "light": Lighting,
    "camera": CameraPose,
    "floor": functools.partial(TextureSwap, "floor", "T_floor"),
    "wall": functools.partial(TextureSwap, "wall", "T_wallmetal"),
    "color": ObjectColor,
    "distractors": Distractors,
    "corruption": Corruption,
}
ID_SUFFIXES = {
    "Texture": "texture",
    "Light": "light",
    "Camera": "camera",
    "Floor": "floor",
    "Wall": "wall",
    "Color": "color",
    "Distractors": "distractors",
    "Corruption": "corruption",
}


def parse_perturbation(spec: str | None) -> list[str]:
    """``"texture+light"`` -> ``["texture", "light"]``; ``"all"`` -> every perturbation; None/"none" -> []."""
    if spec in (None, "", "none"):
        return []
    names = list(PERTURBATIONS) if spec == "all" else [s.strip() for s in spec.split("+")]
    bad = [
        n for n in names if n.split(":", 1)[0] not in PERTURBATIONS or (":" in n and not n.startswith("corruption:"))
    ]
    if bad:
        raise ValueError(
            f"unknown perturbation {bad[0]!r}; valid: {', '.join(PERTURBATIONS)} (combine with '+', or 'all'; "
            "'corruption:<kind>' fixes the corruption's kind)"
        )
    if len({n.split(":", 1)[0] for n in names}) != len(names):
        raise ValueError(f"perturbation {spec!r} names one twice")
    return names


def _make(name: str) -> Perturbation:
    """The perturbation of a parsed name (``corruption:<kind>`` fixes the corruption's kind)."""
    base, _, kind = name.partition(":")
    return Corruption(kind) if base == "corruption" and kind else PERTURBATIONS[base]()


class PerturbationSet:
    """The perturbations of one env, with their split, level and mode."""

    def __init__(
        self, spec: str | None, split: str = "eval", level: str = "medium", mode: str = "episode", seed: int = 0
    ):
        self.names = parse_perturbation(spec)
        _check(split, level)
        if mode not in MODES:
            raise ValueError(f"unknown perturbation mode {mode!r}; valid: {', '.join(MODES)}")
        self.split, self.level, self.mode, self.seed = split, level, mode, int(seed)
        self.items = [_make(n) for n in self.names]
        self._values: dict[str, Any] | None = None
        self._fixed: dict[str, Any] | None = None
        self._bound = False

    def __bool__(self) -> bool:
        return bool(self.items)

    def sample(self, episode_seed: int) -> dict[str, Any]:
        seed = self.seed if self.mode == "fixed" else episode_seed
        values = {}
        for p in self.items:  # each its own stream, so adding one does not change the others
            rng = np.random.default_rng((seed, 0x5EED, sum(map(ord, p.name))))
            values[p.name] = p.sample(rng, self.split, self.level)
        return values

    def frame(self, image: np.ndarray, step: int) -> np.ndarray:
        """The frame after the image-level perturbations of this episode (``step`` since reset)."""
        if self._values is None:
            return image
        for p in self.items:
            image = p.frame(image, self._values[p.name], step)
        return image

    def bind(self, env) -> None:
        """Once per env, at construction: remember defaults, add structural changes (distractors).

        Must run before MetaWorld's first reset, which edits the model (e.g. where a drawer stands)."""
        if not self._bound:
            for p in self.items:
                p.bind(env)
            self._bound = True

    def apply(self, env, episode_seed: int) -> dict[str, Any]:
        """Sample (or reuse the fixed values) and apply after a reset; returns the info record."""
        self.bind(env)
        if self.mode == "fixed" and self._fixed is not None:
            values = self._fixed
        else:
            values = self.sample(episode_seed)
            for p in self.items:
                p.apply(env, values[p.name])
            import mujoco

            # Refresh derived poses (placed distractors, moved cameras and lights); qpos/qvel are untouched.
            mw = env.unwrapped_metaworld
            mujoco.mj_kinematics(mw.model, mw.data)
            mujoco.mj_camlight(mw.model, mw.data)
            if self.mode == "fixed":
                self._fixed = values
        self._values = values
        return {"names": self.names, "split": self.split, "level": self.level, "mode": self.mode, "values": values}
