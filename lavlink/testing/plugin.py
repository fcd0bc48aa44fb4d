"""pytest plugin for SITL mission-upload tests (registered as the ``lavlink`` pytest11 entry point).

Fixtures:

``sitl_vehicle``
    starts the SITL fixed-wing vehicle (:class:`lavlink_sim.vehicle.SitlVehicle`) in-process on a
    free UDP port of 127.0.0.1, yields its handle (``.url`` to connect to, ``.mission()``,
    ``.position()``, ``.reached()``, ``.current_seq()``, ``.wait_for(...)``) and stops it afterwards.
    Parametrise it with ``@pytest.mark.sitl(speedup=20, autopilot="px4", ...)``.

This module is imported in every pytest run of every project where lavlink is installed, so it
does nothing until a test asks for the fixture: it imports nothing heavy, sets no environment
variable and leaves pymavlink's global dialect alone (lavlink's links never touch it). The SITL is
imported as ``lavlink_sim`` (the repository's ``sim/`` folder, installed under an unambiguous
name), so a project with its own ``sim`` package can use the fixture.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from types import ModuleType
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from lavlink_sim.vehicle import SitlVehicle


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "sitl(**options): options for the sitl_vehicle fixture (see lavlink_sim.vehicle.VehicleOptions)")


def from_peer(msg: Any, system: int, component: int) -> Any:
    """``msg`` as if received from (system, component): for testing the sans-IO machines."""
    msg._header.srcSystem = system
    msg._header.srcComponent = component
    return msg


def sitl_module() -> ModuleType:
    """``lavlink_sim.vehicle``: the SITL as installed, under a name no user project has (its siblings
    are imported relatively, so a project's own top-level ``sim`` is never touched)."""
    return importlib.import_module("lavlink_sim.vehicle")


@pytest.fixture
def sitl_vehicle(request: pytest.FixtureRequest) -> Iterator[SitlVehicle]:
    """A running SITL vehicle; connect to ``sitl_vehicle.url``."""
    vehicle_module = sitl_module()
    marker = request.node.get_closest_marker("sitl")
    kwargs = dict(marker.kwargs) if marker else {}
    kwargs.setdefault("speedup", 10.0)
    vehicle = vehicle_module.SitlVehicle(vehicle_module.VehicleOptions(**kwargs))
    vehicle.start()
    try:
        yield vehicle
    finally:
        vehicle.stop()
