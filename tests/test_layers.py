"""The package is layered, and no import runs back up a layer (lazy imports inside functions included).

    utilities (atomic, files, seeds, perf.omp, lockfile) -> envs -> defaults, encoders -> env and the
    package root (``import pvr_gym`` registers the ids) -> data, baselines, perf, demo -> bench, analysis
    -> board -> cli

A module may import its own layer and any layer below; an import of a higher layer fails here, naming
both modules.
"""

from __future__ import annotations

import pytest
from test_import_graph import import_graph

LAYERS: list[tuple[str, ...]] = [
    ("pvr_gym.atomic", "pvr_gym.files", "pvr_gym.hashing", "pvr_gym.seeds", "pvr_gym.perf.omp", "pvr_gym.lockfile"),
    ("pvr_gym.envs",),
    ("pvr_gym.defaults", "pvr_gym.encoders"),
    ("pvr_gym.env", "pvr_gym"),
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


@pytest.mark.parametrize(
    ("module", "target"),
    [("pvr_gym.bench.jobs", "pvr_gym.board.files"), ("pvr_gym.encoders.weights", "pvr_gym.env.config")],
)
def test_an_added_upward_import_fails(module, target):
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
