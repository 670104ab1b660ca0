"""Command-line flags generated from config dataclasses: every field is a ``--flag``, a ``--config`` JSON
file may give any of them, and the config is built back from what was given.

A field's flag is its name in kebab case (``te_frequencies`` -> ``--te-frequencies``), its help the
field's line in its class's ``Attributes:`` docstring, its type the field's annotation (``bool`` gives
``--x`` / ``--no-x``, ``tuple[int, ...]`` takes several values, ``dict`` takes JSON). A flag left out keeps
the config's own default, so one parser serves configs whose defaults differ (BC and the transformer).
No library does this here: tyro, jsonargparse and draccus were measured (docs/architecture.md).

Examples:
    >>> import argparse, dataclasses
    >>> @dataclasses.dataclass(frozen=True)
    ... class Fit:
    ...     '''Attributes:
    ...         lr: the learning rate.
    ...     '''
    ...     lr: float = 0.1
    >>> p = argparse.ArgumentParser()
    >>> flags = add_config_flags(p, [Fit])
    >>> config_from_args(Fit, p.parse_args(["--lr", "0.5"]), flags)
    Fit(lr=0.5)
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import re
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

PREFIX = "config_"  # the namespace attribute of a generated flag: config_<field>


@dataclasses.dataclass(frozen=True)
class Flag:
    """One generated flag: the field it sets and the configs that have that field."""

    field: str
    option: str
    owners: tuple[str, ...]


def field_docs(cls: type) -> dict[str, str]:
    """Each field's line in the ``Attributes:`` sections of ``cls``'s docstring and its bases'
    (``a, b: text`` documents both); the nearest class wins."""
    docs: dict[str, str] = {}
    for klass in reversed(inspect.getmro(cls)):
        text = inspect.getdoc(klass) or ""
        section = re.split(r"^Attributes:\s*$", text, maxsplit=1, flags=re.M)
        if len(section) < 2:
            continue
        current: list[str] = []
        for line in section[1].splitlines():
            m = re.match(r"^\s{4}([a-z_][a-z0-9_, ]*):\s*(.*)$", line)
            if m:
                current = [name.strip() for name in m.group(1).split(",")]
                for name in current:
                    docs[name] = m.group(2).strip()
            elif line.startswith(" " * 8) and current:
                for name in current:
                    docs[name] += " " + line.strip()
            elif line.strip() and not line.startswith(" "):
                break  # the next section
    return docs


def plain(text: str) -> str:
    """A docstring line as terminal text: ``code`` and :role:`target` marks dropped."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return text.replace("``", "").replace("%", "%%")


