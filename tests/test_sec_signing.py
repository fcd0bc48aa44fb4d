"""MAVLink 2 signing on the bridge's listen link, over real UDP on 127.0.0.1.

Unsigned, wrong-key and replayed LAV_THREAT frames change nothing and are counted; signed ones
work; the signing state survives a restart; the allow-list and the key-file rules hold.
"""

from __future__ import annotations

import socket
import stat
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, SecurityConfig
from lavlink.cli import main
from lavlink.mavlink.items import deg_to_e7, same_mission
from lavlink.mavlink.link import Heartbeat, MavLink
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.signing import TICKS_PER_S, SigningConfig, SigningKeyError, generate_key, load_key, signed_frame, wall_ticks
from lavlink_sim.feed import ThreatFeed
from tests.bridge_helpers import wait_until
from tests.bridge_helpers import MAV

pytestmark = pytest.mark.e2e       # real UDP sockets on 127.0.0.1: part of `make test`, not of `make test-fast`

LAT, LON = 47.5, 8.6


def threat_msg(tid: int, action: int = 0) -> object:
    return MAV.MAVLink_lav_threat_message(0, tid, action, deg_to_e7(LAT), deg_to_e7(LON), 800.0, 1.0, 0.0, 0.0)


def feed(url: str, key: bytes | None, system: int = 250) -> ThreatFeed:
    """A threat feed whose link signs with ``key`` (unsigned when None)."""
    f = ThreatFeed(url, system=system)
    f.link = MavLink(url, source_system=system, source_component=190, heartbeat=Heartbeat(), name="feed",
                     signing=SigningConfig(key) if key is not None else None)
    return f                        # started by its with-statement


class SignedBridge:
    """A bridge whose listen link signs with a fresh key (the vehicle link goes to a silent socket)."""

    def __init__(self, tmp: Path, **security: object) -> None:
        self.key_file = tmp / "bridge.key"
        if not self.key_file.exists():
            generate_key(self.key_file)
        self.key = load_key(self.key_file)
        self.sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sink.bind(("127.0.0.1", 0))
        base = BridgeConfig()
        self.config = replace(base, security=replace(SecurityConfig(key_file=str(self.key_file)), **security),
                              fence=replace(base.fence, enabled=False))

    def __enter__(self) -> SignedBridge:
        self.bridge = Bridge(self.config, f"udpout:127.0.0.1:{self.sink.getsockname()[1]}",
                             "udpin:127.0.0.1:0").start()
        host, port = self.bridge.listen_link.local_address
        self.url, self.addr = f"udpout:{host}:{port}", (host, port)
        return self

    def __exit__(self, *exc: object) -> None:
        self.bridge.stop()
        self.sink.close()

    def listen_stats(self):  # type: ignore[no-untyped-def]
        return self.bridge.snapshot().signing["listen"]

    def keys(self) -> set[str]:
        return {t.key for t in self.bridge.world.threats}


@pytest.fixture
def signed(tmp_path: Path) -> Iterator[SignedBridge]:
    with SignedBridge(tmp_path) as sb:
        yield sb


def test_unsigned_and_wrong_key_threats_change_nothing_signed_ones_work(signed: SignedBridge) -> None:
    with feed(signed.url, None) as unsigned, feed(signed.url, bytes(32), system=251) as wrong, \
            feed(signed.url, signed.key, system=252) as good:
        unsigned.threat(1, LAT, LON, 800.0)
        wrong.threat(2, LAT, LON, 800.0)
        assert wait_until(lambda: signed.listen_stats().unsigned_rejected >= 1
                          and signed.listen_stats().wrong_key >= 1, 3.0)
        assert signed.bridge.world.threats == ()
        good.threat(3, LAT, LON, 800.0)
        assert wait_until(lambda: signed.keys() == {"lav:252:3"}, 3.0)
    st = signed.listen_stats()
    assert st.good >= 1 and st.replayed == 0
    # the heartbeats of the bad feeds were refused too: nothing of theirs reached the bridge
    assert signed.bridge.ingestor.accepted["LAV_THREAT"] == 1


