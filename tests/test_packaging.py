"""Packaging: what lavlink leaves alone, what it ships, and the pymavlink internals it relies on.

- Importing lavlink, running its links and using (or not using) the pytest plugin's fixture leave
  ``MAVLINK20`` and pymavlink's global dialect as they were.
- A project with its own ``sim`` package can use the ``sitl_vehicle`` fixture.
- The shipped dialect module is what mavgen makes of ``lavlink.xml`` with the installed pymavlink.
- Every pymavlink internal lavlink touches still behaves as lavlink assumes; a change fails here,
  loudly and by name, rather than as a silent misparse in flight.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from lavlink.mavlink import dialect

pytest_plugins = ["pytester"]
REPO = Path(__file__).resolve().parent.parent


def clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("MAVLINK20", "MAVLINK_DIALECT")}


# --- no process-wide side effects -------------------------------------------------------------------

def test_importing_lavlink_and_running_links_changes_nothing_in_pymavlink() -> None:
    code = """
import os, sys
from pymavlink import mavutil
before = (mavutil.current_dialect, mavutil.mavlink)
import lavlink, lavlink.cli, lavlink.bridge.bridge, lavlink.testing.plugin
from lavlink.mavlink.link import MavLink
with MavLink("udpin:127.0.0.1:0", heartbeat=None) as a, MavLink(f"udpout:127.0.0.1:{a.local_address[1]}") as b:
    assert a.wait_heartbeat(5.0, autopilot=False) is not None
print("MAVLINK20" in os.environ, (mavutil.current_dialect, mavutil.mavlink) == before,
      "pymavlink.dialects.v20.lavlink" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], env=clean_env(), cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.split() == ["False", "True", "False"]


OUTSIDE_SUITE = '''
import os, sys
from pymavlink import mavutil

BEFORE = (mavutil.current_dialect, mavutil.mavlink)

def untouched():
    assert "MAVLINK20" not in os.environ
    assert (mavutil.current_dialect, mavutil.mavlink) == BEFORE          # pymavlink's default, "all"
    assert hasattr(mavutil.mavlink, "MAVLink_ahrs2_message")          # ArduPilot messages are there
    assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "1.0"             # what pymavlink picks without MAVLINK20
    assert "pymavlink.dialects.v20.lavlink" not in sys.modules

def test_1_before():
    untouched()

def test_2_with_the_fixture(sitl_vehicle):
    from lavlink.mavlink.items import MissionItem
    from lavlink.mavlink.link import MavLink
    from lavlink.mavlink.operations import MissionLink
    with MavLink(sitl_vehicle.url) as link:
        items = [MissionItem.waypoint(i, 47.40 + 0.001 * i, 8.55, 100.0) for i in range(3)]
        assert MissionLink(link).upload(items).result.name == "ACCEPTED"

def test_3_after():
    untouched()
'''


