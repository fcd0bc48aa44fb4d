"""pytest plugin for SITL mission-upload tests (registered as the ``lavlink`` pytest11 entry point).

Fixtures:

``sitl_vehicle``
    starts the SITL fixed-wing vehicle (:class:`sim.vehicle.SitlVehicle`) in-process on a free
    UDP port of 127.0.0.1, yields its handle (``.url`` to connect to, ``.mission()``,
    ``.position()``, ``.reached()``, ``.current_seq()``, ``.wait_for(...)``) and stops it afterwards.
    Parametrise it with ``@pytest.mark.sitl(speedup=20, autopilot="px4", ...)``.

This module is imported in every pytest run: it imports nothing heavy at module level.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from sim.vehicle import SitlVehicle


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "sitl(**options): options for the sitl_vehicle fixture (see sim.vehicle.VehicleOptions)")


def from_peer(msg: Any, system: int, component: int) -> Any:
    """``msg`` as if received from (system, component): for testing the sans-IO machines."""
    msg._header.srcSystem = system
    msg._header.srcComponent = component
    return msg


@pytest.fixture
def sitl_vehicle(request: pytest.FixtureRequest) -> Iterator[SitlVehicle]:
    """A running SITL vehicle; connect to ``sitl_vehicle.url``."""
    from sim.vehicle import SitlVehicle, VehicleOptions

    marker = request.node.get_closest_marker("sitl")
    kwargs = dict(marker.kwargs) if marker else {}
    kwargs.setdefault("speedup", 10.0)
    vehicle = SitlVehicle(VehicleOptions(**kwargs))
    vehicle.start()
    try:
        yield vehicle
    finally:
        vehicle.stop()
