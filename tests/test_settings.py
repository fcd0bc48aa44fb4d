"""The one settings validator: every rule a field can carry, and the messages it gives."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from lavlink.bridge.config import BridgeConfig, parse_bridge_config
from lavlink.foundations.settings import ConfigError, build, setting


@dataclass(frozen=True)
class Inner:
    rate_hz: float = setting(1.0, gt=0, le=100.0)
    ids: tuple[int, ...] = setting((), ge=1, le=255)
    name: str = setting("a", choices=lambda: ("a", "b"))
    even: int = setting(2, check=lambda v: None if v % 2 == 0 else "an even integer")


@dataclass(frozen=True)
class Outer:
    count: int = setting(ge=0)                 # required
    inner: Inner = field(default_factory=Inner)
    maybe: Inner | None = None
    on: bool = False


@pytest.mark.parametrize("table, message", [
    ({}, "s.toml: count: expected a value (the field is missing)"),
    ({"count": -1}, "s.toml: count: expected an integer >= 0, got -1"),
    ({"count": 1.5}, "s.toml: count: expected an integer, got 1.5"),
    ({"count": True}, "s.toml: count: expected an integer, got True"),
    ({"count": 1, "on": 1}, "s.toml: on: expected true or false, got 1"),
    ({"count": 1, "cuont": 1}, "s.toml: cuont: expected one of the keys count, inner, maybe, on (did you mean 'count'?)"),
    ({"count": 1, "inner": {"rate_hz": 0}}, "s.toml: inner.rate_hz: expected a number in (0, 100], got 0"),
    ({"count": 1, "inner": {"rate_hz": float("nan")}}, "s.toml: inner.rate_hz: expected a finite number, got nan"),
    ({"count": 1, "inner": {"ids": [1, 256]}}, "s.toml: inner.ids: expected a list of integers 1..255, got [1, 256]"),
    ({"count": 1, "inner": {"name": "c"}}, "s.toml: inner.name: expected one of a, b, got 'c'"),
    ({"count": 1, "inner": {"even": 3}}, "s.toml: inner.even: expected an even integer, got 3"),
    ({"count": 1, "maybe": 3}, "s.toml: maybe: expected a table, got 'int'"),
    ({"count": 1, "maybe": {"rat_hz": 2}}, "s.toml: maybe.rat_hz: expected one of the keys rate_hz, ids, name, even (did you mean 'rate_hz'?)"),
])
def test_each_rule_refuses_with_the_file_the_field_the_rule_and_the_value(table: dict, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        build(Outer, table, "s.toml")
    assert str(exc.value) == message


def test_what_a_table_leaves_out_keeps_its_default_and_values_are_converted() -> None:
    got = build(Outer, {"count": 3, "maybe": {"ids": [7, 8], "rate_hz": 5}}, "s.toml")
    assert got == Outer(count=3, maybe=Inner(rate_hz=5.0, ids=(7, 8)))
    assert isinstance(got.maybe.rate_hz, float) and got.inner == Inner()


def test_the_bridge_config_is_the_schema_and_its_defaults() -> None:
    assert parse_bridge_config({}) == BridgeConfig()
    with pytest.raises(ConfigError, match=r"^b.toml: plannr: expected one of the tables ids, planner, .* \(did you mean 'planner'\?\)$"):
        parse_bridge_config({"plannr": {}}, "b.toml")
    with pytest.raises(ConfigError, match=r"planner.watchdog_s: expected a number > planner.timeout_s"):
        parse_bridge_config({"planner": {"watchdog_s": 1.0, "timeout_s": 2.0}}, "b.toml")
