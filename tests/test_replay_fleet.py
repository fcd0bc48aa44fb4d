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


def identical(replans: Any) -> set[tuple[int, int]]:
    """(vehicle, live cycle) of the replans that equal their live plan, mission and cost. Not every
    replan can: a vehicle that gives way depends on which rounds the live planner took together,
    which the log shows only as a bound (Replan.queued_busy), and a plan that differed is the next
    vehicle's traffic and its own next warm start."""
    return {(r.vehicle, r.live.cycle) for r in replans if r.live is not None and r.live_match == "identical"}


def _lat_lon(mission: np.ndarray) -> np.ndarray:
    return mission[:, 2:4]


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
    exact = identical(run.replans)
    assert exact, "no replan equals its live plan"       # the log determines some of the plans, at least
    for v, c, cost in live:
        r = by_cycle.get((v, c))
        if r is None or r.result is None:
            continue
        if (v, c) in exact:
            assert abs(r.result.cost - cost) <= 1e-6 * cost, (v, c, r.result.cost, cost)
            # a certificate where live had one (none before any other vehicle planned), naming another
            # vehicle (its distance depends on the others' plans)
            live_none = r.live.separation is None or r.live.separation[1] == 0      # (NaN, 0, ...) on the wire
            assert (r.separation is None) == live_none, (v, c, r.separation, r.live.separation)
            assert r.separation is None or r.separation[1] != v
        else:          # planned from inputs the log holds only to a bound: a neighbour of the live plan
            assert abs(r.result.cost - cost) <= 0.25 * cost, (v, c, r.result.cost, cost)
    # the same missions, item for item, each against its own vehicle's upload; every mission ends at
    # its own vehicle's target
    targets = {v.system: np.array(v.target) for v in config.vehicle}
    for r in made:
        if r.mission is None:
            continue
        end = _lat_lon(r.mission)[-1] / 1e7          # degE7
        assert min(targets, key=lambda s: float(np.abs(targets[s] - end).sum())) == r.vehicle, (r.vehicle, end)
        if r.live is not None and (r.vehicle, r.live.cycle) in exact:
            assert r.live.mission is not None and np.array_equal(r.mission, r.live.mission), (r.vehicle, r.live.cycle)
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
    targets = {v.system: np.array(v.target) for v in config.vehicle}
    for r, own, other in ((two, 2, 3), (three, 3, 2)):     # each flies to its own target, not the other's
        end = _lat_lon(r.mission)[-1] / 1e7          # degE7
        assert float(np.abs(end - targets[own]).sum()) < float(np.abs(end - targets[other]).sum())
    # vehicle 2's plan was certified against the others' plans, not against its own
    assert two.separation is not None and two.separation[1] != 2


def test_the_report_groups_replans_by_vehicle(fleet_flight, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, config, live = fleet_flight
    run, _ = _replay(path, config)
    exact = identical(run.replans)
    paths = write_report(tmp_path / "out", path, [run])
    vehicles = json.loads(paths["vehicles"].read_text())["methods"][0]["vehicles"]
    assert [row["vehicle"] for row in vehicles] == list(SYSTEMS)
    rows = [json.loads(x) for x in paths["replans"].read_text().splitlines()]
    assert {r["vehicle"] for r in rows} == set(SYSTEMS)
    replayed = {(r.vehicle, r.live.cycle) for r in run.replans if r.live is not None}
    for row in vehicles:
        # every live plan the replay reached is counted under its vehicle (see the first test)
        n = sum(1 for v, c, _ in live if v == row["vehicle"] and (v, c) in replayed)
        assert n >= 1, row
        mine = sum(1 for v, c, _ in live if v == row["vehicle"] and (v, c) in exact)
        assert row["replans"] >= n and row["same_mission"] >= mine and row["cost_within_tolerance"] >= mine
    uploaded = {(v, c) for v, c, _ in live}
    for r in rows:
        if (r["vehicle"], r["live_cycle"]) in exact & uploaded:
            assert r["live_match"] == "identical" and r["cost_matches"], r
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
    run, _ = _replay(path, loaded)              # the CLI calls the same library function
    for s in SYSTEMS:
        n = sum(1 for r in run.replans if r.vehicle == s)
        assert n >= 1
        line = next(x for x in printed.splitlines() if f"vehicle {s}: " in x)
        assert int(line.split(f"vehicle {s}: ")[1].split()[0]) == n, line
    assert (out / "vehicles.json").is_file() and (out / "replay.png").is_file()
