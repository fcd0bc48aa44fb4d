"""Settings files: one error for bad input, TOML reading, and the declarative schema behind them.

Every file and value a user gives lavlink (a bridge config, a scenario, a threat file, a command
line value) is refused with one :class:`ConfigError` naming the source, the field and what was
expected: ``b.toml: planner.k: expected a number <= 1.0, got 2``.

A settings section is a frozen dataclass whose fields carry their rule: ``n: int = setting(20,
ge=1)``. :func:`build` is the one validator: it reads a TOML table into the dataclass, field by
field, from the field's type (bool, int, float, str, an optional one of these, tuples of int or
str, a nested section, an optional section, an array of sections) and its :class:`Rule`; a key the dataclass does not have is refused with a
"did you mean", so that a misspelt setting is never silently ignored.

Why not pydantic or msgspec: both would carry the same schema, but their errors name neither the
file nor the value that was wrong (msgspec: ``Expected `int` >= 1 - at `$.planner.n```), and
lavlink's domain values are frozen dataclasses used everywhere; a 150-line validator over
``dataclasses.fields`` keeps both without a dependency.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A settings file or value is malformed; the message names the source, the field and the rule."""

    def __init__(self, source: str, field_name: str, expected: str, got: Any = None) -> None:
        self.source = source
        self.field_name = field_name
        self.expected = expected
        self.got = got
        detail = f"{source}: {field_name}: expected {expected}"
        if got is not None:
            detail += f", got {got!r}"
        super().__init__(detail)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a :class:`ConfigError` naming the file."""
    source = str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(source, "<file>", "a readable file", exc.strerror) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(source, "<file>", "UTF-8 text", str(exc)) from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "<toml>", "valid TOML", str(exc)) from exc


def refuse_unknown(source: str, prefix: str, keys: Sequence[str], known: Sequence[str], what: str = "key") -> None:
    """Refuse a key not in ``known``, suggesting the closest known one."""
    for key in keys:
        if key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            name = f"{prefix}.{key}" if prefix else str(key)
            raise ConfigError(source, name, f"one of the {what}s {', '.join(known)}{hint}")


# --- the schema ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rule:
    """What a setting's value must satisfy beyond its type. For tuples, the bounds apply to each
    item. ``choices`` may be a callable, for lists owned elsewhere (the planner's method names)."""

    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    choices: Sequence[str] | Callable[[], Sequence[str]] | None = None
    check: Callable[[Any], str | None] | None = None   # returns what was expected, or None if fine


def setting(default: Any = dataclasses.MISSING, *, gt: float | None = None, ge: float | None = None,
            le: float | None = None, choices: Sequence[str] | Callable[[], Sequence[str]] | None = None,
            check: Callable[[Any], str | None] | None = None) -> Any:
    """A dataclass field with its rule (``dataclasses.field`` with metadata; no default: required)."""
    rule = Rule(gt=gt, ge=ge, le=le, choices=choices, check=check)
    return dataclasses.field(default=default, metadata={"rule": rule})


def _rule(f: dataclasses.Field[Any]) -> Rule:
    return f.metadata.get("rule", Rule())


def _kind(hint: Any) -> tuple[str, Any]:
    """("section" | "optional section" | "sections" | "tuple" | "scalar" | "optional scalar", the
    inner type) of a field's type. "sections" is a TOML array of tables (``[[vehicle]]``)."""
    args = typing.get_args(hint)
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1 and dataclasses.is_dataclass(inner[0]):
            return "optional section", inner[0]
        if len(inner) == 1 and inner[0] in (bool, int, float, str):
            return "optional scalar", inner[0]
        raise TypeError(f"unsupported setting type {hint!r}")
    if dataclasses.is_dataclass(hint):
        return "section", hint
    if typing.get_origin(hint) is tuple:
        return ("sections" if dataclasses.is_dataclass(args[0]) else "tuple"), args[0]
    return "scalar", hint


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _bounds_text(rule: Rule, noun: str, integral: bool) -> str:
    """"an integer 1..255", "a number in [0, 1]", "a number in (0, 1500]", "a number > 0", ..."""
    low = rule.gt if rule.gt is not None else rule.ge
    if low is not None and rule.le is not None:
        if integral and rule.ge is not None:
            return f"{noun} {_num(rule.ge)}..{_num(rule.le)}"
        return f"{noun} in {'(' if rule.gt is not None else '['}{_num(low)}, {_num(rule.le)}]"
    if rule.gt is not None:
        return f"{noun} > {_num(rule.gt)}"
    if rule.ge is not None:
        return f"{noun} >= {_num(rule.ge)}"
    if rule.le is not None:
        return f"{noun} <= {_num(rule.le)}"
    return noun


def _in_bounds(value: float, rule: Rule) -> bool:
    return not ((rule.gt is not None and value <= rule.gt) or (rule.ge is not None and value < rule.ge)
                or (rule.le is not None and value > rule.le))


def _scalar(source: str, name: str, kind: Any, value: Any, rule: Rule) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, name, "true or false", value)
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, name, "an integer", value)
        if not _in_bounds(value, rule):
            raise ConfigError(source, name, _bounds_text(rule, "an integer", True), value)
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, name, "a number", value)
        if not math.isfinite(value):
            raise ConfigError(source, name, "a finite number", value)
        if not _in_bounds(value, rule):
            raise ConfigError(source, name, _bounds_text(rule, "a number", False), value)
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(source, name, "a string", value)
        choices = rule.choices() if callable(rule.choices) else rule.choices
        if choices is not None and value not in choices:
            raise ConfigError(source, name, f"one of {', '.join(choices)}", value)
        return value
    raise TypeError(f"unsupported setting type {kind!r} for {name}")


