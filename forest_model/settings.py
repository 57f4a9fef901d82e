# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One declaration per knob: a setting is a dataclass field whose metadata carries its help
text, its range or choices, and whether a front end may leave it to the checkpoint.

Generated from the declaration: the range checks (``check``), the argparse options of every
command (``add_arguments`` / ``values_from``), the ROS parameter specs (forest_ros/params.py)
and the one override every front end applies (``override``), with one marker,
``CHECKPOINT``, for "the checkpoint's value".
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, Field, dataclass, field, fields, replace
import math
import numbers
from typing import Any, TypeVar

from forest_model.errors import ConfigError

__all__ = ['CHECKPOINT', 'Setting', 'add_arguments', 'check', 'declared', 'default_of',
           'kind_of', 'must_be', 'option_of', 'override', 'range_text', 'setting',
           'settings_of', 'values_from']

#: "the checkpoint's value" (or the recipe's): a front end that leaves a setting to the
#: checkpoint hands this to ``override``. argparse options with no value give it.
CHECKPOINT: Any = None

T = TypeVar('T')


@dataclass(frozen=True)
class Setting:
    """What a front end needs to know about one field: help, range or choices."""

    help: str
    #: bounds; None: unbounded on that side; open: the bound itself is refused.
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] | None = None
    metavar: str | None = None
    #: a front end may leave it to the checkpoint (the model's sampling config): its option
    #: defaults to CHECKPOINT, its node parameter to the type's marker.
    from_checkpoint: bool = False
    #: the value may be None, which stands for none_means (a front end that cannot say
    #: None, a ROS parameter, declares none_means instead).
    optional: bool = False
    none_means: Any = None

    def accepts(self, value: Any) -> bool:
        if value is None:
            return self.optional
        if self.choices is not None:
            return value in self.choices
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return self.low is None and self.high is None
        if not math.isfinite(value):
            return False
        lo_ok = self.low is None or (value > self.low if self.low_open else value >= self.low)
        hi_ok = self.high is None or (value < self.high if self.high_open
                                      else value <= self.high)
        return lo_ok and hi_ok


def setting(default: Any = MISSING, help: str = '', *, low: float | None = None,
            high: float | None = None, low_open: bool = False, high_open: bool = False,
            choices: Iterable[Any] | None = None, metavar: str | None = None,
            from_checkpoint: bool = False, none_means: Any = None,
            default_factory: Callable[[], Any] | Any = MISSING) -> Any:
    """A dataclass field declared as a setting (see the module docstring)."""
    meta = {'setting': Setting(help=help, low=low, high=high, low_open=low_open,
                               high_open=high_open,
                               choices=None if choices is None else tuple(choices),
                               metavar=metavar, from_checkpoint=from_checkpoint,
                               optional=none_means is not None, none_means=none_means)}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def declared(f: Field) -> Setting | None:
    return f.metadata.get('setting')


def settings_of(cls_or_obj: Any, names: Iterable[str] | None = None) -> dict[str, Setting]:
    """name -> Setting of the declared fields (in declaration order, or of names)."""
    found = {f.name: declared(f) for f in fields(cls_or_obj) if declared(f) is not None}
    if names is None:
        return found
    names = list(names)
    missing = [n for n in names if n not in found]
    if missing:
        raise ConfigError(f'{getattr(cls_or_obj, "__name__", cls_or_obj)}: no setting named '
                          f'{missing}')
    return {n: found[n] for n in names}


def default_of(cls: Any, name: str) -> Any:
    f = next(f for f in fields(cls) if f.name == name)
    return f.default_factory() if f.default_factory is not MISSING else f.default


def kind_of(cls: Any, name: str) -> type:
    """The value type of a setting (bool, int, float or str), from its default or choices."""
    s = settings_of(cls, [name])[name]
    default = default_of(cls, name)
    sample = default if default is not None else (
        s.none_means if s.none_means is not None else (s.choices[0] if s.choices else 0.0))
    for kind in (bool, int, float, str):
        if isinstance(sample, kind):
            return kind
    raise ConfigError(f'{cls.__name__}.{name}: a setting is a bool, int, float or str')


def _number(v: Any) -> str:
    return f'{v:g}' if isinstance(v, float) else f'{v}'


def range_text(s: Setting) -> str:
    """The accepted values in words: '(0, 1]', '>= 1', 'one of a, b'."""
    if s.choices is not None:
        return 'one of ' + ', '.join(str(c) for c in s.choices)
    if s.low is not None and s.high is not None:
        return (f'{"(" if s.low_open else "["}{_number(s.low)}, {_number(s.high)}'
                f'{")" if s.high_open else "]"}')
    if s.low is not None:
        return f'{">" if s.low_open else ">="} {_number(s.low)}'
    if s.high is not None:
        return f'{"<" if s.high_open else "<="} {_number(s.high)}'
    return ''


def must_be(s: Setting) -> str:
    """'must be in [0, 1]', 'must be >= 1', 'must be one of a, b': the refusal's words."""
    text = range_text(s)
    return f'must be {"in " if text[:1] in "([" else ""}{text or "a number"}'


def check(config: Any, prefix: str = '') -> None:
    """ConfigError naming the first declared field whose value is out of its range."""
    for name, s in settings_of(config).items():
        value = getattr(config, name)
        if not s.accepts(value):
            raise ConfigError(f'{prefix}{name}: {must_be(s)}, got {value!r}')


