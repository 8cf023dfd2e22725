"""Every config value checked against its declaration: the schema dataclasses and the plugin
classes their ``_target_`` names, annotated as :mod:`slcli.rules` describes.

:func:`check_config` walks the composed config beside its schema; a node with a ``_target_`` is
checked against that class's fields. It raises :class:`~slcli.errors.ConfigError` with one line
naming the first bad key, its value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import types
import typing
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

from hydra.utils import get_object
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import InterpolationResolutionError

from slcli.errors import ConfigError, did_you_mean, show_value
from slcli.rules import Keys, Length, OneOf, Range

#: Hydra's own keys of an instantiable node (not parameters of the target).
HYDRA_KEYS = frozenset({"_target_", "_convert_", "_recursive_", "_partial_", "_args_"})


def check_config(cfg: DictConfig, schema: type) -> None:
    """Check ``cfg`` (composed) against the dataclass ``schema``; a value whose interpolation
    cannot be resolved (``${div:400,0}``) is named by its key."""
    container = resolved(cfg)
    _check_fields(container, schema, "")


def resolved(cfg: DictConfig) -> dict[Any, Any]:
    """``cfg`` as plain containers, every interpolation resolved; raises ConfigError naming the
    key whose interpolation fails and why (a resolver's own error, a missing key)."""
    try:
        container = OmegaConf.to_container(cfg, resolve=True)
    except InterpolationResolutionError as error:
        cause = error.__cause__ or error
        reason = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
        key = error.full_key or "?"
        value = _raw_value(OmegaConf.to_container(cfg, resolve=False), key)
        raise ConfigError(f"{key}={show_value(value)}: cannot be resolved: {reason}") from None
    assert isinstance(container, dict)  # a DictConfig resolves to a dict
    return container


def _raw_value(container: Any, key: str) -> Any:
    """The unresolved value at dotted ``key`` of ``container`` (the interpolation as written)."""
    for part in key.split("."):
        if isinstance(container, dict):
            container = container.get(part)
        elif isinstance(container, list) and part.isdigit() and int(part) < len(container):
            container = container[int(part)]
        else:
            return None
    return container


@cache
def _declared(target: Any) -> tuple[dict[str, Any], bool]:
    """(parameter name -> annotation, whether unknown keys are accepted) of a class or callable."""
    if dataclasses.is_dataclass(target):
        try:
            hints = typing.get_type_hints(target, include_extras=True)
        except NameError:  # an annotation only importable for type checkers: names only
            hints = {}
        names = [f.name for f in dataclasses.fields(target) if f.init]
        return {name: hints.get(name, Any) for name in names}, False
    function = target.__init__ if inspect.isclass(target) else target
    try:
        hints = typing.get_type_hints(function, include_extras=True)
        parameters = inspect.signature(target).parameters.values()
    except (TypeError, ValueError, NameError):
        return {}, True
    open_ended = any(p.kind is p.VAR_KEYWORD for p in parameters)
    named = {p.name: hints.get(p.name, Any) for p in parameters if p.kind is not p.VAR_KEYWORD}
    return named, open_ended


def _target_class(key: str, path: Any) -> Any:
    try:
        return get_object(str(path))
    except Exception as error:
        raise ConfigError(
            f"{key}._target_={path}: not importable ({str(error).splitlines()[0]})"
        ) from None


def _check_fields(node: Mapping[Any, Any], cls: Any, prefix: str) -> None:
    fields, open_ended = _declared(cls)
    for name, value in node.items():
        key = f"{prefix}{name}"
        if name in HYDRA_KEYS:
            continue
        if name not in fields:
            if open_ended:
                continue
            owner = getattr(cls, "__name__", str(cls))
            nearest = did_you_mean(str(name), fields, prefix)
            raise ConfigError(f"{key}={show_value(value)}: unknown key of {owner}{nearest}")
        _check_value(value, fields[name], key)


def _is_sequence(value: Any) -> bool:
    return isinstance(value, Sequence | ListConfig) and not isinstance(value, str)


def _fail(key: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ConfigError(f"{key}={show_value(value)}: {allowed}")


def _check_value(value: Any, hint: Any, key: str) -> None:
    rules: tuple[Any, ...] = ()
    if typing.get_origin(hint) is typing.Annotated:
        hint, *extras = typing.get_args(hint)
        rules = tuple(extras)
    if isinstance(value, Mapping) and "_target_" in value:
        _check_fields(value, _target_class(key, value["_target_"]), f"{key}.")
        return
    _check_type(value, hint, key)
    for rule in rules:
        if value is None:
            continue
        if isinstance(rule, Keys) and isinstance(value, Mapping):
            for name in rule.unknown(value):
                _fail(f"{key}.{name}", value[name], rule.describe())
        elif isinstance(rule, Range) and _is_sequence(value):
            for entry in value:
                if entry is not None and (problem := rule.problem(entry)):
                    _fail(key, value, f"entries {problem}")
        elif isinstance(rule, Range | OneOf | Length) and (problem := rule.problem(value)):
            _fail(key, value, problem)


def _check_type(value: Any, hint: Any, key: str) -> None:
    """Raise unless ``value`` has the annotated type (recursing into lists and dataclasses)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is object:
        return
    if origin is typing.Annotated:
        _check_value(value, hint, key)
    elif origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return
        options = [a for a in args if a is not type(None)]
        mapping_options = [a for a in options if dataclasses.is_dataclass(a)]
        if isinstance(value, Mapping) and mapping_options:
            _check_fields(value, mapping_options[0], f"{key}.")
            return
        errors = []
        for option in options:
            try:
                _check_type(value, option, key)
                return
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(errors[0])
    elif origin is typing.Literal:
        if value not in args:
            _fail(key, value, "allowed: " + ", ".join(str(a) for a in args))
    elif dataclasses.is_dataclass(hint):
        if not isinstance(value, Mapping):
            _fail(key, value, f"must be a mapping of {getattr(hint, '__name__', hint)} fields")
        _check_fields(value, hint, f"{key}.")
    elif hint is bool:
        if not isinstance(value, bool):
            _fail(key, value, "must be true or false")
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(key, value, "must be a whole number")
    elif hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not (ok and math.isfinite(value)):
            _fail(key, value, "must be a finite number")
    elif hint is str:
        if not isinstance(value, str):
            _fail(key, value, "must be a string")
    elif origin in (list, tuple, Sequence) or hint in (list, tuple):
        _check_sequence(value, origin or hint, args, key)
    elif origin in (dict, Mapping) or hint in (dict, Mapping):
        if not isinstance(value, Mapping):
            _fail(key, value, "must be a mapping")
        entry_hint = args[1] if len(args) == 2 else Any
        for name, entry in value.items():
            _check_value(entry, entry_hint, f"{key}.{name}")


def _check_sequence(value: Any, origin: Any, args: tuple[Any, ...], key: str) -> None:
    if not _is_sequence(value):
        _fail(key, value, "must be a list")
    if origin is tuple and args and args[-1] is not Ellipsis:
        if len(value) != len(args):
            _fail(key, value, f"needs a list of {len(args)} entries")
        for k, (entry, entry_hint) in enumerate(zip(value, args, strict=True)):
            _check_value(entry, entry_hint, f"{key}.{k}")
        return
    entry_hint = args[0] if args else Any
    for k, entry in enumerate(value):
        _check_value(entry, entry_hint, f"{key}.{k}")
