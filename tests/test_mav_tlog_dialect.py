"""The lavlink dialect (generated, registered, free ids) and tlogs that read back with pymavlink."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from lavlink.mavlink.dialect import DIALECT, load, mavutil
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.tlog import TlogWriter
from lavlink.replay.tlog_reader import TlogReader


def test_dialect_ids_are_free_and_its_enums_are_the_ones_the_code_uses() -> None:
    mav = load()
    from pymavlink.dialects.v20 import all as everything

    from lavlink.bridge.core import PlanState
    from lavlink.bridge.ingest import ADD_OR_UPDATE, CLEAR_ALL, REMOVE

    ids = [mav.MAVLINK_MSG_ID_LAV_THREAT, mav.MAVLINK_MSG_ID_LAV_TARGET, mav.MAVLINK_MSG_ID_LAV_PLAN_STATUS]
    for msgid in ids:
        assert msgid > 255 and msgid not in everything.mavlink_map
    assert (ADD_OR_UPDATE, REMOVE, CLEAR_ALL) == (mav.LAV_THREAT_ACTION_ADD_OR_UPDATE, mav.LAV_THREAT_ACTION_REMOVE,
                                                  mav.LAV_THREAT_ACTION_CLEAR_ALL)
    wire = {e.name.removeprefix("LAV_PLAN_STATE_").lower(): v for v, e in mav.enums["LAV_PLAN_STATE"].items()
            if e.name != "LAV_PLAN_STATE_ENUM_END"}
    assert wire == {name: i for i, name in enumerate(PlanState.NAMES)}
    # ttl: a MAVLink 2 extension field, outside the CRC: frames without it still parse
    assert mav.MAVLink_lav_threat_message.fieldnames[-1] == "ttl"
    assert mav.MAVLINK_MSG_ID_MISSION_ITEM_INT == 73  # common.xml is included


def test_lavlink_messages_survive_the_wire_with_their_units() -> None:
    """Every field of the three messages, set to a value its type can only just hold, comes back."""
    mav = load()
    sender, receiver = mav.MAVLink(None, srcSystem=250, srcComponent=190), mav.MAVLink(None)
    messages = [
        mav.MAVLink_lav_threat_message(2**64 - 1, 2**32 - 1, 2, -900_000_000, 1_800_000_000, 50_000.0, 100.0, -400.0, 400.0),
        mav.MAVLink_lav_target_message(900_000_000, -1_800_000_000, 20_000.0, 50_000.0),
        mav.MAVLink_lav_plan_status_message(2**32 - 1, 6, 1234.5, 0.25, 65535, 1),
    ]
    for msg in messages:
        back = receiver.parse_buffer(bytes(msg.pack(sender)))
        assert back and len(back) == 1 and back[0].get_type() == msg.get_type()
        assert [getattr(back[0], f) for f in msg.fieldnames] == pytest.approx([getattr(msg, f) for f in msg.fieldnames])


def test_dialect_loads_in_a_fresh_process_via_mavlink_connection(tmp_path) -> None:
    """A new process loads the shipped dialect (nothing generated, nothing written to the cache) and
    mavutil accepts dialect="lavlink"."""
    code = (
        "from lavlink.mavlink.dialect import load, mavutil\n"
        "mu = mavutil()\n"
        "c = mu.mavlink_connection('udpin:127.0.0.1:0', dialect='lavlink', source_system=1, source_component=1)\n"
        "print(type(c.mav) is load().MAVLink, c.WIRE_PROTOCOL_VERSION)\n"
    )
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.split() == ["True", "2.0"]
    assert list(tmp_path.iterdir()) == []


def test_lavlink_messages_over_udp_and_in_tlog(tmp_path) -> None:
    mav = load()
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=191, heartbeat=None, tlog=tmp_path / "rx.tlog") as rx:
        host, port = rx.local_address
        with rx.subscribe() as sub, MavLink(f"udpout:{host}:{port}", heartbeat=None, tlog=tmp_path / "tx.tlog") as tx:
            tx.send(mav.MAVLink_lav_threat_message(123, 7, mav.LAV_THREAT_ACTION_ADD_OR_UPDATE, 473977420, 85455940, 250.0, 0.5, 1.5, -2.0))
            tx.send(mav.MAVLink_lav_target_message(473977420, 85455940, 120.0, 90.0))
            tx.send(mav.MAVLink_lav_plan_status_message(3, mav.LAV_PLAN_STATE_ACTIVE, 12.5, 40.0, 22, 1))
            got = [sub.wait(lambda m: m.get_type().startswith("LAV_"), 3.0) for _ in range(3)]
    assert [m.get_type() for m in got] == ["LAV_THREAT", "LAV_TARGET", "LAV_PLAN_STATUS"]
    assert got[0].threat_id == 7 and got[0].vel_east == -2.0 and got[1].loiter_radius == 90.0 and got[2].items == 22
    for name in ("rx.tlog", "tx.tlog"):
        back = list(TlogReader(tmp_path / name).messages(["LAV_THREAT", "LAV_TARGET", "LAV_PLAN_STATUS"]))
        assert [m.to_dict() for m in back] == [m.to_dict() for m in got]


def test_recorded_tlog_reads_back_with_same_messages_and_timestamps(tmp_path) -> None:
    mav = load()
    packer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [
        mav.MAVLink_heartbeat_message(1, 3, 0, 10, 4, 3),
        mav.MAVLink_global_position_int_message(1000, 473977420, 85455940, 588000, 100000, 200, -30, 0, 9000),
        mav.MAVLink_mission_count_message(255, 190, 4, 1),
        mav.MAVLink_lav_plan_status_message(1, 2, 0.25, 3.5, 4, 0),
    ]
    t0 = 1_765_000_000.123456
    path = tmp_path / "x.tlog"
    with TlogWriter(path) as log:
        for i, m in enumerate(msgs):
            log.write(m.pack(packer), t0 + i * 0.5)
    back = list(TlogReader(path).messages())
    assert [m.get_type() for m in back] == [m.get_type() for m in msgs]
    assert [m.to_dict() for m in back] == [m.to_dict() for m in msgs]
    assert [m.mission_type for m in back if m.get_type() == "MISSION_COUNT"] == [1]  # MAVLink 2 kept
    assert [m._timestamp for m in back] == pytest.approx([t0 + i * 0.5 for i in range(4)], abs=1e-6)


def test_link_records_both_directions(tmp_path) -> None:
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=1, heartbeat=None) as peer:
        host, port = peer.local_address
        with peer.subscribe() as sub, MavLink(f"udpout:{host}:{port}", heartbeat=None, tlog=tmp_path / "gcs.tlog") as gcs:
            with gcs.subscribe() as gsub:
                before = time.time()
                gcs.send(gcs.mav.MAVLink_mission_request_list_message(1, 1, 0))
                assert sub.wait(lambda m: m.get_type() == "MISSION_REQUEST_LIST", 3.0) is not None
                peer.send(peer.mav.MAVLink_mission_count_message(255, 190, 0, 0))
                assert gsub.wait(lambda m: m.get_type() == "MISSION_COUNT", 3.0) is not None
                after = time.time()
    back = list(TlogReader(tmp_path / "gcs.tlog").messages())
    assert [m.get_type() for m in back] == ["MISSION_REQUEST_LIST", "MISSION_COUNT"]
    assert [m.get_srcSystem() for m in back] == [255, 1]
    assert all(before - 1e-3 <= m._timestamp <= after + 1e-3 for m in back)


def test_mavutil_is_mavlink2() -> None:
    assert mavutil().mavlink20() and DIALECT == "lavlink"
