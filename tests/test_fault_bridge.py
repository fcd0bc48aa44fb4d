"""Fault behaviour over real UDP: the SITL vehicle behind the lossy proxy, the bridge, a threat feed.

Every scenario ends with the same check on the vehicle: its mission, downloaded over MAVLink (and
read from the SITL), equals the bridge's last accepted plan, and the bridge reports what happened.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from typing import Any

import pytest

import lavlink.bridge.bridge as bridge_module
from lavlink.bridge.bridge import Bridge, PlanState
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
from lavlink.mavlink.items import MissionItem, deg_to_e7, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferDone
from lavlink_sim.feed import ThreatFeed
from lavlink_sim.lossy import LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import geo, wait_until
from tests.bridge_helpers import HOME

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes


def config(**kw: Any) -> BridgeConfig:
    base = unsigned_config(BridgeConfig())
    cfg = replace(base, planner=replace(base.planner, n=8, evaluations=1500),
                  fence=replace(base.fence, enabled=False), mission=replace(base.mission, retry_backoff_s=0.2))
    return replace(cfg, **kw)


class FaultRig:
    """SITL <- lossy proxy <- bridge <- feed; everything stopped on exit."""

    def __init__(self, cfg: BridgeConfig | None = None, loss: LossConfig = LossConfig(), seed: int = 1) -> None:
        self.cfg, self.loss, self.seed = cfg or config(), loss, seed

    def __enter__(self) -> FaultRig:
        self.vehicle = SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)).start()
        self.proxy = LossyProxy(("127.0.0.1", self.vehicle.port), self.loss, seed=self.seed).start()
        target = TargetConfig(*geo(30_000.0, 0.0), 120.0, 300.0)
        self.bridge = Bridge(self.cfg, self.proxy.url, "udpin:127.0.0.1:0", target=target).start()
        host, port = self.bridge.listen_link.local_address
        self.feed = ThreatFeed(f"udpout:{host}:{port}").start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.feed.stop()
        self.bridge.stop()
        self.proxy.stop()
        self.vehicle.stop()

    def accepted(self) -> int:
        return self.bridge.snapshot().uploads_accepted

    def wait_accepted(self, count: int, timeout_s: float) -> bool:
        return wait_until(lambda: self.accepted() >= count, timeout_s)

    def assert_vehicle_flies_the_last_plan(self, timeout_s: float = 10.0) -> None:
        """The final state check: the SITL's mission, and a download over the (lossy) link, equal the
        bridge's last accepted plan."""
        def settled() -> bool:
            g = self.bridge.last_good
            return g is not None and g.mission is not None and same_mission(self.vehicle.mission(), g.mission.items, home_at_seq0=True)
        assert wait_until(settled, timeout_s), "the vehicle does not fly the bridge's last plan"
        good = self.bridge.last_good
        assert good is not None and good.mission is not None
        # A download can fail on a lossy link; the plan must not change meanwhile. On a duplicating
        # link the vehicle answers the late copies of the upload's items with MISSION_ACK ERROR (as
        # ArduPilot does when it is not receiving), and such an answer ends the download it reaches.
        # The link's pause after a transfer lets most go by; a starved machine delivers some later,
        # so attempts are paced so that those answers are spent on fewer than all of them.
        downloads: list[TransferDone] = []

        def downloaded() -> bool:
            downloads.append(self.bridge.missions.download())
            return downloads[-1].result == MissionResult.ACCEPTED

        assert wait_until(downloaded, 10.0, poll_s=0.25), [d.result.name for d in downloads]
        done = downloads[-1]
        assert same_mission(done.items, good.mission.items, home_at_seq0=True)
        assert self.bridge.last_good.mission is good.mission  # type: ignore[union-attr]
        assert self.vehicle.mission()[-1].command == 17          # a complete mission: ends loitering at the target


class CountingPlanner:
    """Wraps the real plan_job: call ``fail_on`` raises, or blocks until released."""

    def __init__(self, mode: str, fail_on: int) -> None:
        self.real = bridge_module.plan_job
        self.mode, self.fail_on, self.calls = mode, fail_on, 0
        self.release = threading.Event()

    def __call__(self, *args: Any) -> Any:
        self.calls += 1
        if self.calls == self.fail_on:
            if self.mode == "raise":
                raise RuntimeError("planner exploded")
            self.release.wait(20.0)            # a hung planner (bounded, released by the test)
        return self.real(*args)


@pytest.mark.parametrize("mode", ["raise", "hang"])
def test_planner_raising_or_hanging_keeps_the_last_plan_and_reports_an_error(
        mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    planner = CountingPlanner(mode, fail_on=2)
    monkeypatch.setattr(bridge_module, "plan_job", planner)
    cfg = config()
    cfg = replace(cfg, planner=replace(cfg.planner, timeout_s=0.3, watchdog_s=0.8))
    with FaultRig(cfg) as rig:
        status = rig.feed.link.subscribe()
        assert rig.wait_accepted(1, 10.0)
        first = rig.bridge.last_good
        rig.feed.threat(1, *geo(12_000.0, 0.0), 2500.0)
        assert wait_until(lambda: rig.bridge.snapshot().errors >= 1, 5.0)
        snap = rig.bridge.snapshot()
        assert rig.bridge.last_good is first and same_mission(rig.vehicle.mission(), first.mission.items, home_at_seq0=True)  # type: ignore[union-attr]
        note = next(o.note for o in snap.outcomes if o.state == PlanState.ERROR)
        assert ("planner exploded" in note) if mode == "raise" else ("watchdog_s" in note and snap.planner_timeouts >= 1)
        assert status.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.ERROR, 3.0)
        planner.release.set()
        # the bridge retries by itself (the world still differs from the plan in force) and recovers
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                          is not None, 10.0)
        rig.assert_vehicle_flies_the_last_plan()
        status.close()


