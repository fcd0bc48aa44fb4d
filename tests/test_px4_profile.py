"""The SITL vehicle's ``px4`` profile answers every transfer case as the real PX4 SITL did.

Each case of :mod:`tests.px4_cases` is played, over real UDP on 127.0.0.1, against a fresh SITL
vehicle in the ``px4`` profile (simulated time 2x), and its observation compared with what the real
PX4 answered (:data:`tests.px4_cases.REAL`); where the profile cannot match, with what
:data:`tests.px4_cases.PROFILE_DIFFERS` documents. ``docs/autopilots.md`` has the table.
"""

from __future__ import annotations

import pytest
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_INVALID, MAV_TYPE_ONBOARD_CONTROLLER
from lavlink.mavlink.link import MavLink
from tests.px4_cases import CASES, GCS, PROFILE_DIFFERS, REAL, Peer, set_params

pytestmark = pytest.mark.e2e
SPEEDUP = 2.0


def test_every_case_has_a_real_answer() -> None:
    assert set(CASES) == set(REAL)
    assert set(PROFILE_DIFFERS) <= set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_px4_profile_answers_as_the_real_px4(name: str) -> None:
    case = CASES[name]
    with SitlVehicle(VehicleOptions(autopilot="px4", speedup=SPEEDUP)) as vehicle:
        with MavLink(vehicle.url, source_system=GCS[0], source_component=GCS[1], heartbeat=None) as link:
            # an onboard controller's heartbeat, once: the vehicle answers a udp sender it has heard
            link.send(link.mav.MAVLink_heartbeat_message(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
            assert link.wait_heartbeat(5.0) == (1, 1)
            peer = Peer(link, (1, 1), SPEEDUP, fresh_url=vehicle.url)
            try:
                set_params(peer, case.params)
                peer.drain()
                observed = case.play(peer)
            finally:
                peer.close()
    expected = PROFILE_DIFFERS[name][0] if name in PROFILE_DIFFERS else REAL[name]
    assert observed == expected, f"{case.what}: the real PX4 answered {REAL[name]!r}"
