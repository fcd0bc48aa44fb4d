"""A fleet bridge's tlog replays to the same plans, vehicle by vehicle.

Three vehicles of the SITL's ardupilot profile on separate links fly the crossing (each bound for the
point opposite its home, every straight route through the centre) through one bridge writing a tlog;
a threat is added once every vehicle flies a plan, so that the last round plans all three, each
giving way to the ones before it. The replay must plan every vehicle's jobs with the inputs the live
round had and find the live missions, costs and separation certificates, each vehicle its own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig, load_bridge_config
from lavlink.bridge.core import PlanState
from lavlink.cli import main
from lavlink.foundations.polling import wait_until
from lavlink.replay.replans import Replan
from lavlink.replay.replay import replay_log
from lavlink.replay.report import write_report
from tests.fleet_helpers import crossing, fleet_config, fleet_context

pytestmark = pytest.mark.e2e

SYSTEMS = (1, 2, 3)
# a job marked while the live planner was busy has a queued time the log holds only to a few tens
# of ms (the replay flags it: Replan.queued_busy): its plan is the live one or, the optimiser being
# sensitive to its traffic's times, a neighbour of it; it is replayed for its own vehicle all the same


def determined(replans: list[Replan]) -> list[Replan]:
    """The replans whose every input the log holds: not marked while the live planner was busy,
    and after no replan that differed from live of the same vehicle or of one it gives way to (a
    plan that differed is another vehicle's traffic, and its own vehicle's next warm start)."""
    diverged: set[int] = set()
    out = []
    for r in sorted(replans, key=lambda r: r.live.cycle if r.live is not None else 0):
        v = r.vehicle or 0
        if r.queued_busy or any(s in diverged for s in SYSTEMS if s <= v):
            if r.live_match != "identical":
                diverged.add(v)
            continue
        out.append(r)
    return out


def _lat_lon(mission: np.ndarray) -> np.ndarray:
    return mission[:, 2:4]


def _closer_to_own(r: Replan, other: Replan) -> bool:
    """``r``'s replayed mission is nearer its own live upload than ``other``'s live upload."""
    assert r.mission is not None and r.live is not None and r.live.mission is not None
    assert other.live is not None and other.live.mission is not None

    def gap(a: np.ndarray, b: np.ndarray) -> float:
        n = min(len(a), len(b))
        return float(np.abs(_lat_lon(a)[:n] - _lat_lon(b)[:n]).mean()) + 1e7 * abs(len(a) - len(b))

    return gap(r.mission, r.live.mission) < gap(r.mission, other.live.mission)


def record_fleet_flight(path: Path, config: BridgeConfig) -> list[tuple[int, int, float]]:
    """The crossing through SITL + bridge + feed, the bridge writing ``path``; returns the live
    (vehicle, cycle, cost) of every cycle that put a plan on its vehicle."""
    homes, _ = crossing()
    with fleet_context(config, homes, path) as fleet, fleet.feed.link.subscribe() as status:
        fleet.threat(1, 350.0, -700.0, 250.0)
        assert wait_until(lambda: all((rt := fleet.bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in SYSTEMS), 15.0), "not every vehicle took a plan"
        first = fleet.bridge.snapshot().cycles
        fleet.threat(2, -600.0, 300.0, 200.0)          # a round of the vehicles whose routes it changes
        assert wait_until(lambda: fleet.bridge.snapshot().cycles > first, 10.0), "no round after the threat"
        assert fleet.bridge.sync(10.0, cycles=True), "the round did not end"
        last = max(o.job.cycle for o in fleet.bridge.snapshot().outcomes)
        # the last cycle's status has reached the ground station, so it is in the log too
        assert status.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.replan_count >= last
                           and m.state != PlanState.PLANNING, 3.0)
        outcomes = fleet.bridge.snapshot().outcomes
    return [(o.job.system, o.job.cycle, o.result.cost) for o in outcomes
            if o.on_vehicle and o.uploaded and o.result is not None]


@pytest.fixture(scope="module")
def fleet_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, BridgeConfig, list[tuple[int, int, float]]]:
    _, targets = crossing()
    config = fleet_config(targets, separation_m=300.0)
    path = tmp_path_factory.mktemp("fleet-flight") / "fleet.tlog"
    return path, config, record_fleet_flight(path, config)


def _replay(path: Path, config: BridgeConfig) -> tuple[Any, list[Replan]]:
    """The replay, and every replan as it was made (its replayed mission, and its live cycle that
    receives the uploaded mission later: a settled replan keeps neither)."""
    made: list[Replan] = []
    return replay_log(path, config, on_replan=made.append), made


def test_every_vehicle_replays_to_its_own_live_plans(fleet_flight, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, config, live = fleet_flight
    run, made = _replay(path, config)
    assert run.aligned and run.vehicles == SYSTEMS
    assert {v for v, _, _ in live} == set(SYSTEMS)
    by_cycle = {(r.vehicle, r.live.cycle): r for r in run.replans if r.live is not None}
    # every live plan of every vehicle was replayed, under that vehicle and that cycle
    for v, c, _ in live:
        # a live cycle is replayed, unless an earlier plan it depends on differed (its trigger with it)
        assert (v, c) in by_cycle or any(r.live_match != "identical" and (r.vehicle or 0) <= v and r.live.cycle < c
                                         for r in by_cycle.values()), (v, c)
    exact = {(r.vehicle, r.live.cycle) for r in determined(list(run.replans)) if r.live is not None}
    assert any((v, c) in exact for v, c, _ in live)     # the log determines some of the plans, at least
    for v, c, cost in live:
        if (v, c) not in exact:
            continue
        r = by_cycle[(v, c)]
        assert r.result is not None
        assert r.live_match == "identical", (v, c, r.live_match)
        assert r.cost_matches() and abs(r.result.cost - cost) <= 1e-6 * cost, (v, c, r.result.cost, cost)
        assert r.cost_matches() and r.separation_matches(), (v, c, r.separation, r.live.separation)
    # the same missions, item for item, each against its own vehicle's upload
    for r in made:
        if r.live is None or (r.vehicle, r.live.cycle) not in exact:
            continue
        assert r.mission is not None and r.live.mission is not None
        assert np.array_equal(r.mission, r.live.mission), (r.vehicle, r.live.cycle)
    assert run.stats.damage()["corrupt_frames"] == 0


def test_the_vehicles_are_not_mixed_up(fleet_flight) -> None:  # type: ignore[no-untyped-def]
    """Vehicle 2's and 3's replayed missions differ, and each equals its own live upload, not the
    other's: a replay that booked one vehicle's marks or uploads under another fails here."""
    path, config, _ = fleet_flight
    _, made = _replay(path, config)
    last: dict[int, Replan] = {}
    for r in made:
        if r.live is not None and r.live.mission is not None and r.mission is not None:
            last[r.vehicle] = r          # each vehicle's last replan whose live plan went up
    two, three = last[2], last[3]
    assert two.mission is not None and three.mission is not None
    assert two.live is not None and three.live is not None
    assert two.live.cycle != three.live.cycle
    assert not (two.mission.shape == three.mission.shape and np.array_equal(two.mission, three.mission))
    assert _closer_to_own(two, three) and _closer_to_own(three, two)
    # vehicle 2's plan was certified against the others' plans as live, not against its own
    assert two.separation is not None and two.separation[1] != 2
    assert two.separation[1] == two.live.separation[1]


def test_the_report_groups_replans_by_vehicle(fleet_flight, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, config, live = fleet_flight
    run, _ = _replay(path, config)
    exact = {(r.vehicle, r.live.cycle) for r in determined(list(run.replans)) if r.live is not None}
    paths = write_report(tmp_path / "out", path, [run])
    vehicles = json.loads(paths["vehicles"].read_text())["methods"][0]["vehicles"]
    assert [row["vehicle"] for row in vehicles] == list(SYSTEMS)
    rows = [json.loads(x) for x in paths["replans"].read_text().splitlines()]
    assert {r["vehicle"] for r in rows} == set(SYSTEMS)
    for row in vehicles:
        n = sum(1 for v, _, _ in live if v == row["vehicle"])
        mine = sum(1 for v, c, _ in live if v == row["vehicle"] and (v, c) in exact)
        assert row["replans"] >= n and row["same_mission"] >= mine and row["cost_within_tolerance"] >= mine
        assert row["separation_matches"] >= mine
    uploaded = {(v, c) for v, c, _ in live}
    for r in rows:
        if (r["vehicle"], r["live_cycle"]) in exact & uploaded:
            assert r["live_match"] == "identical" and r["cost_matches"] and r["separation_matches"], r
            assert r["separation"]["to"] == r["live_separation"]["to"]
    summary = paths["summary"].read_text()
    assert "## Vehicles" in summary and "Separation certificates, replayed and live" in summary
    for s in SYSTEMS:
        assert f"| {s} |" in summary
    assert paths["figure"].stat().st_size > 10_000


def _toml(config: BridgeConfig) -> str:
    """The crossing's settings as a bridge config file, as an operator would keep them."""
    lines = ["[security]", "sign_listen = false", "sign_vehicle = false", "",
             "[fleet]", f"separation_m = {config.fleet.separation_m}", "",
             "[planner]", f"n = {config.planner.n}", f"evaluations = {config.planner.evaluations}", "",
             "[replan]", f"debounce_s = {config.replan.debounce_s}", ""]
    for v in config.vehicle:
        assert v.target is not None
        lines += ["[[vehicle]]", f"system = {v.system}", f"link = {v.link}",
                  f"target = [{v.target[0]!r}, {v.target[1]!r}]", ""]
    return "\n".join(lines)


def test_lavlink_replay_reports_each_vehicle_of_a_fleet_log(fleet_flight, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    path, config, live = fleet_flight
    settings = tmp_path / "fleet.toml"
    settings.write_text(_toml(config))
    loaded = load_bridge_config(settings)
    assert loaded.vehicle == config.vehicle and loaded.planner == config.planner
    out = tmp_path / "replay"
    assert main(["replay", str(path), "--config", str(settings), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for s in SYSTEMS:
        n = sum(1 for v, _, _ in live if v == s)
        line = next(x for x in printed.splitlines() if f"vehicle {s}: " in x)
        assert int(line.split(f"vehicle {s}: ")[1].split()[0]) >= n, line
    assert (out / "vehicles.json").is_file() and (out / "replay.png").is_file()
