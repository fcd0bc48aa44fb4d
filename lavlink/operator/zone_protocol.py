"""The operator's side of zones, sans-IO: LAV_ZONE commands and the zone picture.

- :class:`ZoneCommand`: add a zone (a polygon of up to ``zones.max_vertices`` vertices, or a circle;
  no-fly or the operating area), remove one, clear this sender's. A zone travels as LAV_ZONE parts
  of up to 16 vertices.
- :class:`ZoneExchange`: one command. Each part is sent until the bridge's LAV_ACK for the zone
  comes back (resent every ``resend_s``), then the next; after the last one (and after REMOVE and
  CLEAR_ALL) the LAV_CYCLE of the cycle the change led to. A refused part ends it (the reason is in
  the LAV_ACK). If the cycle report does not come (a part was lost and the zone is still
  incomplete) every part is sent again: the bridge's assembly takes parts any number of times.
- :class:`ZoneListExchange`: LAV_ZONE_LIST_REQUEST until every LAV_ZONE_ITEM of one answer arrived;
  the parts become :class:`ZoneInfo`\\ s.

The exchanges have the face of :mod:`lavlink.operator.protocol`'s (``poll``, ``receive``,
``done``, ``deadline``), so :class:`lavlink.operator.client.OperatorClient.run` and the MAVProxy
module drive them alike.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_ZONE_ACTION_ADD_PART,
    LAV_ZONE_ACTION_CLEAR_ALL,
    LAV_ZONE_ACTION_REMOVE,
    LAV_ZONE_KIND_EXCLUSION_CIRCLE,
    LAV_ZONE_KIND_EXCLUSION_POLYGON,
    LAV_ZONE_KIND_INCLUSION_CIRCLE,
    LAV_ZONE_KIND_INCLUSION_POLYGON,
    LAV_ZONE_SOURCE_FENCE,
)
from lavlink.mavlink.lav_codes import MSG_LAV_ZONE
from lavlink.operator.protocol import RESEND_S, AckInfo, CycleInfo, PartsExchange, Step

PART_POINTS = 16
ADD, REMOVE, CLEAR = LAV_ZONE_ACTION_ADD_PART, LAV_ZONE_ACTION_REMOVE, LAV_ZONE_ACTION_CLEAR_ALL


def zone_kind(inclusion: bool, circle: bool) -> int:
    if circle:
        return LAV_ZONE_KIND_INCLUSION_CIRCLE if inclusion else LAV_ZONE_KIND_EXCLUSION_CIRCLE
    return LAV_ZONE_KIND_INCLUSION_POLYGON if inclusion else LAV_ZONE_KIND_EXCLUSION_POLYGON


def _e7(value: float) -> int:
    return int(round(value * 1e7))


@dataclass(frozen=True)
class ZoneCommand:
    """One zone command: ADD (``vertices`` as (lat, lon) degrees, or ``centre`` and ``radius_m``),
    REMOVE (``zone_id``) or CLEAR."""

    action: int
    zone_id: int = 0
    inclusion: bool = False
    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] | None = None
    radius_m: float = 0.0

    def messages(self, mav: Any) -> list[Any]:
        """The LAV_ZONE frames: one per part of up to 16 vertices (ADD), else one."""
        if self.action != ADD:
            return [mav.MAVLink_lav_zone_message(self.zone_id, self.action, 0, 0, 0, 0, [0] * PART_POINTS,
                                                 [0] * PART_POINTS, 0.0)]
        circle = self.centre is not None
        points = [self.centre] if circle else list(self.vertices)
        kind = zone_kind(self.inclusion, circle)
        out = []
        for first in range(0, len(points), PART_POINTS):
            chunk = points[first:first + PART_POINTS]
            pad = [0] * (PART_POINTS - len(chunk))
            out.append(mav.MAVLink_lav_zone_message(
                self.zone_id, ADD, kind, len(points), first, len(chunk), [_e7(p[0]) for p in chunk] + pad,
                [_e7(p[1]) for p in chunk] + pad, float(self.radius_m)))
        return out

    def describe(self) -> str:
        if self.action == CLEAR:
            return "zone clear"
        if self.action == REMOVE:
            return f"zone remove {self.zone_id}"
        what = "operating area" if self.inclusion else "no-fly zone"
        if self.centre is not None:
            return f"zone add {self.zone_id} ({what}, circle r {self.radius_m:g} m)"
        return f"zone add {self.zone_id} ({what}, {len(self.vertices)} vertices)"


class ZoneExchange:
    """One :class:`ZoneCommand`: its parts, each acknowledged, then the cycle report."""

    def __init__(self, command: ZoneCommand, mav: Any, *, resend_s: float = RESEND_S) -> None:
        self.command = command
        self.parts = command.messages(mav)
        self.resend_s = resend_s
        self.ack: AckInfo | None = None          # the last part's (or a refusal's) LAV_ACK
        self.report: CycleInfo | None = None
        self._part = 0                             # the part waiting for its LAV_ACK
        self._acked = False
        self._next_send = -math.inf
        self._report_by = math.inf

    @property
    def done(self) -> bool:
        return (self.ack is not None and not self.ack.accepted) or self.report is not None

    @property
    def ok(self) -> bool:
        return self.ack is not None and self.ack.accepted and self.report is not None and self.report.settled_ok

    @property
    def deadline(self) -> float:
        return self._report_by if self._acked else self._next_send

    def poll(self, now: float) -> Step:
        if self.done:
            return Step(done=True)
        if self._acked and now >= self._report_by:
            # no report: a part may have been lost and the zone be incomplete; send them all again
            self._part, self._acked, self._report_by = 0, False, math.inf
        if self._acked or now < self._next_send:
            return Step()
        self._next_send = now + self.resend_s
        return Step([self.parts[self._part]])

    def receive(self, msg: Any, now: float) -> Step:
        kind = msg.get_type()
        if kind == "LAV_ACK" and msg.command == MSG_LAV_ZONE and msg.threat_id == self.command.zone_id \
                and not self._acked and self.report is None:
            ack = AckInfo.of(msg)
            if not ack.accepted:
                self.ack = ack
            elif self._part + 1 < len(self.parts):
                self._part += 1
                self._next_send = -math.inf            # the next part at once
            else:
                self.ack, self._acked = ack, True
                self._report_by = now + 5 * self.resend_s
        elif kind == "LAV_CYCLE" and msg.request_id == 0 and msg.command == MSG_LAV_ZONE and \
                msg.threat_id == self.command.zone_id and self._acked:
            self.report = CycleInfo.of(msg)
        return Step(done=self.done)


@dataclass(frozen=True)
class ZoneInfo:
    """A zone of the bridge's picture."""

    zone_id: int
    source: str                  # "lav" or "fence"
    source_system: int
    inclusion: bool
    vertices: tuple[tuple[float, float], ...]
    centre: tuple[float, float] | None
    radius_m: float

    @property
    def key(self) -> str:
        # a fence's zones are keyed by their vehicle, as the bridge keys them
        return f"{'fence' if self.source == 'fence' else 'lav'}:{self.source_system}:{self.zone_id}"

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["key"] = self.key
        d["vertices"] = [list(v) for v in self.vertices]
        d["centre"] = None if self.centre is None else list(self.centre)
        return d