def test_a_replayed_signed_threat_is_rejected(signed: SignedBridge) -> None:
    add = signed_frame(MAV, threat_msg(7), signed.key, (250, 190))
    remove = signed_frame(MAV, threat_msg(7, action=1), signed.key, (250, 190), seq=1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(add, signed.addr)
        assert wait_until(lambda: signed.keys() == {"lav:250:7"}, 3.0)
        s.sendto(remove, signed.addr)
        assert wait_until(lambda: signed.keys() == set(), 3.0)
        s.sendto(add, signed.addr)                       # an attacker replays the captured "add"
        assert wait_until(lambda: signed.listen_stats().replayed >= 1, 3.0)
    assert signed.keys() == set()
    assert signed.bridge.ingestor.accepted["LAV_THREAT"] == 2


def test_a_frame_from_a_minute_before_is_rejected_on_a_new_stream(signed: SignedBridge) -> None:
    old = signed_frame(MAV, threat_msg(8), signed.key, (250, 190), timestamp=wall_ticks() - 120 * 100_000)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(old, signed.addr)
        assert wait_until(lambda: signed.listen_stats().replayed >= 1, 3.0)
    assert signed.keys() == set()


def test_a_forged_future_frame_does_not_lock_out_the_genuine_sender(signed: SignedBridge) -> None:
    # pymavlink itself records the timestamp before checking the signature: one forged frame far in
    # the future would make every later genuine frame of the stream a "replay"
    forged = bytearray(signed_frame(MAV, threat_msg(9), signed.key, (250, 190), timestamp=wall_ticks() + 10**10))
    forged[-1] ^= 0xFF
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(bytes(forged), signed.addr)
        assert wait_until(lambda: signed.listen_stats().wrong_key >= 1, 3.0)
        s.sendto(signed_frame(MAV, threat_msg(10), signed.key, (250, 190)), signed.addr)
        assert wait_until(lambda: signed.keys() == {"lav:250:10"}, 3.0)


def test_max_future_s_and_gcs_addresses_reach_the_listen_link(tmp_path: Path) -> None:
    """The two settings act in a running bridge: a configured GCS gets the bridge's frames before it
    sent anything, and a frame dated beyond max_future_s is refused and counted."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(3.0)
        with SignedBridge(tmp_path, max_future_s=10.0, gcs_addresses=(f"127.0.0.1:{gcs.getsockname()[1]}",)) as sb:
            assert MAV.MAVLink(None).parse_buffer(gcs.recv(300))       # the bridge's heartbeat, unasked
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                ahead = wall_ticks() + 30 * TICKS_PER_S                  # 30 s ahead: beyond 10 s
                s.sendto(signed_frame(MAV, threat_msg(1), sb.key, (250, 190), timestamp=ahead), sb.addr)
                assert wait_until(lambda: sb.listen_stats().future == 1, 3.0)
            assert sb.keys() == set()


def test_signing_state_survives_a_restart(tmp_path: Path) -> None:
    with SignedBridge(tmp_path) as sb:
        add = signed_frame(MAV, threat_msg(11), sb.key, (250, 190))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(add, sb.addr)
            assert wait_until(lambda: sb.keys() == {"lav:250:11"}, 3.0)
        sent_ts = sb.bridge.listen_link.signing_state().timestamp
    state = tmp_path / "bridge.key.listen.signing.json"
    assert state.exists()
    with SignedBridge(tmp_path) as sb:                 # the same key, a new process state
        assert sb.bridge.listen_link.signing_state().timestamp > sent_ts
        assert sb.keys() == {"lav:250:11"}             # the threat picture was restored (not re-sent)
        restored = sb.bridge.world.threat("lav:250:11")
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(add, sb.addr)                     # accepted before the restart: a replay now
            assert wait_until(lambda: sb.listen_stats().replayed >= 1, 3.0)
        assert sb.bridge.world.threat("lav:250:11") == restored   # the replayed frame changed nothing


def test_allow_list_refuses_other_sources(tmp_path: Path) -> None:
    with SignedBridge(tmp_path, sources=(250,)) as sb, feed(sb.url, sb.key, system=251) as other, \
            feed(sb.url, sb.key, system=250) as allowed:
        other.threat(1, LAT, LON, 800.0)
        other.target(LAT, LON, 120.0)
        assert wait_until(lambda: sb.bridge.snapshot().rejected.get("source not allowed", 0) >= 2, 3.0)
        allowed.threat(2, LAT, LON, 800.0)
        assert wait_until(lambda: sb.keys() == {"lav:250:2"}, 3.0)
        assert sb.bridge.world.target is None


def test_a_bridge_without_a_key_refuses_to_start_and_names_the_setting(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"security\.key_file.*lavlink keygen.*security\.sign_listen = false"):
        Bridge(BridgeConfig(), "udpout:127.0.0.1:9", "udpin:127.0.0.1:0")
    loose = tmp_path / "loose.key"
    loose.write_bytes(bytes(32))
    loose.chmod(0o644)
    cfg = replace(BridgeConfig(), security=SecurityConfig(key_file=str(loose)))
    with pytest.raises(ConfigError, match="other users"):
        Bridge(cfg, "udpout:127.0.0.1:9", "udpin:127.0.0.1:0")


def test_keygen_writes_a_private_key_and_refuses_to_overwrite(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "k"
    assert main(["keygen", str(path)]) == 0
    key = path.read_bytes()
    assert len(key) == 32 and stat.S_IMODE(path.stat().st_mode) == 0o600 and load_key(path) == key
    assert main(["keygen", str(path)]) == 1
    assert "--force" in capsys.readouterr().err and path.read_bytes() == key
    assert main(["keygen", "--force", str(path)]) == 0
    assert path.read_bytes() != key and stat.S_IMODE(path.stat().st_mode) == 0o600
    path.chmod(0o600)
    (tmp_path / "short").write_bytes(b"abc")
    (tmp_path / "short").chmod(0o600)
    with pytest.raises(SigningKeyError, match="expected 32 bytes"):
        load_key(tmp_path / "short")


@pytest.mark.parametrize("same_key", [True, False])
def test_signed_vehicle_link(tmp_path: Path, same_key: bool) -> None:
    """security.sign_vehicle: the bridge plans and uploads only over a link signed with its key."""
    from lavlink.bridge.config import TargetConfig
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
    from tests.bridge_helpers import HOME

    key_file = tmp_path / "bridge.key"
    key = generate_key(key_file)
    base = BridgeConfig()
    cfg = replace(base, security=SecurityConfig(key_file=str(key_file), sign_vehicle=True),
                  planner=replace(base.planner, n=8, evaluations=1500), fence=replace(base.fence, enabled=False))
    options = VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0, signing_key=key if same_key else bytes(32))
    with SitlVehicle(options) as vehicle, \
            Bridge(cfg, vehicle.url, "udpin:127.0.0.1:0", target=TargetConfig(LAT, LON + 0.3)) as bridge:
        if same_key:
            assert wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 10.0)
            good = bridge.last_good
            assert good is not None and good.mission is not None and same_mission(vehicle.mission(), good.mission.items, home_at_seq0=True)
            assert bridge.snapshot().signing["vehicle"].good > 0
        else:
            # the vehicle refuses the bridge's frames, and so never learns the bridge's address: it
            # answers nothing (a peer is answered only once one of its frames passed the check)
            assert wait_until(lambda: vehicle.link.signing_stats().wrong_key >= 3, 5.0)  # type: ignore[union-attr]
            assert vehicle.link.answered == frozenset()
            assert bridge.snapshot().signing["vehicle"].good == 0
            assert bridge.world.home is None and vehicle.mission() == ()