def _tuple(source: str, name: str, kind: Any, value: Any, rule: Rule) -> tuple[Any, ...]:
    noun = {int: "integers", str: "strings", float: "numbers"}[kind]
    expected = f"a list of {_bounds_text(rule, noun, kind is int)}"
    if not isinstance(value, (list, tuple)):
        raise ConfigError(source, name, expected, value)
    out = []
    for item in value:
        try:
            out.append(_scalar(source, name, kind, item, rule))
        except ConfigError:
            raise ConfigError(source, name, expected, value) from None
    return tuple(out)


def build(cls: type, table: Any, source: str, prefix: str = "", *, keys_are: str = "key") -> Any:
    """The dataclass ``cls`` from a TOML table: every key known (``keys_are`` names them in the
    error: "key", or "table" for a file of sections), every value of its field's type and within
    its rule, nested sections built alike; what the table leaves out keeps its default."""
    if not isinstance(table, Mapping):
        raise ConfigError(source, prefix or "<top>", "a table", type(table).__name__)
    fields = dataclasses.fields(cls)
    hints = typing.get_type_hints(cls)
    refuse_unknown(source, prefix, list(table), [f.name for f in fields], keys_are)
    values: dict[str, Any] = {}
    for f in fields:
        name = f"{prefix}.{f.name}" if prefix else f.name
        kind, inner = _kind(hints[f.name])
        if f.name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(source, name, "a value (the field is missing)")
            continue
        value, rule = table[f.name], _rule(f)
        if kind in ("section", "optional section"):
            values[f.name] = build(inner, value, source, name)
            continue
        if kind == "sections":
            if not isinstance(value, list):
                raise ConfigError(source, name, f"an array of tables ([[{f.name}]])", type(value).__name__)
            values[f.name] = tuple(build(inner, item, source, f"{name}[{i}]") for i, item in enumerate(value))
            if rule.check is not None and (expected := rule.check(values[f.name])) is not None:
                raise ConfigError(source, name, expected)
            continue
        value = _tuple(source, name, inner, value, rule) if kind == "tuple" else _scalar(source, name, inner, value, rule)
        if rule.check is not None and (expected := rule.check(value)) is not None:
            raise ConfigError(source, name, expected, table[f.name])
        values[f.name] = value
    return cls(**values)
