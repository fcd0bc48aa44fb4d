"""The link layer over real UDP: addressing filters, exclusive ports, bounded transfers."""

from __future__ import annotations

import pytest

import queue
import socket
import time
from concurrent.futures import ThreadPoolExecutor

from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.link import MavLink, normalise_url
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes


def test_normalise_url() -> None:
    assert normalise_url("udpin://0.0.0.0:14550") == "udpin:0.0.0.0:14550"
    assert normalise_url("udpout:127.0.0.1:5") == "udpout:127.0.0.1:5"
    assert normalise_url("tcp://h:5760") == "tcp:h:5760"


def test_port_zero_links_get_ports_of_their_own() -> None:
    links = [MavLink("udpin:127.0.0.1:0", heartbeat=None).start() for _ in range(10)]
    try:
        ports = {link.local_address[1] for link in links}
        taken = 0
        for port in ports:          # exclusive: nobody else can bind a link's port while it runs
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
                other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    other.bind(("127.0.0.1", port))
                except OSError:
                    taken += 1
    finally:
        for link in links:
            link.close()
    assert len(ports) == 10 and taken == 10


def test_messages_for_other_systems_or_components_are_dropped() -> None:
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=191, heartbeat=None) as me:
        host, port = me.local_address
        with me.subscribe() as sub, MavLink(f"udpout:{host}:{port}", heartbeat=None) as other:
            mav = other.mav
            other.send(mav.MAVLink_mission_request_list_message(2, 191, 0))  # another system
            other.send(mav.MAVLink_mission_request_list_message(1, 1, 1))  # another component
            other.send(mav.MAVLink_mission_request_list_message(1, 191, 2))  # us
            other.send(mav.MAVLink_mission_request_list_message(1, 0, 3))  # every component of us
            other.send(mav.MAVLink_mission_request_list_message(0, 0, 4))  # broadcast
            other.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # marks the end
            got = []
            assert sub.wait(lambda m: got.append(m) or m.get_type() == "HEARTBEAT", 3.0) is not None
    assert [m.mission_type for m in got if m.get_type() == "MISSION_REQUEST_LIST"] == [2, 3, 4]


def test_a_peer_that_never_stops_requesting_cannot_hold_a_transfer_forever() -> None:
    cfg = TransferConfig(timeout_s=0.05, item_timeout_s=0.02, retries=1)
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=1, heartbeat=None) as peer:
        host, port = peer.local_address
        with peer.subscribe() as sub, MavLink(f"udpout:{host}:{port}") as gcs, ThreadPoolExecutor(1) as pool:
            items = [MissionItem.waypoint(i, 47.0, 8.0, 50.0) for i in range(3)]
            started = time.monotonic()
            future = pool.submit(MissionLink(gcs, 1, 1, cfg).upload, items)
            # the rogue vehicle: answers every count or item with "send item 0 again"
            for _ in range(10_000):
                if future.done():
                    break
                msg = sub.get(0.05)
                if msg is not None and msg.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT"):
                    peer.send(peer.mav.MAVLink_mission_request_int_message(255, 190, 0, 0))
            result = future.result(timeout=10).result
            elapsed = time.monotonic() - started
    # the hard bound of one operation, whatever the peer does (with slack for a loaded machine)
    assert result is MissionResult.TIMEOUT and elapsed < MissionLink(gcs, 1, 1, cfg).limit_s(len(items)) + 2.0


def test_two_links_feed_one_tagged_inbox() -> None:
    inbox: queue.Queue = queue.Queue(maxsize=100)
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=191, heartbeat=None) as a, MavLink(
        "udpin:127.0.0.1:0", source_system=1, source_component=191, heartbeat=None
    ) as b:
        subs = [a.subscribe(into=inbox, tag="a"), b.subscribe(into=inbox, tag="b")]
        with MavLink(f"udpout:127.0.0.1:{a.local_address[1]}", heartbeat=None) as to_a, MavLink(f"udpout:127.0.0.1:{b.local_address[1]}", heartbeat=None) as to_b:
            to_a.send(to_a.mav.MAVLink_mission_request_list_message(1, 191, 0))
            to_b.send(to_b.mav.MAVLink_mission_request_list_message(1, 191, 1))
            got = sorted((inbox.get(timeout=3.0) for _ in range(2)), key=lambda pair: pair[0])
        for sub in subs:
            sub.close()
    assert [(tag, msg.mission_type) for tag, msg in got] == [("a", 0), ("b", 1)]