def override(config: T, values: Mapping[str, Any] | None = None, **more: Any) -> T:
    """config with the given settings changed; a value of CHECKPOINT keeps config's (the
    checkpoint's). The result is checked (its __post_init__)."""
    changes = {k: v for k, v in {**(values or {}), **more}.items() if v is not CHECKPOINT}
    known = {f.name for f in fields(config)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ConfigError(f'{type(config).__name__}: unknown settings {unknown}')
    return replace(config, **changes)


def _flag(name: str) -> str:
    return '--' + name.replace('_', '-')


def _dest(flag: str) -> str:
    """The attribute of an option on the parsed arguments: --sweep-cost -> sweep_cost."""
    return flag.lstrip('-').replace('-', '_')


def add_arguments(parser: argparse.ArgumentParser, cls: Any,
                  names: Iterable[str] | None = None, *, from_checkpoint: bool | None = None,
                  defaults: Mapping[str, Any] | None = None, note: str = '',
                  flags: Mapping[str, str] | None = None,
                  switches: Mapping[str, tuple[str | None, str | None]] | None = None,
                  left_to: str = "the checkpoint's") -> None:
    """One option per setting of cls (all, or names): --name-with-dashes, typed, its help
    text with the range and the default. An option of a setting left to the checkpoint
    (from_checkpoint, else the declaration's) defaults to CHECKPOINT.

    :param defaults: defaults other than the declaration's (e.g. a command's own).
    :param note: appended to every help text (e.g. 'world:').
    :param flags: option names other than --name-with-dashes (the parsed attribute follows
        the option's name; values_from takes the same flags).
    :param switches: on/off settings given as switches instead of ``--name on|off``: name
        -> (the option that turns it on, the option that turns it off), None for no such
        option; the two exclude each other (values_from reads them as --name's).
    :param left_to: what a CHECKPOINT default means, in the help text.
    """
    for name, s in settings_of(cls, names).items():
        kind = kind_of(cls, name)
        leave = s.from_checkpoint if from_checkpoint is None else from_checkpoint
        default = CHECKPOINT if leave else (defaults or {}).get(name, default_of(cls, name))
        said = left_to if leave else (_number(s.none_means) if default is None else
                                      (('on' if default else 'off')
                                       if kind is bool else _number(default)))
        rng = range_text(s) if s.choices is None or kind is bool else ''
        tail = f' ({rng + "; " if rng else ""}default {said})'
        text = ' '.join(x for x in (note, s.help) if x) + tail
        flag = (flags or {}).get(name, _flag(name))
        dest = _dest(flag)
        if name in (switches or {}):
            _add_switches(parser, cls, name, switches[name], default,
                          (text, ' '.join(x for x in (note, 'off:', s.help) if x) + tail))
            continue
        if kind is bool:
            action = parser.add_argument(flag, dest=dest, choices=('on', 'off'), default=(
                default if default is CHECKPOINT else ('on' if default else 'off')),
                help=text)
        else:
            action = parser.add_argument(
                flag, dest=dest, type=kind, default=default, choices=s.choices, help=text,
                metavar=s.metavar or (None if s.choices else name.upper()))
        action.setting = (cls, name)  # the declaration behind the option


def _add_switches(parser: argparse.ArgumentParser, cls: Any, name: str,
                  pair: tuple[str | None, str | None], default: Any,
                  texts: tuple[str, str]) -> None:
    """The switches of an on/off setting (add_arguments' switches): they store True / False
    at --name's attribute; texts: the help of the on and of the off switch."""
    if kind_of(cls, name) is not bool or pair == (None, None):
        raise ConfigError(f'{cls.__name__}.{name}: switches are for an on/off setting')
    group = parser.add_mutually_exclusive_group()
    for flag, value, text in zip(pair, (True, False), texts):
        if flag is not None:
            action = group.add_argument(flag, dest=_dest(_flag(name)), action='store_const',
                                        const=value, default=default, help=text)
            action.setting = (cls, name)


def option_of(name: str, value: Any = None, *, flags: Mapping[str, str] | None = None,
              switches: Mapping[str, tuple[str | None, str | None]] | None = None) -> str:
    """The option (add_arguments' name for it) that sets the setting name (to value, for a
    switch): for messages that name what a command line asked for."""
    pair = (switches or {}).get(name)
    if pair is not None:
        return pair[0 if value else 1] or pair[1 if value else 0]
    return (flags or {}).get(name, _flag(name))


def values_from(args: argparse.Namespace, cls: Any, names: Iterable[str] | None = None, *,
                flags: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The settings' values on the command line (add_arguments' options); CHECKPOINT for
    those left to the checkpoint; 'on' / 'off' as True / False. ConfigError naming the
    option when a value is out of its setting's range."""
    out = {}
    for name, s in settings_of(cls, names).items():
        flag = (flags or {}).get(name, _flag(name))
        value = getattr(args, _dest(flag), CHECKPOINT)
        if kind_of(cls, name) is bool and isinstance(value, str):
            value = value == 'on'
        if value is not CHECKPOINT and not s.accepts(value):
            raise ConfigError(f'{flag}: {must_be(s)}, got {value!r}')
        out[name] = value
    return out