def test_the_plugin_leaves_mavlink20_and_the_dialect_alone_for_tests_without_its_fixture(
        pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MAVLINK20", raising=False)
    monkeypatch.delenv("MAVLINK_DIALECT", raising=False)
    pytester.makepyfile(test_outside=OUTSIDE_SUITE)
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", timeout=120)
    result.assert_outcomes(passed=3)


def test_a_project_with_its_own_sim_package_can_use_the_fixture(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(**{
        "sim/__init__.py": "OURS = True\n",
        "sim/vehicle.py": "class SitlVehicle:  # the project's own simulator\n    pass\n",
        "sim/flight.py": "MODEL = 'theirs'\n",
        "test_own_sim": '''
import sim.vehicle, sim.flight

def test_fixture_beside_our_sim(sitl_vehicle):
    from lavlink.mavlink.link import MavLink
    with MavLink(sitl_vehicle.url) as link:
        assert link.wait_heartbeat(5.0) is not None
    assert type(sitl_vehicle).__module__ == "lavlink_sim.vehicle"

def test_our_sim_is_still_ours():
    import sim, sim.vehicle, sim.flight
    assert sim.OURS and sim.flight.MODEL == "theirs" and not hasattr(sim.vehicle, "VehicleOptions")
''',
    })
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", timeout=120)
    result.assert_outcomes(passed=2)


# --- the shipped dialect ----------------------------------------------------------------------------

def test_the_shipped_dialect_is_what_mavgen_makes_of_the_xml() -> None:
    shipped = dialect.shipped_path().read_text()
    assert shipped == dialect.generate(), ("lavlink/mavlink/dialects/lavlink_v20.py is stale: "
                                          "run python -m lavlink.mavlink.dialect")
    assert f"sha256={dialect.xml_sha256()}" in shipped.splitlines()[0]
    assert dialect.load().LAVLINK_XML_SHA256 == dialect.xml_sha256()


def test_a_dialect_generated_from_another_xml_is_refused(tmp_path: Path) -> None:
    other = dialect.generate(dialect.xml_text().replace("LAV_THREAT", "LAV_THREAT_RENAMED", 1))
    assert f'LAVLINK_XML_SHA256 = "{dialect.xml_sha256()}"' not in other
    code = ("import lavlink.mavlink.dialects.lavlink_v20 as m; m.LAVLINK_XML_SHA256 = 'x'\n"
            "from lavlink.mavlink.dialect import load, DialectError\n"
            "try:\n    load()\nexcept DialectError as e:\n    print('refused', 'python -m lavlink.mavlink.dialect' in str(e))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.split() == ["refused", "True"]


def test_pymavlink_is_within_the_tested_range() -> None:
    pyproject = (REPO / "pyproject.toml").read_text()
    lo, hi = re.search(r'"pymavlink>=([\d.]+),<([\d.]+)"', pyproject).groups()  # type: ignore[union-attr]
    as_tuple = lambda v: tuple(int(p) for p in v.split("."))  # noqa: E731
    assert as_tuple(lo) <= as_tuple(version("pymavlink")) < as_tuple(hi), (
        f"pymavlink {version('pymavlink')} is outside the tested range >={lo},<{hi}: run this file and widen it")


# --- the pymavlink internals lavlink touches --------------------------------------------------------
# Where each is used: lavlink/mavlink/link.py (parser object, datagram reset), lavlink/mavlink/signing.py
# (signing state and the check_signature hook), lavlink/testing/plugin.py (_header), lavlink/bench/fuzz.py
# (class field tables), lavlink/mavlink/dialect.py (mavgen, the bundled XML, mavutil registration).
# lavlink no longer touches mavutil's connection objects (port, fd, clients, first_byte): it opens its
# own sockets (lavlink/mavlink/transport.py).

MAV = dialect.load()


class Sink:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


def heartbeat() -> object:
    return MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def test_internal_mavlink_object_writes_each_packed_frame_to_its_file() -> None:
    sink = Sink()
    mav = MAV.MAVLink(sink, srcSystem=7, srcComponent=9)
    mav.send(heartbeat())
    assert len(sink.frames) == 1 and sink.frames[0][0] == 0xFD          # MAVLink 2 whatever MAVLINK20 says
    assert MAV.WIRE_PROTOCOL_VERSION == "2.0"


def test_internal_datagram_reset_of_the_parser_buffer() -> None:
    mav = MAV.MAVLink(None)
    mav.robust_parsing = True
    frame = bytes(heartbeat().pack(MAV.MAVLink(None, srcSystem=1, srcComponent=1)))
    assert mav.parse_buffer(frame[:-3]) in (None, [])
    assert mav.buf_len() > 0, "a truncated frame no longer stays in mav.buf"
    mav.buf, mav.buf_index = bytearray(), 0            # what MavLink._reset_parser does
    mav.expected_length = MAV.HEADER_LEN_V1 + 2
    assert [m.get_type() for m in mav.parse_buffer(frame)] == ["HEARTBEAT"]


def test_internal_robust_parsing_turns_garbage_into_bad_data() -> None:
    mav = MAV.MAVLink(None)
    mav.robust_parsing = True
    out = mav.parse_buffer(b"\xfd\x09" + bytes(20)) or []
    assert out and all(m.get_type() == "BAD_DATA" for m in out)


def test_internal_signing_hooks() -> None:
    key = bytes(range(32))
    sender = MAV.MAVLink(None, srcSystem=250, srcComponent=190)
    s = sender.signing
    for attr in ("secret_key", "sign_outgoing", "link_id", "timestamp", "stream_timestamps", "allow_unsigned_callback"):
        assert hasattr(s, attr), f"MAVLinkSigning.{attr} is gone (lavlink/mavlink/signing.py sets it)"
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, 3, 1000
    frame = bytes(heartbeat().pack(sender))
    assert s.timestamp == 1001, "sign_packet no longer advances the timestamp by one per frame"
    assert frame[-13] == 3 and int.from_bytes(frame[-12:-6], "little") == 1000     # link id, timestamp

    receiver = MAV.MAVLink(None)
    receiver.robust_parsing = True
    receiver.signing.secret_key = key
    calls: list[tuple[int, int, int]] = []
    verdict = [True]

    def check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        calls.append((len(msgbuf), src_system, src_component))
        return verdict[0]

    unsigned_asked: list[int] = []
    receiver.check_signature = check                   # an instance attribute shadows the method
    receiver.signing.allow_unsigned_callback = lambda mav, msg_id: unsigned_asked.append(msg_id) or False
    good = receiver.parse_buffer(frame)
    assert calls == [(len(frame), 250, 190)], "check_signature is not called as (msgbuf, system, component)"
    assert good[0].get_type() == "HEARTBEAT" and good[0].get_signed() and good[0].get_link_id() == 3
    verdict[0] = False
    bad = receiver.parse_buffer(frame)
    assert bad[0].get_type() == "BAD_DATA" and unsigned_asked == [0], \
        "a failed check no longer falls back to allow_unsigned_callback"


def test_internal_header_and_field_tables() -> None:
    msg = heartbeat()
    msg._header.srcSystem, msg._header.srcComponent = 42, 43           # lavlink.testing.plugin.from_peer
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (42, 43)
    cls = MAV.mavlink_map[MAV.MAVLINK_MSG_ID_LAV_THREAT]
    assert cls is MAV.MAVLink_lav_threat_message
    assert len(cls.fieldtypes) == len(cls.fieldnames) == len(cls.ordered_fieldnames) == len(cls.array_lengths)


def test_internal_mavgen_and_the_bundled_definitions() -> None:
    import pymavlink.dialects.v20 as v20
    from pymavlink.generator import mavgen, mavparse

    for name in ("common.xml", "standard.xml", "minimal.xml"):
        assert (Path(v20.__file__).parent / name).exists(), f"pymavlink no longer ships {name} beside its dialects"
    assert mavparse.PROTOCOL_2_0 == "2.0" and callable(mavgen.mavgen) and mavgen.Opts


def test_internal_mavutil_registration_reads_a_tlog(tmp_path: Path) -> None:
    """The compatibility path (dialect.mavutil) in its own process: it is process-wide by design."""
    code = f"""
import struct
from lavlink.mavlink.dialect import load, mavutil
mav = load()
frame = bytes(mav.MAVLink_lav_target_message(1, 2, 3.0, 4.0).pack(mav.MAVLink(None, srcSystem=5, srcComponent=6)))
open({str(tmp_path / 'x.tlog')!r}, "wb").write(struct.pack(">Q", 1_700_000_000_000_000) + frame)
conn = mavutil().mavlink_connection({str(tmp_path / 'x.tlog')!r}, dialect="lavlink")
msg = conn.recv_msg()
print(msg.get_type(), msg.get_srcSystem(), int(msg._timestamp))
"""
    out = subprocess.run([sys.executable, "-c", code], env=clean_env(), cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.split() == ["LAV_TARGET", "5", "1700000000"]
