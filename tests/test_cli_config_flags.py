"""The CLI's training options are generated from the configs: every field is a flag (a field added to a
config gets one), a config file gives any of them, and a flag that does not apply is refused."""

from __future__ import annotations

import argparse
import dataclasses
import json

import pytest

from pvr_gym.baselines import TrainConfig
from pvr_gym.baselines.transformer import CTConfig
from pvr_gym.cli import build_parser
from pvr_gym.cli.config_flags import add_config_file_flag, add_config_flags, config_from_args, field_docs
from pvr_gym.cli.train import _head_kwargs


def _train_args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["train", *argv])


def test_a_field_added_to_a_config_gets_a_flag_with_its_docstring_line():
    @dataclasses.dataclass(frozen=True)
    class WithWarmup(TrainConfig):
        """BC with a warm-up.

        Attributes:
            warmup_batches: batches at a linearly rising learning rate.
        """

        warmup_batches: int = 0

    parser = argparse.ArgumentParser()
    flags = add_config_flags(parser, [WithWarmup])
    assert "--warmup-batches" in parser.format_help()
    assert "batches at a linearly rising learning rate (default: 0)" in " ".join(parser.format_help().split())
    cfg = config_from_args(WithWarmup, parser.parse_args(["--warmup-batches", "50", "--lr", "0.001"]), flags)
    assert (cfg.warmup_batches, cfg.lr, cfg.batch_size) == (50, 0.001, 256)


def test_every_training_field_of_both_learners_is_a_train_flag():
    help_text = " ".join(build_parser()._subparsers._group_actions[0].choices["train"].format_help().split())
    fields = {f.name for cls in (TrainConfig, CTConfig) for f in dataclasses.fields(cls)}
    missing = [f for f in fields if f != "head" and f"--{f.replace('_', '-')}" not in help_text]
    assert not missing
    for flag in ("--token-layout", "--te-frequencies", "--te-scale", "--te-mode", "--dropout", "--weight-decay"):
        assert flag in help_text
    assert "--early-stop" in help_text and "--level {1,2,3,4,5,easy,medium,hard}" in help_text
    assert "default: 256 (bc), 64 (ct)" in help_text  # one flag, each learner's own default


def test_flags_build_each_learners_config_and_the_old_spellings_still_parse():
    args = _train_args("--head", "afa", "--te", "--batches", "30", "--dropout", "0.2", "--weight-decay", "0.01")
    cfg = config_from_args(TrainConfig, args, args.config_flags, head="afa", head_kwargs=_head_kwargs(args, "afa"))
    assert (cfg.head, cfg.temporal, cfg.n_batches, cfg.weight_decay) == ("afa", "te", 30, 0.01)
    assert cfg.head_kwargs == {"dropout": 0.2}
    ct = config_from_args(CTConfig, _train_args("--head", "ct", "--depth", "2"), args.config_flags)
    assert (ct.depth, ct.batch_size, ct.temporal) == (2, 64, "te")


def test_a_flag_that_does_not_apply_is_refused_naming_what_it_is_for():
    args = _train_args("--head", "ct", "--weight-decay", "0.1")
    with pytest.raises(ValueError, match="--weight-decay does not apply here \\(CTConfig\\); it is for bc"):
        config_from_args(CTConfig, args, args.config_flags)
    with pytest.raises(ValueError, match="--dropout is an option of the afa head, not of global"):
        _head_kwargs(_train_args("--dropout", "0.1"), "global")
    with pytest.raises(SystemExit):
        _train_args("--lr", "nan")
    with pytest.raises(SystemExit):
        _train_args("--te-mode", "bogus")


def test_a_config_file_gives_fields_and_flags_override_it(tmp_path):
    path = tmp_path / "train.json"
    path.write_text(json.dumps({"lr": 0.003, "n_batches": 12, "net_arch": [64, 32]}))
    parser = argparse.ArgumentParser()
    add_config_file_flag(parser)
    flags = add_config_flags(parser, [TrainConfig])
    cfg = config_from_args(TrainConfig, parser.parse_args(["--config", str(path), "--n-batches", "5"]), flags)
    assert (cfg.lr, cfg.n_batches, cfg.net_arch) == (0.003, 5, (64, 32))
    path.write_text(json.dumps({"lr": 0.003, "learning_rate": 1}))
    with pytest.raises(ValueError, match="learning_rate not TrainConfig field\\(s\\); valid: lr, batch_size"):
        config_from_args(TrainConfig, parser.parse_args(["--config", str(path)]), flags)


def test_field_docs_read_shared_lines_and_continuations():
    docs = field_docs(TrainConfig)
    assert docs["te_scale"].startswith("TE's s")
    assert "one per channel" in docs["token_layout"]  # a continued line
    assert docs["weight_decay"].startswith("Adam's L2 penalty")
