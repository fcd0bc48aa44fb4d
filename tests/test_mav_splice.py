"""Two uploads must never splice into one plan (found by the 30 % loss soak: 1 of 26 uploads).

An abandoned upload leaves the receiver requesting its items; if our next MISSION_COUNT is lost,
those stale requests arrive while we upload a new plan. Answering them would fill the receiver's old
transfer with our items and end in an ACCEPTED mixture of two plans.
"""

from __future__ import annotations

from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.server import MissionServer
from lavlink.mavlink.transfer import TransferDone
from tests.mav_helpers import CFG, GCS, client, g, items, mav, request, types, v


def test_requests_for_later_items_before_item_0_are_not_answered() -> None:
    c = client()
    step = c.upload(items(4), 0.0)
    assert types(step) == ["MISSION_COUNT"]
    assert types(c.receive(request(2), 0.1)) == []          # the old transfer's request: silence
    assert types(c.receive(request(3), 0.2)) == []
    # a stale ACCEPTED that ends the old transfer is not ours either
    stale = c.receive(v(mav.MAVLink_mission_ack_message(GCS[0], GCS[1], 0, 0)), 0.3)
    assert not [e for e in stale.events if isinstance(e, TransferDone)]
    # the count is resent on timeout; the receiver restarts at item 0 and the upload completes
    assert types(c.poll(1.1)) == ["MISSION_COUNT"]
    for seq in range(4):
        assert types(c.receive(request(seq), 1.2 + seq / 10)) == ["MISSION_ITEM_INT"]
    end = c.receive(v(mav.MAVLink_mission_ack_message(GCS[0], GCS[1], 0, 0)), 2.0)
    assert [e.result for e in end.events if isinstance(e, TransferDone)] == [MissionResult.ACCEPTED]


def test_an_accept_without_every_item_requested_is_a_protocol_error() -> None:
    c = client()
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.1)
    c.receive(request(2), 0.2)                               # item 1 was never asked for
    end = c.receive(v(mav.MAVLink_mission_ack_message(GCS[0], GCS[1], 0, 0)), 0.3)
    assert [e.result for e in end.events if isinstance(e, TransferDone)] == [MissionResult.PROTOCOL_ERROR]


def test_a_lost_count_never_splices_two_plans_on_a_real_server() -> None:
    """Client and server machines wired together, with the second upload's first count lost."""
    server = MissionServer(config=CFG, mav=mav)
    old, new = items(5), [it.__class__(it.seq, 16, 480000000 + it.seq, 90000000, 50.0) for it in items(5)]
    c1 = client()
    # the first upload gets as far as item 1, then its client gives up (both ends lose contact)
    out = server.receive(g(c1.upload(old, 0.0).send[0]), 0.0)
    for _ in range(2):
        req = out.send[0]
        out = server.receive(g(c1.receive(v(req), 0.1).send[0]), 0.1)
    stale_request = out.send[0]                              # the server now asks for item 2 of `old`
    c2 = client()
    c2.upload(new, 1.0)                                      # its MISSION_COUNT is lost
    pending = [stale_request]
    now, results = 1.0, []
    for _ in range(400):                                     # bounded: the exchange ends long before
        now += 0.05
        to_server = []
        for msg in pending:
            step = c2.receive(v(msg), now)
            to_server += list(step.send)
            results += [e.result for e in step.events if isinstance(e, TransferDone)]
        step = c2.poll(now)
        to_server += list(step.send)
        results += [e.result for e in step.events if isinstance(e, TransferDone)]
        pending = []
        for msg in to_server:
            pending += list(server.receive(g(msg), now).send)
        pending += list(server.poll(now).send)
        if results:
            break
    assert results == [MissionResult.ACCEPTED]
    plan = server.plan(new[0].mission_type)
    assert [(it.seq, it.lat_e7) for it in plan] == [(it.seq, it.lat_e7) for it in new]   # all new, no old
