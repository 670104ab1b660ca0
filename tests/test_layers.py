"""The package is layered, and no import runs back up a layer (lazy imports inside functions included).

    utilities (atomic, files, seeds, perf.omp, lockfile) -> envs (the pixel MetaWorld envs) -> defaults,
    encoders -> pvr_env (the PVR envs over them) -> the package root (``import pvr_gym`` registers the ids)
    -> data, baselines, perf, demo -> bench, analysis -> board -> cli

A module may import its own layer and any layer below; an import of a higher layer fails here, naming
both modules.
"""

from __future__ import annotations

import pytest
from test_import_graph import import_graph

LAYERS: list[tuple[str, ...]] = [
    (
        "pvr_gym.atomic",
        "pvr_gym.files",
        "pvr_gym.figures",
        "pvr_gym.hashing",
        "pvr_gym.seeds",
        "pvr_gym.perf.omp",
        "pvr_gym.lockfile",
    ),
    ("pvr_gym.envs",),
    ("pvr_gym.defaults", "pvr_gym.encoders"),
    ("pvr_gym.pvr_env",),
    ("pvr_gym",),
    ("pvr_gym.data", "pvr_gym.baselines", "pvr_gym.perf", "pvr_gym.demo"),
    ("pvr_gym.bench", "pvr_gym.analysis"),
    ("pvr_gym.board",),
    ("pvr_gym.cli",),
]


def layer_of(module: str) -> int:
    best, depth = None, -1
    for i, group in enumerate(LAYERS):
        for prefix in group:
            # The root package ("pvr_gym") is its __init__ only; every other entry covers its sub-modules.
            inside = module == prefix or (prefix != "pvr_gym" and module.startswith(prefix + "."))
            if inside and prefix.count(".") > depth:
                best, depth = i, prefix.count(".")
    if best is None:
        raise KeyError(f"{module} is in no layer: add it to LAYERS in tests/test_layers.py")
    return best


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    return sorted(
        f"{m} (layer {layer_of(m)}) imports {t} (layer {layer_of(t)})"
        for m, targets in graph.items()
        for t in targets
        if layer_of(t) > layer_of(m)
    )


def test_no_import_runs_up_a_layer():
    assert upward_imports(import_graph()) == []


def test_the_package_root_holds_only_the_entry_points():
    from test_import_graph import REPO

    modules = sorted(p.name for p in (REPO / "pvr_gym").glob("*.py") if p.name != "__init__.py")
    assert len(modules) <= 8, f"pvr_gym/ holds {len(modules)} modules besides __init__: {modules}"


def _planted_pairs() -> list[tuple[str, str]]:
    """For each layer but the top: one of its modules and one module of the layer above."""
    graph = import_graph()
    by_layer: dict[int, list[str]] = {}
    for module in sorted(graph):
        by_layer.setdefault(layer_of(module), []).append(module)
    return [(by_layer[i][0], by_layer[i + 1][0]) for i in range(len(LAYERS) - 1)]


@pytest.mark.parametrize(("module", "target"), _planted_pairs())
def test_an_added_upward_import_fails_in_every_layer(module, target):
    graph = import_graph()
    graph[module] = graph[module] | {target}
    assert any(f"{module} (layer" in line and target in line for line in upward_imports(graph))


def test_no_compatibility_layer_is_left_in_an_unreleased_package():
    """pvr-gym 0.1 was never released: the old module paths and the deprecated wrappers are gone, not
    aliased (one way in for each thing)."""
    import importlib

    for old in ("pvr_gym.config", "pvr_gym.leaderboard", "pvr_gym.bench.verify", "pvr_gym.wrappers", "pvr_gym._moved"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)
