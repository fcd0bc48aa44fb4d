"""The operator's side of a fleet bridge, over real UDP with two SITL vehicles (ardupilot profile):
``lavlink status`` lists every vehicle, ``--json`` has a "vehicles" list, ``lavlink target
--vehicle`` moves one vehicle's target only, and each vehicle's route arrives for the map
(LAV_PLAN_REQUEST), which the MAVProxy module draws as one line per vehicle."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.foundations.polling import wait_until
from lavlink.operator.client import OperatorClient
from lavlink.operator.protocol import PlanExchange
from tests.fleet_helpers import crossing, fleet_config, fleet_context, geo

pytestmark = pytest.mark.e2e


def link(fleet) -> list[str]:  # type: ignore[no-untyped-def]
    host, port = fleet.bridge.listen_link.local_address
    return ["--connect", f"udpout:{host}:{port}", "--unsigned", "--timeout", "20"]


def test_status_lists_every_vehicle_and_target_vehicle_moves_one(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    homes, targets = crossing(2)
    with fleet_context(fleet_config(targets), homes, tmp_path / "op.tlog") as fleet:
        b = fleet.bridge
        # a plan each, and the drift check has re-predicted the pair (the first vehicle's own plan
        # may have been made before the second was heard: its certificate then names nobody)
        assert wait_until(lambda: all((rt := b.vehicle(s)) is not None and rt.last_good is not None
                                      and [p.system for p in b.fleet.vehicles[s].predicted] == [3 - s]
                                      for s in (1, 2)), 15.0), b.snapshot().outcomes
        capsys.readouterr()
        assert main(["status", "--json", *link(fleet)]) == 0
        j = json.loads(capsys.readouterr().out)
        vehicles = j["vehicles"]
        assert [v["system"] for v in vehicles] == [1, 2]
        for v in vehicles:
            # AUTO, or LOITER while a new plan is written (the profile holds an ArduPlane for the write)
            assert v["autopilot"] == "ArduPilot" and v["mode"] in ("AUTO", "LOITER") and v["position"] is not None
            assert v["plan"] is not None and v["plan"]["items"] >= 2 and v["last_cycle"] is not None
            assert v["link"] == v["system"]                              # one link each, in order
            sep = v["separation"]
            assert sep is not None and sep["system"] == 3 - v["system"] and math.isfinite(sep["distance_m"])
            lat, lon = geo(*targets[v["system"] - 1])
            assert v["target"] == {"lat_deg": pytest.approx(lat, abs=1e-6), "lon_deg": pytest.approx(lon, abs=1e-6)}
        assert main(["status", *link(fleet)]) == 0
        text = capsys.readouterr().out
        assert "vehicles  2" in text
        rows = [line.split() for line in text.splitlines() if line.startswith("  ") and line.split()[:1] in (["1"], ["2"])]
        assert [r[0] for r in rows] == ["1", "2"] and all(r[1] == "ArduPilot" and r[2] in ("AUTO", "LOITER")
                                                          for r in rows), text

        # each vehicle's route, for the map: from where it was planned to its own target
        # (a vehicle may give way and plan again meanwhile: the route is a plan in force during the exchange)
        before = {s: b.vehicle(s).last_good.job.cycle for s in (1, 2)}
        with OperatorClient(link(fleet)[1], None) as client:
            ex = PlanExchange(client.mav)
            assert client.run([ex], 10.0)
        routes = ex.routes
        assert sorted(routes) == [1, 2]
        for system, (cycle, points) in routes.items():
            good = b.vehicle(system).last_good
            assert before[system] <= cycle <= good.job.cycle and len(points) >= 2
            lat, lon = geo(*targets[system - 1])
            assert points[-1] == (pytest.approx(lat, abs=1e-6), pytest.approx(lon, abs=1e-6))

        # one vehicle's target: vehicle 2 only
        before_1 = b.fleet.vehicles[1].core.world.target
        new = geo(600.0, 900.0)
        assert main(["target", f"{new[0]:.7f}", f"{new[1]:.7f}", "--vehicle", "2", *link(fleet)]) == 0
        out = capsys.readouterr().out
        assert "for vehicle 2" in out and "accepted" in out, out
        assert wait_until(lambda: (t := b.fleet.vehicles[2].core.world.target) is not None
                          and abs(t.lat_deg - new[0]) < 1e-6, 5.0)
        assert b.fleet.vehicles[1].core.world.target == before_1
        with pytest.raises(SystemExit) as bad:                                       # not a system id
            main(["target", "47.0", "8.0", "--vehicle", "0", *link(fleet)])
        assert bad.value.code == 2 and "system id in 1..255" in capsys.readouterr().err


def test_the_map_draws_one_line_per_vehicle_and_drops_a_vehicle_without_a_plan() -> None:
    pytest.importorskip("MAVProxy", reason="MAVProxy is installed by `make .venv/.installed`")
    from lavlink.operator.mavproxy import MapDrawer
    from tests.test_mavproxy_module import FakeMap

    fake = FakeMap()
    drawer = MapDrawer(lambda: [fake])
    drawer.draw_routes({1: (4, [(47.0, 8.0), (47.1, 8.1)]), 2: (5, [(47.2, 8.0), (47.1, 8.3), (47.0, 8.4)])})
    assert sorted(fake.objects) == ["lav-plan:1", "lav-plan:2"]
    assert fake.objects["lav-plan:2"].points == [(47.2, 8.0), (47.1, 8.3), (47.0, 8.4)]
    assert fake.objects["lav-plan:1"].colour != fake.objects["lav-plan:2"].colour
    drawer.draw_routes({2: (6, [(47.2, 8.0), (47.0, 8.4)])})
    assert fake.removed == ["lav-plan:1"] and fake.objects["lav-plan:2"].points == [(47.2, 8.0), (47.0, 8.4)]
