"""The dependency lock: which file pins the set-up, whether this environment was installed from it, and
whether ``pyproject.toml`` and the lock still agree.

``requirements/cpu.lock`` pins every package of the CPU set-up with hashes (``bash scripts/lock.sh``
writes it, ``scripts/setup.sh`` installs it). ``requirements/gpu.lock`` is the same minus the torch
stack, for a machine that brings its own CUDA build of torch. Records name the lock they were made
under (``versions["lock"]``), so a verification under the same lock on the same machine kind is held to
identical.

This module needs only the standard library and ``packaging`` (pip's copy if no other): the lock script
runs it before any virtualenv exists.

Examples:
    >>> status = lock_status()
    >>> status.label          # 'cpu:1f0c...' (installed from the lock) or 'none' (outside it)
    >>> status.differences    # [('numpy', '2.4.6', '2.5.0'), ...]: locked, installed
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import re
import sys
from pathlib import Path
from typing import Any

try:
    from packaging.markers import Marker
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name
    from packaging.version import Version
except ImportError:  # the lock script, before the venv exists
    from pip._vendor.packaging.markers import Marker  # type: ignore[assignment,no-redef]
    from pip._vendor.packaging.requirements import Requirement  # type: ignore[assignment,no-redef]
    from pip._vendor.packaging.utils import canonicalize_name  # type: ignore[assignment,no-redef]
    from pip._vendor.packaging.version import Version  # type: ignore[assignment,no-redef]

REPO = Path(__file__).resolve().parents[1]
LOCKS = ("cpu", "gpu")
# What gpu.lock leaves to the machine: the CUDA build of torch and what it brings.
TORCH_STACK = re.compile(r"^(torch|torchvision|torchaudio|triton|nvidia-.*|cuda-.*)$")
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


@dataclasses.dataclass(frozen=True)
class Pin:
    name: str  # canonical
    version: str
    marker: str | None

    def applies(self, env: dict[str, str] | None = None) -> bool:
        """Whether this pin is for this interpreter and platform (a universal lock has one per fork)."""
        return self.marker is None or Marker(self.marker).evaluate(env)


PACKAGED = Path(__file__).resolve().parent / "requirements"  # a wheel's copy (pyproject's package-data)


def lock_path(name: str = "cpu", repo: Path | None = None) -> Path:
    """``requirements/<name>.lock`` of ``repo``; by default the checkout's, else the installed wheel's copy."""
    if name not in LOCKS:
        raise ValueError(f"unknown lock {name!r}; valid: {', '.join(LOCKS)}")
    if repo is None:
        local = REPO / "requirements" / f"{name}.lock"
        return local if local.exists() else PACKAGED / f"{name}.lock"
    return repo / "requirements" / f"{name}.lock"


def read_pins(path: Path) -> list[Pin]:
    """Every ``name==version [; marker]`` line of a lock file (hash lines and comments skipped)."""
    pins = []
    for line in Path(path).read_text().splitlines():
        m = _PIN.match(line.strip())
        if m:
            pins.append(Pin(canonicalize_name(m.group(1)), m.group(2), m.group(3)))
    return pins


def header(path: Path, key: str) -> str | None:
    """A ``# key: value`` line of the lock's header."""
    for line in Path(path).read_text().splitlines():
        if line.startswith(f"# {key}: "):
            return line.split(": ", 1)[1].strip()
    return None


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _requirement_lines(path: Path) -> list[str]:
    return [s for line in Path(path).read_text().splitlines() if (s := line.split("#", 1)[0].strip())]


def lock_inputs(repo: Path = REPO) -> dict[str, Any]:
    """What the lock is computed from: pyproject's dependencies, extras and Python range, and the two .in files."""
    import tomllib

    project = tomllib.loads((repo / "pyproject.toml").read_text())["project"]
    return {
        "requires-python": project.get("requires-python"),
        "dependencies": project.get("dependencies", []),
        "optional-dependencies": project.get("optional-dependencies", {}),
        "lock.in": _requirement_lines(repo / "requirements" / "lock.in"),
        "no-deps.in": _requirement_lines(repo / "requirements" / "no-deps.in"),
    }


