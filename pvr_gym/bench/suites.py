"""Protocol suites: versioned, declarative, hashed.

A suite fixes everything a benchmark number depends on: tasks, demos, training seeds, evaluation
episodes (and their seeds), horizon, camera, resolution, render profile, methods, perturbation
conditions and the training budget. Its ``hash`` goes into every results file; a results folder made
with another hash is refused, never mixed.

Examples:
    >>> suite = get_suite("quick"); suite.hash[:12]
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from ..defaults import DEFAULT_RENDER_PROFILE
from ..envs.tasks import PAPER_TASKS, get_task
from ..hashing import content_key
from ..seeds import DEV_SEED_BASE as DEV_SEED_BASE  # re-exported for older scripts
from ..seeds import dev_seeds, test_seeds

TRANSFORMER = "ct"  # the causal transformer of the paper's Table 2: one multitask model per seed


@dataclasses.dataclass(frozen=True)
class Method:
    """A policy recipe: head + temporal input (e.g. ``afa`` + ``te``), or the causal transformer
    (``ct``, ``ct+te``), trained once per seed over all the suite's tasks."""

    head: str = "global"
    temporal: str = "none"
    # The head's keyword arguments (e.g. ``(("dropout", 0.3),)`` for AFA), as sorted (name, value) pairs so
    # the method stays hashable. Part of the protocol; left out of the definition when empty, so suites
    # defined before the field keep their hashes.
    options: tuple[tuple[str, Any], ...] = ()
    token_layout: str = (
        "cells"  # "channels": the head reads one token per channel (left out of the definition when cells)
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", tuple(sorted((str(k), v) for k, v in self.options)))
        if self.token_layout not in ("cells", "channels"):
            raise ValueError(f"unknown token layout {self.token_layout!r}; valid: cells, channels")

    @property
    def head_kwargs(self) -> dict[str, Any]:
        """The keyword arguments the head's feature extractor is built with (``TrainConfig.head_kwargs``)."""
        return dict(self.options)

    @property
    def name(self) -> str:
        head = self.head if self.token_layout == "cells" else f"{self.head}-{self.token_layout}"
        return head if self.temporal == "none" else f"{head}+{self.temporal}"

    @property
    def multitask(self) -> bool:
        return self.head == TRANSFORMER

    @property
    def learner(self) -> str:
        """The registered learner that fits this method (``baselines.learner``): the transformer or BC."""
        return "ct" if self.multitask else "bc"

    @property
    def needs_tokens(self) -> bool:
        from ..baselines.heads import needs_tokens

        return not self.multitask and needs_tokens(self.head)


@dataclasses.dataclass(frozen=True)
class Condition:
    """An evaluation scene: clean, or a perturbation from a split at a level."""

    name: str = "clean"
    perturbation: str | None = None
    split: str = "eval"
    level: str = "medium"

    @property
    def env_overrides(self) -> dict[str, Any]:
        """The env config fields this condition sets (``PVREnvConfig.replace(**c.env_overrides)``)."""
        if self.perturbation is None:
            return {}
        return {"perturbation": self.perturbation, "split": self.split, "level": self.level}


@dataclasses.dataclass(frozen=True)
class Suite:
    name: str
    version: int
    tasks: tuple[str, ...]
    demos: int
    seeds: tuple[int, ...]
    episodes: int
    methods: tuple[Method, ...]
    conditions: tuple[Condition, ...]
    camera: str = "corner4"
    image_size: int = 224
    render_profile: str = DEFAULT_RENDER_PROFILE
    horizon: int | None = None  # None: the task table's horizon
    task_demos: tuple[tuple[str, int], ...] = ()  # (task, demos) where a task's demo count is not ``demos``
    # A companion suite: its records pair with those of suite (name, version) for the same PVR (same tasks,
    # demos, seeds and starts; a subset of its conditions), e.g. ``global`` beside a suite's ``global+te``.
    pairs_with: tuple[str, int] | None = None
    n_batches: int = 2000
    batch_size: int = 256
    num_envs: int = 2
    dtype: str = "fp32"  # the encoder's autocast dtype, for the demo features and evaluation alike
    runtime: str = "torch"  # what runs the encoder's backbone (torch / onnx), pinned like the dtype
    description: str = ""

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for m in d["methods"]:  # fields at their defaults are left out: suites defined before them keep their hashes
            if m["options"]:
                m["options"] = dict(m["options"])
            else:
                del m["options"]
            if m["token_layout"] == "cells":
                del m["token_layout"]
        for name, absent in OPTIONAL_FIELDS.items():  # left out at their defaults: older hashes stand
            if d[name] == absent:
                del d[name]
        if "task_demos" in d:
            d["task_demos"] = [list(pair) for pair in d["task_demos"]]
        if "pairs_with" in d:
            d["pairs_with"] = list(d["pairs_with"])
        return d

    def __post_init__(self) -> None:
        unknown = [t for t, _ in self.task_demos if t not in self.tasks]
        if unknown:
            raise ValueError(f"suite {self.name!r}: task_demos names {unknown}, not among its tasks {list(self.tasks)}")
        bad = [(t, n) for t, n in self.task_demos if not 1 <= n]
        if bad:
            raise ValueError(f"suite {self.name!r}: a task's demo count must be at least 1, got {bad}")

    def demos_for(self, task: str) -> int:
        """The number of demos ``task`` is trained on: its own where the suite names one, else ``demos``.

        >>> SUITES["rank"].demos_for("CoffeePull")
        25
        """
        return dict(self.task_demos).get(task, self.demos)

    def horizon_for(self, task: str) -> int:
        """The episode horizon on ``task``: the suite's, else the task table's."""
        return self.horizon or get_task(task).horizon

    def protocol(self) -> dict:
        """The definition without its prose: everything a number depends on."""
        return protocol_of(self.to_dict())

    @property
    def hash(self) -> str:
        """sha256 of :meth:`protocol`: editing the description orphans nothing."""
        return _digest(self.protocol())

    def accepts(self, digest: str, definition: dict | None = None) -> bool:
        """Whether results recorded with ``digest`` (and ``definition``) were made under this protocol.

        Besides today's hash, a file recorded before a field was added to ``Suite`` (``runtime``, ...) is
        accepted when its hash is that of its own recorded definition (of the protocol part, or of the
        whole definition for 0.1.0 files, whose hash covered the description too) and that definition,
        with the new fields at their defaults, is this protocol.
        """
        if digest == self.hash:
            return True
        if definition is None or digest not in (_digest(definition), _digest(protocol_of(definition))):
            return False
        return self.same_protocol(definition)

    def same_protocol(self, definition: dict) -> bool:
        """Whether a recorded definition describes this protocol. Fields added to ``Suite`` since it
        was recorded take their defaults (what every run before them used, e.g. ``dtype="fp32"``)."""
        defaults = {f.name: f.default for f in dataclasses.fields(Suite) if f.default is not dataclasses.MISSING}
        filled = {**json.loads(json.dumps(defaults)), **definition}
        for name, absent in OPTIONAL_FIELDS.items():  # left out of a definition that does not use them
            if filled.get(name) in (absent, list(absent) if isinstance(absent, tuple) else absent):
                filled.pop(name, None)
        return protocol_of(filled) == json.loads(json.dumps(self.protocol()))

    def episode_seeds(self, seed: int) -> list[int]:
        """The (test) evaluation starts for training seed ``seed``: the same for every method and
        condition (paired comparisons), all below the dev and demo seeds."""
        return test_seeds(seed, self.episodes)

    def dev_episode_seeds(self, seed: int, episodes: int | None = None) -> list[int]:
        """Starts for tuning (recipes, TE parameters): disjoint from the reported test starts and the demos."""
        return dev_seeds(seed, episodes or self.episodes)

    def method(self, name: str) -> Method:
        for m in self.methods:
            if m.name == name:
                return m
        raise ValueError(
            f"suite {self.name!r} has no method {name!r}; valid: {', '.join(m.name for m in self.methods)}"
        )


PROSE_FIELDS = ("description",)
OPTIONAL_FIELDS: dict[str, Any] = {"task_demos": (), "pairs_with": None}  # absent from a definition at these

# What a companion suite must share with the suite it pairs with, so that its episodes are the same starts.
PAIRED_FIELDS = (
    "tasks",
    "demos",
    "task_demos",
    "seeds",
    "episodes",
    "camera",
    "image_size",
    "render_profile",
    "horizon",
    "n_batches",
    "batch_size",
    "dtype",
    "runtime",
)


def companion_problems(companion: Suite, base: Suite) -> list[str]:
    """Why ``companion``'s records cannot pair with ``base``'s ([] when they can): every field that fixes
    the starts, demos and training must be the same, and its conditions must be among the base's.

    >>> companion_problems(SUITES["rank"], SUITES["rank"])
    []
    """
    problems = [
        f"{name}: {getattr(companion, name)!r} here, {getattr(base, name)!r} in {base.name} v{base.version}"
        for name in PAIRED_FIELDS
        if getattr(companion, name) != getattr(base, name)
    ]
    extra = [c.name for c in companion.conditions if c not in base.conditions]
    if extra:
        problems.append(f"conditions {extra} are not among {base.name} v{base.version}'s")
    return problems


def protocol_of(definition: dict) -> dict:
    """A suite definition (``Suite.to_dict()`` or a recorded one) without its prose fields."""
    return {k: v for k, v in definition.items() if k not in PROSE_FIELDS}


def _digest(d: dict) -> str:
    return content_key(d)


CLEAN = Condition("clean")
TEXTURE = Condition("texture", "texture")
LIGHT = Condition("light", "light")


def severity(factor: str, level: str) -> Condition:
    """A perturbed condition at a calibrated severity, named ``<factor>-<level>`` (e.g. ``texture-2``)."""
    return Condition(f"{factor}-{level}", factor, "eval", level)


RANK_TEXTURE, RANK_LIGHT = "3", "2"  # measured on dev starts per task (docs/benchmark.md, "The rank suite")

ROBUSTNESS_V1 = Suite(
    name="robustness",
    version=1,
    tasks=("BinPicking", "CoffeePull", "PegInsertSide"),
    demos=25,
    seeds=(0, 1),
    episodes=10,
    methods=(Method("global", "te"), Method("afa", "te")),
    conditions=(
        CLEAN,
        severity("texture", "3"),
        severity("texture", "4"),
        severity("light", "2"),
        severity("light", "3"),
    ),
    render_profile="fast",
    n_batches=2000,
    batch_size=256,
    num_envs=4,
    runtime="onnx",
    description=(
        "the paper's robustness comparison, AFA + TE vs global + TE, at two calibrated severities of texture and of "
        "light (docs/perturbations.md, 'Severities, measured'): 3 mid-range tasks x 2 seeds x 4 perturbed conditions x 10 = 240 "
        "paired perturbed episodes per method (80% power for a 10-point paired difference); ~2 h on 2 CPU cores "
        "(resumable)"
    ),
)

# v2: AFA with dropout 0.3 on its pooled vector, the recipe that stopped AFA memorising its 25 demos and was
# point-best clean and under texture on dev starts (docs/afa-sweep.json, docs/benchmark.md "AFA recipes, measured").
# Everything else is v1's, so v1's global+te is v2's baseline recipe too.
ROBUSTNESS_V2 = dataclasses.replace(
    ROBUSTNESS_V1,
    version=2,
    methods=(Method("global", "te"), Method("afa", "te", options=(("dropout", 0.3),))),
    description=(
        "the paper's robustness comparison, AFA + TE (dropout 0.3 on the pooled vector, chosen on dev starts) vs "
        "global + TE, at two calibrated severities of texture and of light (docs/perturbations.md, 'Severities, "
        "measured'): 3 mid-range tasks x 2 seeds x 4 perturbed conditions x 10 = 240 paired perturbed episodes per "
        "method (80% power for a 10-point paired difference); ~2 h on 2 CPU cores (resumable)"
    ),
)

# rank v1: its verdicts are about its three tasks; v2 samples MetaWorld's tasks (docs/benchmark.md, "Across tasks").
RANK_V1 = Suite(
    name="rank",
    # v1: tasks and severities chosen on dev starts (docs/benchmark.md, "The rank suite"): the three tasks of five
    # mid-range ones where the offline PVRs differ most and the random floor is off every pretrained
    # PVR; texture 3 and light 2, the severities that grade (below clean, off the floor) on all three.
    version=1,
    tasks=("CoffeePull", "PegInsertSide", "Disassemble"),
    demos=25,
    seeds=(0, 1, 2),
    episodes=12,
    methods=(Method("global", "te"),),
    conditions=(CLEAN, severity("texture", RANK_TEXTURE), severity("light", RANK_LIGHT)),
    render_profile="fast",
    n_batches=2000,
    batch_size=256,
    num_envs=4,
    runtime="onnx",
    description=(
        "ranks PVRs: global+te on 3 tasks x 3 training seeds x 3 conditions (clean, texture, light) x 12 = 324 "
        "paired episodes per PVR, sized by `pvr-gym power` to resolve a 15-point pooled PVR-minus-PVR "
        "difference with margin for the training seeds (measured q 0.22-0.28: 90 pairs for 80% power); "
        "~30 min per PVR on a 2-core CPU (resumable)"
    ),
)

# rank v2: the tasks are a sample. Its tasks and their demo counts are the survey's pool, frozen by the rule
# (`python -m pvr_gym.bench.task_pool docs/task-survey-50.json --suite`; tests/test_task_pool.py holds them to
# it); one training seed and few starts per task, sized by `pvr-gym power` over tasks x starts.
# v1's recipe (global+te, fast, ONNX, 2,000 x 256) on the pool, chosen on the default PVR and its random floor only.
RANK_V2 = dataclasses.replace(
    RANK_V1,
    version=2,
    tasks=(
        "Assembly",
        "BinPicking",
        "CoffeePull",
        "CoffeePush",
        "DialTurn",
        "DoorLock",
        "DoorUnlock",
        "HandInsert",
        "HandlePull",
        "HandlePullSide",
        "LeverPull",
        "PegUnplugSide",
        "PickOutOfHole",
        "PickPlace",
        "PickPlaceWall",
        "PlateSlide",
        "Push",
        "PushBack",
        "PushWall",
        "Reach",
        "ReachWall",
        "StickPush",
        "Sweep",
        "WindowOpen",
    ),
    task_demos=(
        ("Assembly", 10),
        ("DoorUnlock", 10),
        ("PlateSlide", 10),
        ("StickPush", 5),
        ("Sweep", 10),
        ("WindowOpen", 5),
    ),
    seeds=(0,),
    # 24 tasks x 24 paired starts: 84% power at a 10-point across-task difference (`pvr-gym power`, between-task
    # SD 10.5), where 24 x 36 buys 90% at a quarter more time.
    episodes=8,
    description=(
        "ranks PVRs across tasks: global+te on the 50-task survey's pool of 24 tasks x 1 training seed x 3 "
        "conditions (clean, texture, light) x 8 starts = 24 paired episodes a task, tasks as the sample "
        "(Student's t over per-task differences); sized by `pvr-gym power` over tasks x starts; ~54 min per PVR "
        "on a 2-core CPU at the survey's median costs (resumable)"
    ),
)


# The TE gain on rank v2's tasks (the paper's Table 3 per PVR): `global` on the clean starts of rank v2, whose
# `global+te` records it pairs with (docs/benchmark.md: a companion costs less than half a second method).
RANK_TE_V1 = dataclasses.replace(
    RANK_V2,
    name="rank-te",
    version=1,
    methods=(Method("global", "none"),),
    conditions=(CLEAN,),
    pairs_with=(RANK_V2.name, RANK_V2.version),
    description=(
        "the TE gain beside rank v2 (the paper's Table 3): global without TE on rank v2's tasks, demos, seed and "
        "clean starts; the board pairs each record with the same PVR's rank v2 global+te episode"
    ),
)

SUITES: dict[str, Suite] = {
    "smoke": Suite(
        name="smoke",
        version=1,
        tasks=("DrawerOpen",),
        demos=2,
        seeds=(0,),
        episodes=2,
        methods=(Method("global", "none"), Method("global", "te")),
        conditions=(CLEAN, TEXTURE),
        image_size=64,
        render_profile="fast",
        n_batches=20,
        batch_size=32,
        description="CI-sized: one task, two demos, two methods, seconds to minutes",
    ),
    "quick": Suite(
        name="quick",
        # v5: the encoder on ONNX Runtime (v4's records were PyTorch eager's). v6: texture at calibrated
        # severity 4 (a realistic material at alpha 0.4; dev starts 2/12 against 6/12 clean) instead of
        # the old "medium" level, where every method scored 0.
        version=6,
        tasks=("BinPicking",),
        demos=25,
        seeds=(0,),
        episodes=12,
        methods=(Method("global", "none"), Method("global", "te")),
        conditions=(CLEAN, severity("texture", "4")),
        render_profile="fast",
        n_batches=2000,
        batch_size=256,
        num_envs=4,
        runtime="onnx",
        description=(
            "the main job: BinPicking with 25 demos (chosen by measurement: off the floor and the ceiling), "
            "global vs global+TE, clean vs texture at severity 4; 12 paired episodes per cell; ~13 min on a slow 2-core CPU"
        ),
    ),
    "standard": Suite(
        name="standard",
        version=1,
        tasks=("BinPicking", "PegInsertSide"),
        demos=25,
        seeds=(0, 1, 2),
        episodes=75,
        methods=(Method("global", "none"), Method("global", "te")),
        conditions=(CLEAN,),
        render_profile="fast",
        n_batches=2000,
        batch_size=256,
        num_envs=4,
        description=(
            "sized by a power analysis to resolve TE's effect: 2 tasks x 3 seeds x 75 = 450 paired episodes per "
            "method, clean scenes (80% power for a 7-point paired difference); ~75 min on 2 CPU cores (resumable)"
        ),
    ),
    "robustness": ROBUSTNESS_V2,
    "rank": RANK_V2,
    "rank-te": RANK_TE_V1,
    "paper": Suite(
        name="paper",
        version=2,  # v2: the causal transformer (ct, ct+te) joined the methods
        tasks=tuple(t.display_name for t in PAPER_TASKS),
        demos=25,
        seeds=(0, 1, 2, 3, 4),
        episodes=20,
        methods=(
            Method("global", "none"),
            Method("global", "flare"),
            Method("global", "te"),
            Method("afa", "te"),
            Method("spatial-softmax", "te"),
            Method("tokenlearner", "te"),
            Method(TRANSFORMER, "none"),
            Method(TRANSFORMER, "te"),
        ),
        conditions=(CLEAN, TEXTURE, LIGHT),
        description="the paper's protocol: 10 tasks, 25 demos, 5 seeds, clean + texture + light, every method",
    ),
    "ct": Suite(
        name="ct",
        version=1,
        tasks=("PegInsertSide", "BinPicking", "Disassemble", "CoffeePull"),
        demos=25,
        seeds=(0, 1, 2),
        episodes=20,
        methods=(Method(TRANSFORMER, "none"), Method(TRANSFORMER, "te")),
        conditions=(CLEAN,),
        render_profile="fast",
        num_envs=4,
        description=(
            "the paper's Table 2: one causal transformer per seed trained on the four tasks' demos together "
            "(context 12, chunks of 12), CT vs CT + TE, clean scenes"
        ),
    ),
    "video": Suite(
        name="video",
        version=1,
        tasks=tuple(t.display_name for t in PAPER_TASKS),
        demos=25,
        seeds=(0, 1, 2),
        episodes=20,
        methods=(Method("global", "none"), Method("global", "te")),
        conditions=(CLEAN,),
        num_envs=4,
        description=(
            "the paper's Table 1: run once per video PVR (--pvr timesformer-b16, videomae-b16, vivit-b16) and once "
            "for the single-frame vit-b16; each step's clip is the env's last T frames; the summary records the "
            "encoder's inference time per step (the table's first row). GPU-sized"
        ),
    ),
}


# Versions replaced by a newer one, kept so the submissions made with them still validate and verify.
RETIRED_SUITES: tuple[Suite, ...] = (ROBUSTNESS_V1, RANK_V1)


def get_suite(name: str, version: int | None = None) -> Suite:
    """The suite ``name``: its current version, or ``version`` (a retired one still validates and verifies
    the submissions made with it)."""
    try:
        suite = SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r}; valid suites: {', '.join(SUITES)}") from None
    if version is None or version == suite.version:
        return suite
    for old in RETIRED_SUITES:
        if old.name == name and old.version == version:
            return old
    known = sorted([suite.version, *(s.version for s in RETIRED_SUITES if s.name == name)])
    raise ValueError(f"suite {name!r} has no version {version}; known versions: {', '.join(map(str, known))}")