def test_vehicle_reboot_mid_upload_ends_with_the_plan_on_the_vehicle() -> None:
    # 20 ms each way: an upload takes long enough to reboot the vehicle in the middle of it
    with FaultRig(loss=LossConfig(delay_s=0.02)) as rig:
        assert rig.wait_accepted(1, 10.0)
        rig.feed.threat(1, *geo(12_000.0, 0.0), 2500.0)
        assert rig.vehicle.wait_for(lambda v: v.server.uploading(), 5.0), "no upload seen"
        rig.vehicle.reboot()
        assert rig.vehicle.mission() == ()
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                          is not None, 15.0)
        rig.assert_vehicle_flies_the_last_plan()


def test_vehicle_reboot_after_an_upload_is_noticed_and_the_plan_restored() -> None:
    with FaultRig() as rig:
        assert rig.wait_accepted(1, 10.0)
        rig.vehicle.reboot()                           # the mission is gone, the link stayed up
        assert wait_until(lambda: rig.bridge.snapshot().mission_restores >= 1, 10.0)
        assert not rig.bridge.snapshot().vehicle_lost
        rig.assert_vehicle_flies_the_last_plan()


@pytest.mark.parametrize("same_length", [False, True])
def test_a_second_gcs_replacing_the_mission_is_noticed_and_the_plan_restored(same_length: bool) -> None:
    # a mission of another length shows in MISSION_CURRENT.total at once; one of the same length only to the
    # periodic download (mission.check_interval_s; 30 s by default, never within the other case)
    cfg = config()
    cfg = replace(cfg, mission=replace(cfg.mission, check_interval_s=1.0 if same_length else 60.0))
    with FaultRig(cfg) as rig:
        text = rig.feed.link.subscribe()
        assert rig.wait_accepted(1, 10.0)
        good = rig.bridge.last_good
        assert good is not None and good.mission is not None
        # another ground station on the vehicle's own port uploads its own mission
        lat, lon = geo(-5000.0, 5000.0)
        n = len(good.mission.items) + (0 if same_length else 2)
        foreign = tuple(MissionItem(seq, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat), deg_to_e7(lon + seq * 1e-3), 100.0,
                                    frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) for seq in range(n))
        with MavLink(rig.vehicle.url, source_system=255, source_component=190) as gcs:
            assert gcs.wait_heartbeat(3.0, system=1)
            assert MissionLink(gcs).upload(foreign).result == MissionResult.ACCEPTED
        assert wait_until(lambda: rig.bridge.snapshot().mission_restores >= 1, 10.0)
        restored = rig.bridge.last_good
        assert restored is not None and restored.mission is not None
        assert restored.mission.items == good.mission.items          # the plan in force came back
        assert text.wait(lambda m: m.get_type() == "STATUSTEXT" and "mission changed" in str(m.text), 3.0)
        rig.assert_vehicle_flies_the_last_plan()
        text.close()


def test_duplicated_and_reordered_packets() -> None:
    loss = LossConfig(duplicate=0.3, reorder=0.3, reorder_delay_s=0.03)
    with FaultRig(loss=loss, seed=5) as rig:
        assert rig.wait_accepted(1, 10.0)
        rig.feed.threat(1, *geo(12_000.0, 0.0), 2500.0)
        assert rig.wait_accepted(2, 10.0)
        rig.assert_vehicle_flies_the_last_plan()
        st = rig.proxy.up.stats
        # the impairment really happened: about 30 % of what went up each way (half of that at least)
        assert st.sent >= 20 and st.duplicated >= 0.15 * st.sent and st.reordered >= 0.15 * st.sent, st


def test_thirty_percent_loss_each_way() -> None:
    cfg = config()
    # the vehicle's clock runs 5x: the bridge's waits shrink alike (what is tested is that the
    # protocol gets through 30 % loss, not how long ArduPilot's real timers take)
    fast = replace(cfg, mission=replace(cfg.mission, timeout_s=0.4, item_timeout_s=0.1))
    with FaultRig(fast, loss=LossConfig(drop=0.3), seed=7) as rig:
        assert rig.wait_accepted(1, 25.0)
        rig.feed.threat(1, *geo(12_000.0, 0.0), 2500.0)
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                          is not None, 25.0)
        rig.assert_vehicle_flies_the_last_plan(20.0)
        assert rig.proxy.up.stats.dropped > 10 and rig.proxy.down.stats.dropped > 10


def test_a_plan_over_the_item_limit_is_not_uploaded() -> None:
    cfg = config()
    with FaultRig(replace(cfg, limits=replace(cfg.limits, mission_items=1))) as rig:   # the plan has 2
        assert wait_until(lambda: rig.bridge.snapshot().errors >= 1, 10.0)
        snap = rig.bridge.snapshot()
        assert snap.uploads_accepted == 0 and rig.vehicle.mission() == ()
        assert any("limits.mission_items" in o.note for o in snap.outcomes)