def _parser_for(kind: Any, option: str) -> dict[str, Any]:
    """``add_argument`` keywords for a field annotated ``kind``."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return _parser_for(rest[0], option)
    if kind is bool:
        return {"action": argparse.BooleanOptionalAction}
    if kind in (int, float):
        return {"type": _number(kind, option), "metavar": kind.__name__.upper()}
    if kind is str:
        return {"type": str, "metavar": "STR"}
    if origin is tuple and args and args[-1] is Ellipsis:
        return {"type": _number(args[0], option), "nargs": "+", "metavar": args[0].__name__.upper()}
    if kind is dict or origin is dict:
        return {"type": _json_object(option), "metavar": "JSON"}
    raise TypeError(f"no command-line form for a field of type {kind!r} ({option})")


def _number(kind: type, option: str) -> Callable[[str], Any]:
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{option} must be finite, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


def _json_object(option: str) -> Callable[[str], dict]:
    def parse(text: str) -> dict:
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise argparse.ArgumentTypeError(
                f"{option} takes a JSON object, e.g. '{{\"dropout\": 0.1}}': {exc}"
            ) from None
        if not isinstance(value, dict):
            raise argparse.ArgumentTypeError(f"{option} takes a JSON object, got {type(value).__name__}")
        return value

    parse.__name__ = "JSON object"
    return parse


def _default_text(defaults: Mapping[str, Any]) -> str:
    values = list(defaults.values())
    if all(v == values[0] for v in values):
        return f"default: {_show(values[0])}"
    return "default: " + ", ".join(f"{_show(v)} ({owner})" for owner, v in defaults.items())


def _show(value: Any) -> str:
    if isinstance(value, tuple):
        return " ".join(map(str, value))
    return json.dumps(value) if isinstance(value, dict) else str(value)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def add_config_flags(
    parser: argparse.ArgumentParser,
    configs: Sequence[type],
    *,
    title: str | None = None,
    only: Iterable[str] | None = None,
    skip: Iterable[str] = (),
    aliases: Mapping[str, Sequence[str]] | None = None,
    choices: Mapping[str, Sequence[Any]] | None = None,
    owner: Callable[[type], str] = lambda cls: cls.__name__,
    default_help: Mapping[str, str] | None = None,
) -> dict[str, Flag]:
    """Add a flag for every field of ``configs`` (each field once, whichever configs have it) to a group of
    ``parser``; returns the flags by field name, for :func:`config_from_args`.

    ``only`` / ``skip`` pick fields, ``aliases`` adds option strings (``{"n_batches": ["--batches"]}``),
    ``choices`` limits a field's values, ``owner`` names a config in the help's defaults, ``default_help``
    replaces a default's text where the command picks it (``{"horizon": "the task table's"}``).
    """
    aliases, choices, skip, default_help = dict(aliases or {}), dict(choices or {}), set(skip), dict(default_help or {})
    wanted = None if only is None else list(only)
    fields: dict[str, list[tuple[type, dataclasses.Field, Any]]] = {}
    docs: dict[str, str] = {}
    for cls in configs:
        hints = typing.get_type_hints(cls)
        docs = {**field_docs(cls), **docs}
        for f in dataclasses.fields(cls):
            if f.name in skip or (wanted is not None and f.name not in wanted):
                continue
            fields.setdefault(f.name, []).append((cls, f, hints[f.name]))
    names = sorted(fields, key=wanted.index) if wanted is not None else list(fields)
    group = parser.add_argument_group(title or f"config ({', '.join(c.__name__ for c in configs)})")
    flags: dict[str, Flag] = {}
    for name in names:
        entries = fields[name]
        option = "--" + name.replace("_", "-")
        defaults = {owner(cls): _default(f) for cls, f, _ in entries}
        help_text = plain(docs.get(name, "")).rstrip(".")
        only_some = len(entries) < len(configs)
        scope = f"; {', '.join(owner(c) for c, _, _ in entries)} only" if only_some else ""
        kwargs = _parser_for(entries[0][2], option)
        default_text = f"default: {default_help[name]}" if name in default_help else _default_text(defaults)
        if name in choices:
            kwargs["choices"] = tuple(choices[name])
            kwargs.pop("metavar", None)
        group.add_argument(
            option,
            *aliases.get(name, ()),
            dest=PREFIX + name,
            default=None,
            help=f"{help_text} ({default_text}{scope})".lstrip(" "),
            **kwargs,
        )
        flags[name] = Flag(name, option, tuple(owner(c) for c, _, _ in entries))
    return flags


def add_signature_flags(
    parser: argparse.ArgumentParser, callables: Mapping[str, Callable[..., Any]], *, title: str
) -> dict[str, Flag]:
    """A flag for every defaulted, annotated keyword of ``callables`` (``{owner: constructor}``; each name
    once, whichever take it), for options passed on as keyword arguments (a head's ``head_kwargs``)."""
    params: dict[str, list[tuple[str, inspect.Parameter, Any]]] = {}
    for owner_name, func in callables.items():
        hints = typing.get_type_hints(func)
        for p in inspect.signature(func).parameters.values():
            if p.default is inspect.Parameter.empty or p.name not in hints:
                continue
            params.setdefault(p.name, []).append((owner_name, p, hints[p.name]))
    group = parser.add_argument_group(title)
    flags: dict[str, Flag] = {}
    for name, entries in params.items():
        option = "--" + name.replace("_", "-")
        defaults = {owner_name: p.default for owner_name, p, _ in entries}
        owners = tuple(owner_name for owner_name, _, _ in entries)
        group.add_argument(
            option,
            dest=PREFIX + name,
            default=None,
            help=f"{', '.join(owners)}: {name.replace('_', ' ')} ({_default_text(defaults)})",
            **_parser_for(entries[0][2], option),
        )
        flags[name] = Flag(name, option, owners)
    return flags


def add_config_file_flag(parser: argparse.ArgumentParser) -> None:
    """``--config FILE``: a JSON object of config fields, or a saved ``policy.json`` (its config is read);
    flags given beside it win."""
    parser.add_argument(
        "--config",
        type=str,
        default=None,
        metavar="FILE",
        help="a JSON file of config fields, or a saved policy.json (retrain it, with flags on top)",
    )


def read_config_json(path: str | Path) -> Any:
    """The ``--config`` file's JSON value; a missing or non-JSON file is refused in one line."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--config {path}: no such file")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"--config {path} is not JSON: {exc}") from None


def read_config_file(path: str | Path, cls: type) -> dict[str, Any]:
    """The fields a ``--config`` file gives for ``cls``: a JSON object of fields, or a saved ``policy.json``
    (its ``cls.config_section`` part). A field ``cls`` lacks is refused, listing its fields."""
    path = Path(path)
    values = read_config_json(path)
    if not isinstance(values, dict):
        raise ValueError(
            f"--config {path} must hold a JSON object of {cls.__name__} fields, got {type(values).__name__}"
        )
    section = getattr(cls, "config_section", None)  # a saved policy.json holds the config under this key
    if section and isinstance(values.get(section), dict):
        values = values[section]
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ValueError(
            f"--config {path}: {', '.join(unknown)} not {cls.__name__} field(s); valid: {', '.join(valid)}"
        )
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}


def given_fields(args: argparse.Namespace, flags: Mapping[str, Flag]) -> dict[str, Any]:
    """The fields whose flags were given on the command line."""
    out = {}
    for name in flags:
        value = getattr(args, PREFIX + name, None)
        if value is not None:
            out[name] = tuple(value) if isinstance(value, list) else value
    return out


def config_from_args(cls: type, args: argparse.Namespace, flags: Mapping[str, Flag], **fixed: Any) -> Any:
    """``cls`` from its defaults, then ``args.config`` (when the parser has one), then the flags given,
    then ``fixed``. A flag given for a field ``cls`` lacks is refused, naming the configs that have it."""
    valid = {f.name for f in dataclasses.fields(cls)}
    values: dict[str, Any] = {}
    if getattr(args, "config", None):
        values.update(read_config_file(args.config, cls))
    for name, value in given_fields(args, flags).items():
        if name not in valid:
            raise ValueError(
                f"{flags[name].option} does not apply here ({cls.__name__}); it is for {', '.join(flags[name].owners)}"
            )
        values[name] = value
    values.update(fixed)
    if getattr(cls, "learner", None) is not None:  # a learner's config: built as the benchmark's jobs build it
        from pvr_gym.baselines.learner import build_config

        return build_config(cls, **values)
    return cls(**values)