class ZoneListExchange(PartsExchange):
    """The zone picture: LAV_ZONE_LIST_REQUEST, then every LAV_ZONE_ITEM of one answer."""

    answer = "LAV_ZONE_ITEM"

    @property
    def zones(self) -> list[ZoneInfo]:
        parts: dict[tuple[int, int, int], list[Any]] = {}
        for m in self.items():
            parts.setdefault((int(m.source), int(m.source_system), int(m.zone_id)), []).append(m)
        out = []
        for (source, system, zid), items in parts.items():
            first = items[0]
            points: dict[int, tuple[float, float]] = {}
            for m in items:
                for j in range(int(m.points)):
                    points[int(m.first) + j] = (m.lat[j] / 1e7, m.lon[j] / 1e7)
            ordered = tuple(points[j] for j in sorted(points))
            circle = first.kind in (LAV_ZONE_KIND_EXCLUSION_CIRCLE, LAV_ZONE_KIND_INCLUSION_CIRCLE)
            inclusion = first.kind in (LAV_ZONE_KIND_INCLUSION_POLYGON, LAV_ZONE_KIND_INCLUSION_CIRCLE)
            out.append(ZoneInfo(zid, "fence" if source == LAV_ZONE_SOURCE_FENCE else "lav", system, inclusion,
                                () if circle else ordered, ordered[0] if circle and ordered else None,
                                float(first.radius)))
        return out

    def request(self) -> Any:
        return self.mav.MAVLink_lav_zone_list_request_message(*self.target, self.request_id)


def zone_table(zones: list[ZoneInfo]) -> str:
    """``lavlink zone list``'s table."""
    if not zones:
        return "no zones"
    head = f"{'key':<20} {'kind':<15} {'shape':<22} first vertex / centre"
    lines = [head, "-" * len(head)]
    for z in zones:
        kind = "operating area" if z.inclusion else "no-fly"
        shape = f"circle r {z.radius_m:g} m" if z.centre is not None else f"polygon, {len(z.vertices)} vertices"
        where = z.centre if z.centre is not None else (z.vertices[0] if z.vertices else (math.nan, math.nan))
        lines.append(f"{z.key:<20} {kind:<15} {shape:<22} {where[0]:.6f},{where[1]:.6f}")
    return "\n".join(lines)