def inputs_hash(repo: Path = REPO) -> str:
    blob = json.dumps(lock_inputs(repo), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def consistency_problems(repo: Path = REPO, lock: str = "cpu") -> list[str]:  # a checkout's inputs
    """Why the lock no longer matches its inputs; empty when it does.

    Each requirement of pyproject.toml (every extra included) and of the .in files must be pinned in the
    lock at a version it admits, and the inputs' hash must be the one the lock was generated from.
    """
    path = lock_path(lock, repo)
    if not path.exists():
        return [f"{path} is missing; run: bash scripts/lock.sh"]
    pins: dict[str, list[Pin]] = {}
    for p in read_pins(path):
        pins.setdefault(p.name, []).append(p)
    inputs = lock_inputs(repo)
    wanted = [("pyproject.toml dependencies", r) for r in inputs["dependencies"]]
    for extra, reqs in sorted(inputs["optional-dependencies"].items()):
        wanted += [(f"pyproject.toml extra [{extra}]", r) for r in reqs]
    wanted += [("requirements/lock.in", r) for r in inputs["lock.in"]]
    wanted += [("requirements/no-deps.in", r) for r in inputs["no-deps.in"]]
    problems = []
    for where, text in wanted:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        if lock == "gpu" and TORCH_STACK.match(name):
            continue
        if name not in pins:
            problems.append(f"{req.name} ({where}: {text!r}) is not in {path.name}; run: bash scripts/lock.sh")
            continue
        bad = [p.version for p in pins[name] if not req.specifier.contains(Version(p.version), prereleases=True)]
        if bad:
            problems.append(
                f"{req.name} is locked at {', '.join(bad)}, which {where} ({text!r}) does not admit; "
                "run: bash scripts/lock.sh"
            )
    recorded = header(path, "inputs")
    if recorded != inputs_hash(repo):
        problems.append(
            f"{path.name} was generated from other inputs (header 'inputs: {recorded}', now {inputs_hash(repo)}): "
            "pyproject.toml or requirements/*.in changed since; run: bash scripts/lock.sh"
        )
    return problems


@dataclasses.dataclass(frozen=True)
class LockStatus:
    """How this environment stands against the repository's locks."""

    lock: str | None  # "cpu" or "gpu": the lock this environment matches; None: neither
    sha256: str | None  # that lock file's sha256
    differences: tuple[tuple[str, str, str | None], ...]  # against the cpu lock: (name, locked, installed or None)

    @property
    def label(self) -> str:
        """What records store in ``versions["lock"]``: ``cpu:<sha256>``, or ``none`` outside the locks."""
        return f"{self.lock}:{self.sha256}" if self.lock else "none"

    def describe(self) -> str:
        if self.lock:
            return f"installed from requirements/{self.lock}.lock (sha256 {self.sha256[:16]}...)"  # type: ignore[index]
        if not self.differences:
            return "no lock file found beside the package (installed from a wheel?)"
        shown = ", ".join(f"{n} {have or 'missing'} (locked {want})" for n, want, have in self.differences[:5])
        more = f" and {len(self.differences) - 5} more" if len(self.differences) > 5 else ""
        return f"outside the lock: {len(self.differences)} package(s) differ: {shown}{more}"


def _installed() -> dict[str, str]:
    from importlib import metadata

    out: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            out[canonicalize_name(name)] = dist.version
    return out


def _differences(path: Path, installed: dict[str, str]) -> list[tuple]:
    out = []
    for p in read_pins(path):
        if not p.applies():
            continue
        have = installed.get(p.name)
        if have is None or Version(have).public != Version(p.version).public:
            out.append((p.name, p.version, have))
    return out


@functools.cache
def lock_status(repo: Path | None = None) -> LockStatus:
    """Whether the installed packages are exactly a lock's pins (packages beyond the lock, such as a PVR
    plugin, are allowed: they do not change what the lock pins)."""
    cpu = lock_path("cpu", repo)
    if not cpu.exists():
        return LockStatus(None, None, ())
    installed = _installed()
    diff = _differences(cpu, installed)
    if not diff:
        return LockStatus("cpu", file_sha256(cpu), ())
    gpu = lock_path("gpu", repo)
    if gpu.exists() and not _differences(gpu, installed) and "torch" in installed:
        return LockStatus("gpu", file_sha256(gpu), tuple(diff))
    return LockStatus(None, None, tuple(diff))


def write_gpu_lock(cpu: Path, gpu: Path) -> None:
    """``gpu.lock``: ``cpu.lock`` without the torch stack's entries (each pin with its hash lines)."""
    lines = Path(cpu).read_text().splitlines()
    out, skipping = [], False
    for line in lines:
        m = _PIN.match(line.strip())
        if m:
            skipping = bool(TORCH_STACK.match(canonicalize_name(m.group(1))))
        elif not (line.startswith(" ") or line.startswith("\t")):
            skipping = False
        if not skipping:
            out.append(line)
    text = "\n".join(out) + "\n"
    text = text.replace(
        "# pvr-gym's lock: every package of the CPU set-up",
        "# pvr-gym's GPU lock: cpu.lock without torch, torchvision, triton and the nvidia-*/cuda-* wheels, which\n"
        "# come from the machine's own CUDA build of torch (docs/install.md). Every other package",
        1,
    ).replace("-r requirements/cpu.lock", "-r requirements/gpu.lock")
    Path(gpu).write_text(text)


def main(argv: list[str]) -> int:
    if argv[:1] == ["inputs-hash"]:
        print(inputs_hash())
        return 0
    if argv[:1] == ["gpu-lock"] and len(argv) == 3:
        write_gpu_lock(Path(argv[1]), Path(argv[2]))
        return 0
    if argv[:1] == ["matches"] and len(argv) == 2:
        status = lock_status()
        print(status.describe())
        return 0 if status.lock == argv[1] else 1
    if argv[:1] == ["check"]:
        problems = consistency_problems() + consistency_problems(lock="gpu")
        print("\n".join(problems) or "the locks agree with pyproject.toml and requirements/*.in")
        return 1 if problems else 0
    print("usage: python pvr_gym/lockfile.py inputs-hash | gpu-lock CPU GPU | matches cpu|gpu | check", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
