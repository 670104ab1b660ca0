"""Learners behind one protocol: the pipeline trains whatever learner a config names (no type switch), a
registered learner runs through it, and both built-in configs share one optimisation definition."""

from __future__ import annotations

import dataclasses
import json
from typing import ClassVar

import pytest

from pvr_gym.baselines import TrainConfig
from pvr_gym.baselines.learner import (
    OptimisationFields,
    get_learner,
    learner_for,
    learner_names,
    register_learner,
)
from pvr_gym.baselines.pipeline import Observer, train_and_evaluate
from pvr_gym.baselines.transformer import CTConfig


@dataclasses.dataclass(frozen=True)
class ConstantConfig(OptimisationFields):
    learner: ClassVar[str] = "constant-test"
    action: float = 0.0


class ConstantLearner:
    """A learner whose policy is one number: enough to see which hooks the pipeline calls."""

    name = "constant-test"
    config_type = ConstantConfig

    def __init__(self):
        self.calls: list[str] = []

    def env_configs(self, sources, cfg, scene):
        self.calls.append("env_configs")
        return {d.config["task"]: scene(d) for d, _, _ in sources}

    def batch_label(self, cfg):
        return f"{cfg.batch_size} numbers"

    def fit(self, sources, cfg, out, envs, *, device, meta, on_batch):
        self.calls.append("fit")
        out.mkdir(parents=True, exist_ok=True)
        (out / "policy.json").write_text(json.dumps({"action": cfg.action}))
        return cfg.action, {"train_loss": 0.0, "val_loss": None, "train_seconds": 0.0}

    def load(self, out, envs):
        self.calls.append("load")
        return json.loads((out / "policy.json").read_text())["action"]

    def agent(self, policy):
        return policy


class _Demos:
    config = {"task": "BinPicking", "camera": "corner4", "image_size": 64, "render_profile": "fast"}


class _Encoder:
    name, dtype_name, runtime = "efficientnet-lite2", "fp32", "torch"


class _Seen(Observer):
    def __init__(self):
        self.events: list[str] = []

    def training(self, n_batches, batch):
        self.events.append(f"training {n_batches} x {batch}")

    def loaded(self, folder):
        self.events.append("loaded")


def test_the_pipeline_trains_then_reuses_whatever_learner_the_config_names(tmp_path):
    learner = register_learner(ConstantLearner())
    assert "constant-test" in learner_names() and get_learner("constant-test") is learner
    cfg = ConstantConfig(action=0.5, n_batches=7, batch_size=3)
    seen = _Seen()
    first = train_and_evaluate([(_Demos(), None, 100)], cfg, tmp_path / "p", encoder=_Encoder(), observer=seen)
    assert first.policy == 0.5 and first.stats is not None
    assert first.env_configs["BinPicking"]["pvr"] == "efficientnet-lite2"  # the scene the demos were made in
    again = train_and_evaluate(
        [(_Demos(), None, 100)], cfg, tmp_path / "p", encoder=_Encoder(), observer=seen, reuse=True
    )
    assert again.policy == 0.5 and again.stats is None
    assert learner.calls == ["env_configs", "fit", "env_configs", "load"]
    assert seen.events == ["training 7 x 3 numbers", "loaded"]


def test_a_learner_and_its_config_must_name_each_other():
    class Other(ConstantLearner):
        name = "other-test"

    with pytest.raises(ValueError, match="ConstantConfig.learner must be 'other-test'"):
        register_learner(Other())
    with pytest.raises(ValueError, match="unknown learner 'nope'; valid: .*bc.*ct"):
        get_learner("nope")
    with pytest.raises(TypeError, match="dict is not a learner's config"):
        learner_for({})
    assert learner_for(TrainConfig()).name == "bc" and learner_for(CTConfig()).name == "ct"


def test_bc_and_the_transformer_share_one_optimisation_definition():
    shared = [f.name for f in dataclasses.fields(OptimisationFields)]
    assert shared == ["lr", "batch_size", "n_batches", "seed", "val_fraction"]
    for cls in (TrainConfig, CTConfig):
        assert issubclass(cls, OptimisationFields)
        assert [f.name for f in dataclasses.fields(cls)][: len(shared)] == shared
    assert (TrainConfig().batch_size, CTConfig().batch_size) == (256, 64)  # a learner may change a default


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("lr", 0.0, "lr must be in"),
        ("lr", float("nan"), "lr must be in"),
        ("batch_size", 0, "batch_size must be in 1"),
        ("n_batches", 0, "n_batches must be in 1"),
        ("seed", -1, "seed must be in 0"),
        ("val_fraction", 1.0, r"val_fraction must be in \[0, 1\)"),
    ],
)
def test_both_configs_refuse_the_same_bad_optimisation_settings(field, value, message):
    for cls in (TrainConfig, CTConfig):
        with pytest.raises(ValueError, match=message):
            cls(**{field: value}).validate()


def test_the_transformer_config_refuses_what_it_cannot_build():
    with pytest.raises(ValueError, match="takes temporal none or te, got 'flare'"):
        CTConfig(temporal="flare").validate()
    with pytest.raises(ValueError, match="d_model 250 must be divisible by heads 4"):
        CTConfig(d_model=250).validate()
    with pytest.raises(ValueError, match="context must be an integer in 1"):
        CTConfig(context=0).validate()
