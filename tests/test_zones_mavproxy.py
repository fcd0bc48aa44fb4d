"""``lav zone ...`` in headless MAVProxy 1.8 against a signed bridge, and the zones drawn with
MAVProxy's map objects (no display)."""

from __future__ import annotations

from typing import Any

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.mavlink.link import MavLink
from lavlink.operator.zone_cli import ZoneMapLayer
from lavlink.operator.zone_protocol import ZoneInfo
from tests.bridge_helpers import geo

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

mavproxy = pytest.importorskip("MAVProxy", reason="MAVProxy is installed by `make .venv/.installed`")

from tests.test_mavproxy_module import PASSPHRASE, Console, FakeMap, layout  # noqa: E402, F401 (the fixture)


def test_lav_zone_add_in_mavproxy_is_planned_round_and_listed(layout: tuple[Bridge, Console, MavLink]) -> None:
    bridge, console, _ = layout
    console.send("set allow_unsigned 1")
    console.send("set mavfwd_signing 0")
    console.send(f"signing key {PASSPHRASE}")
    assert console.wait_for("Setup signing key", 10.0), "\n".join(console.lines)
    console.send("lav connect")
    assert console.wait_for("lav: bridge link", 10.0)
    vertices = " ".join(f"{lat:.7f},{lon:.7f}" for lat, lon in (geo(e, n) for e, n in
                                                               [(8000, -1500), (11_000, -1500), (11_000, 1500),
                                                                (8000, 1500)]))
    mark = len(console.lines)
    console.send(f"lav zone add 3 {vertices}")
    assert console.wait_for("no-fly zone lav:255:3 (4 vertices) added", 15.0, mark), "\n".join(console.lines[mark:])
    assert console.wait_for("the vehicle ACCEPTED the new plan", 15.0, mark), "\n".join(console.lines[mark:])
    assert bridge.world.zone("lav:255:3") is not None
    console.send("lav zone list")
    assert console.wait_for("lav:255:3", 10.0, mark)


def test_zones_are_drawn_with_mavproxys_map_objects() -> None:
    from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipPolygon

    fake = FakeMap()
    layer = ZoneMapLayer()
    square = ((47.40, 8.60), (47.40, 8.62), (47.41, 8.62), (47.41, 8.60))
    zones = [ZoneInfo(3, "lav", 255, False, square, None, 0.0), ZoneInfo(0, "fence", 0, True, (), (47.4, 8.6), 5000.0)]
    layer.draw([fake], zones)
    drawn: Any = fake.objects["lav-zone:lav:255:3"]
    assert isinstance(drawn, SlipPolygon) and drawn.points[0] == drawn.points[-1] == square[0]
    area: Any = fake.objects["lav-zone:fence:0:0"]
    assert len(area.points) == 49 and area.colour != drawn.colour
    layer.draw([fake], zones[1:])
    assert fake.removed == ["lav-zone:lav:255:3"] and "lav-zone:fence:0:0" in fake.objects
