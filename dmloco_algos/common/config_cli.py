"""Config dataclasses as ``dmloco`` command-line arguments, one way for every stage.

A field ``learning_rate: float = 3e-4`` becomes ``--learning-rate`` (``type=float``, default
``3e-4``), with the help text of the class docstring's ``:param learning_rate:`` line::

    add_config_arguments(parser, PretrainConfig, only=("dataset", "steps", "learning_rate"))
    ...
    config = config_from_args(PretrainConfig, args)

Supported field types: ``int``, ``float``, ``str``, ``bool`` (``--flag`` / ``--no-flag``) and
tuples or lists of those (``nargs="+"``). Other fields (dicts, nested configs) must be skipped and
given their own argument by the stage.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

Config = TypeVar("Config")

_SCALARS: tuple[type, ...] = (int, float, str, bool)
_PARAM = re.compile(r"^\s*:param (\w+):\s*(.*)$")


def flag_name(field_name: str) -> str:
    """``learning_rate`` -> ``--learning-rate``."""
    return "--" + field_name.replace("_", "-")


def param_docs(config_class: type) -> dict[str, str]:
    """Field name -> its ``:param name:`` text in the class docstring (continuation lines joined); a
    field a subclass does not document takes its base class's text."""
    docs: dict[str, str] = {}
    for base in reversed(config_class.__mro__):
        docs.update(_own_param_docs(base))
    return docs


def _own_param_docs(config_class: type) -> dict[str, str]:
    docs: dict[str, str] = {}
    current: str | None = None
    for line in (vars(config_class).get("__doc__") or "").splitlines():
        match = _PARAM.match(line)
        if match:
            current = match.group(1)
            docs[current] = match.group(2).strip()
        elif current is not None and line.strip() and not line.strip().startswith(":"):
            docs[current] += " " + line.strip()
        else:
            current = None
    return docs


def _default(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return None


def _argument_kwargs(config_class: type, name: str, annotation: Any, default: Any) -> dict[str, Any]:
    """``type`` / ``nargs`` / ``action`` for a field of type ``annotation``."""
    origin, items = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is bool:
        return {"action": argparse.BooleanOptionalAction}
    if annotation in _SCALARS:
        return {"type": annotation}
    if origin in (tuple, list) and items and all(item in _SCALARS or item is Ellipsis for item in items):
        item_type = items[0]
        fixed = origin is tuple and Ellipsis not in items
        return {"type": item_type, "nargs": len(items) if fixed else "+"}
    if origin in (typing.Union, types.UnionType):
        present = [item for item in items if item is not type(None)]
        if len(present) == 1 and present[0] in _SCALARS and present[0] is not bool:
            return {"type": present[0]}
    raise TypeError(
        f"{config_class.__name__}.{name}: {annotation!r} has no command-line form; "
        f"skip it (skip=({name!r},)) and add its argument by hand"
    )


def add_config_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    config_class: type,
    *,
    only: Iterable[str] | None = None,
    skip: Iterable[str] = (),
    help: Mapping[str, str] | None = None,
    metavar: Mapping[str, str] | None = None,
    flags: Mapping[str, str] | None = None,
) -> list[str]:
    """Add a ``--field-name`` argument per field of the dataclass ``config_class``; returns the field names added.

    :param parser: a parser or an argument group.
    :param config_class: a dataclass; types come from its annotations, defaults from its defaults
        (``default_factory`` included), help from its docstring's ``:param name:`` lines.
    :param only: add these fields only (in this order); None: every field not in ``skip``.
    :param skip: fields to leave out (the stage adds them itself, e.g. with ``choices``).
    :param help: field name -> help text replacing the docstring's.
    :param metavar: field name -> metavar.
    :param flags: field name -> flag replacing ``--field-name`` (a flag kept after a field was
        renamed, e.g. ``{"history_length": "--state-horizon"}``); the namespace still holds the field name.
    """
    by_name = {field.name: field for field in dataclasses.fields(config_class)}
    names = list(only) if only is not None else list(by_name)
    unknown = [name for name in [*names, *skip, *(help or {}), *(metavar or {}), *(flags or {})] if name not in by_name]
    if unknown:
        raise ValueError(f"{config_class.__name__} has no field(s) {unknown}; fields: {sorted(by_name)}")
    hints = typing.get_type_hints(config_class)
    docs = {**param_docs(config_class), **(help or {})}
    skipped = set(skip)
    added = []
    for name in names:
        if name in skipped:
            continue
        default = _default(by_name[name])
        kwargs = _argument_kwargs(config_class, name, hints[name], default)
        if (metavar or {}).get(name):
            kwargs["metavar"] = metavar[name]
        text = docs.get(name)
        flag = (flags or {}).get(name, flag_name(name))
        if flag != flag_name(name) and "action" not in kwargs:
            kwargs.setdefault("metavar", flag[2:].upper().replace("-", "_"))
        text = text and text.replace("``", "").replace("%", "%%")
        parser.add_argument(flag, dest=name, default=default, help=text, **kwargs)
        added.append(name)
    return added


def config_from_args(config_class: type[Config], args: argparse.Namespace, **overrides: Any) -> Config:
    """Build ``config_class`` from the fields ``args`` has (as :func:`add_config_arguments` named
    them), then ``overrides``; fields the namespace lacks keep their defaults.

    Sequence values are converted to the field's container type (a tuple field gets a tuple).
    """
    hints = typing.get_type_hints(config_class)
    values: dict[str, Any] = {}
    for field in dataclasses.fields(config_class):
        if field.name in overrides or not hasattr(args, field.name):
            continue
        value = getattr(args, field.name)
        if isinstance(value, list) and typing.get_origin(hints[field.name]) is tuple:
            value = tuple(value)
        values[field.name] = value
    return config_class(**values, **overrides)


def config_flags(
    config: Any, *, only: Iterable[str] | None = None, skip: Iterable[str] = (), flags: Mapping[str, str] | None = None
) -> list[str]:
    """The flags that rebuild ``config`` with :func:`add_config_arguments`: one per field whose value
    differs from its default (e.g. ``["--timesteps 8000000"]``), for recording how an artifact was made."""
    by_name = {field.name: field for field in dataclasses.fields(config)}
    skipped = set(skip)
    line = []
    for name in list(only) if only is not None else list(by_name):
        value = getattr(config, name)
        if name in skipped or value == _default(by_name[name]):
            continue
        flag = (flags or {}).get(name, flag_name(name))
        if isinstance(value, bool):
            line.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, (tuple, list)):
            line.append(" ".join([flag, *map(str, value)]))
        else:
            line.append(f"{flag} {value}")
    return line
