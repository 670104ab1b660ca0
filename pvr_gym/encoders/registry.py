"""A timm-style registry of PVRs.

Each PVR is a :class:`PVRSpec`: what it is, where its weights come from (with their sha256), how
it wants its pixels, what its global feature and tokens are, and a ``build`` function that turns a
weights file into a :class:`~pvr_gym.encoders.base.Backbone`. Third-party packages add PVRs through
the ``pvr_gym.encoders`` entry-point group: each entry point names a callable that registers its
specs with :func:`register_pvr` (or returns a spec or a list of specs).

Examples:
    >>> from pvr_gym.encoders import PVRSpec, register_pvr
    >>> register_pvr(PVRSpec(name="my-pvr", family="cnn", architecture="resnet18", ..., build=my_build))
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from importlib import metadata

from .base import Preprocessing
from .checkpoints import CheckpointFormat
from .weights import WeightsSource

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "pvr_gym.encoders"


@dataclasses.dataclass(frozen=True)
class PVRSpec:
    """Everything pvr-gym needs to know about one PVR.

    Attributes:
        name: registry name, e.g. ``efficientnet-lite2``.
        family: ``cnn``, ``vit`` or ``video``.
        architecture: the network (e.g. timm's ``tf_efficientnet_lite2``).
        paper_name: the name the paper's tables use, if it is one of them.
        global_feature: what ``global_`` is (``avg-pool``, ``cls``, ``head``).
        tokens: what ``tokens`` are (``layer-4 map cells``, ``patch tokens (no CLS)``).
        global_dim, token_dim: their sizes.
        preprocessing: resize / crop / value range / mean / std.
        weights: where the weights file comes from; None for random-weight PVRs.
        license: the weights' licence.
        build: ``build(spec, weights_path_or_None, arch_kwargs_or_None) -> Backbone``.
        random_weights: True for ablation models with random initialisation.
        description: one line for listings.
        checkpoint: how the upstream file maps onto the architecture (containers, prefixes, renames).
        frames: clip length for video PVRs (1 for image PVRs).
        extra: architecture details for the builder (timm kwargs, number of classes, ...).
    """

    name: str
    family: str
    architecture: str
    global_feature: str
    tokens: str
    global_dim: int
    token_dim: int
    preprocessing: Preprocessing
    build: Callable[..., object]
    weights: WeightsSource | None = None
    license: str = "unknown"
    paper_name: str | None = None
    random_weights: bool = False
    description: str = ""
    checkpoint: CheckpointFormat = CheckpointFormat()
    frames: int = 1
    extra: dict = dataclasses.field(default_factory=dict)


_REGISTRY: dict[str, PVRSpec] = {}
_entry_points_loaded = False


def register_pvr(spec: PVRSpec, overwrite: bool = False) -> PVRSpec:
    """Add a PVR to the registry; refuses to silently replace an existing name."""
    if not isinstance(spec, PVRSpec):
        raise TypeError(f"register_pvr expects a PVRSpec, got {type(spec).__name__}")
    if spec.name in _REGISTRY and not overwrite and _REGISTRY[spec.name] is not spec:
        raise ValueError(f"a PVR named {spec.name!r} is already registered; pass overwrite=True to replace it")
    _REGISTRY[spec.name] = spec
    return spec


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            result = ep.load()
            result = result() if callable(result) and not isinstance(result, PVRSpec) else result
            for spec in result if isinstance(result, (list, tuple)) else [result]:
                if isinstance(spec, PVRSpec):
                    register_pvr(spec)
        except Exception as exc:  # a broken plugin must not break pvr-gym
            log.warning("could not load PVR plugin %s (%s): %s", ep.name, ep.value, exc)


def reload_entry_points() -> None:
    """Scan the ``pvr_gym.encoders`` entry points again (after installing a plugin at run time)."""
    global _entry_points_loaded
    _entry_points_loaded = False
    _load_entry_points()


def registered() -> dict[str, PVRSpec]:
    """All registered PVRs (built-in and plugins), by name."""
    _load_entry_points()
    return dict(_REGISTRY)


def get_spec(name: str) -> PVRSpec:
    """Look a PVR up by name; raises ``ValueError`` listing the valid names."""
    specs = registered()
    if name not in specs:
        raise ValueError(f"unknown PVR {name!r}; valid PVRs: {', '.join(sorted(specs))}")
    return specs[name]
