"""Old import paths of modules that moved into sub-packages (0.2): they still work, with one
``DeprecationWarning`` per path, for one release.

``import pvr_gym.leaderboard`` (or ``from pvr_gym.config import PVREnvConfig``) finds this finder first;
it imports the module's new home and puts that very module object under the old name too, so classes,
functions and module state are shared (``pvr_gym.config.PVREnvConfig is pvr_gym.env.config.PVREnvConfig``).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

MOVED = {
    "pvr_gym.config": "pvr_gym.env.config",
    "pvr_gym.observation": "pvr_gym.env.observation",
    "pvr_gym.factory": "pvr_gym.env.factory",
    "pvr_gym.vector": "pvr_gym.env.vector",
    "pvr_gym.registration": "pvr_gym.env.registration",
    "pvr_gym.sb3": "pvr_gym.env.sb3",
    "pvr_gym.encoder_cache": "pvr_gym.env.encoder_cache",
    "pvr_gym.overlap": "pvr_gym.env.overlap",
    "pvr_gym.probe": "pvr_gym.analysis.probe",
    "pvr_gym.probe_success": "pvr_gym.analysis.probe_success",
    "pvr_gym.attention": "pvr_gym.analysis.attention",
    "pvr_gym.gallery": "pvr_gym.analysis.gallery",
    "pvr_gym.leaderboard": "pvr_gym.board.leaderboard",
    "pvr_gym.board_files": "pvr_gym.board.files",
    "pvr_gym.bench.verify": "pvr_gym.board.verify",
    "pvr_gym.bench.verification_record": "pvr_gym.board.verification_record",
    "pvr_gym.throughput": "pvr_gym.perf.throughput",
    "pvr_gym.doctor": "pvr_gym.perf.doctor",
    "pvr_gym.omp": "pvr_gym.perf.omp",
}


class MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves an old path to the module at its new one (see module docstring)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec):
        return None  # a placeholder; exec_module swaps in the real module

    def exec_module(self, module) -> None:
        new = MOVED[module.__name__]
        warnings.warn(
            f"{module.__name__} moved to {new}; the old path works until pvr-gym 0.3", DeprecationWarning, stacklevel=3
        )
        # The import system returns what sys.modules holds after exec_module: the real module.
        sys.modules[module.__name__] = importlib.import_module(new)


def install() -> None:
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())
