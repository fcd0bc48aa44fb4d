"""The seeded hostile datagrams of ``lavlink bench fuzz``: one generated :class:`Datagram` at a time.

One kind per datagram (the rows of the fuzz report, :data:`ATTACKS`): random bytes; valid frames
mutated (bit flips, byte overwrites, truncation, appended bytes, the length byte); well-formed unsigned
frames; frames signed with a wrong key; replays of captured good frames; good frames dated beyond the
future bound; several frames in one datagram; correctly signed frames with random field values biased
to edge cases (NaN, inf, zero, negative, type limits); and unsigned random telemetry on the vehicle
link. Each datagram names the genuine fresh frames it holds: the only ones the listen link may pass.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass
from typing import Any

from lavlink.mavlink.dialect import load
from lavlink.mavlink.signing import DEFAULT_MAX_FUTURE_S, TICKS_PER_S, signed_frame, wall_ticks

KEY = bytes(range(32))
WRONG_KEY = bytes(32)
HOME = (47.397742, 8.545594, 488.0)
TARGET = (47.40, 8.70)
#: the messages the bridge acts on (most weight) and a few it only passes by
TARGETED = ("LAV_THREAT", "LAV_TARGET", "ADSB_VEHICLE", "GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT",
            "HEARTBEAT")
BYSTANDERS = ("MISSION_ITEM_INT", "MISSION_COUNT", "STATUSTEXT", "COMMAND_LONG", "LAV_PLAN_STATUS")
VEHICLE_MESSAGES = ("GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT", "HEARTBEAT", "ADSB_VEHICLE",
                    "MISSION_ITEM_INT", "MISSION_COUNT", "MISSION_ACK", "COMMAND_ACK")
#: listen-link sources: the allowed feeds, the vehicle's own ids (spoofed), others
SOURCES = ((1, 1), (250, 190), (251, 190), (1, 195), (255, 190))
RANDOM_SOURCES = 256        # plus this many random (system, component) pairs, drawn once per seed
PEER_PORTS = 64             # local source ports the listen-link datagrams come from
CHECK_EVERY = 64            # datagrams between checks of the bridge's world
_INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
               "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
_FLOATS = (0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e-45, 3.4e38, -3.4e38, 50_000.0, 50_000.1,
           100.0, 100.1, 400.0, 401.0, 20_000.0, 20_001.0)
#: the attacks, in the order of the report; those reaching the core are judged by the world checks
ATTACKS = ("random bytes", "mutated frames", "unsigned frames", "wrong key", "replayed captures",
           "dated ahead", "several frames per datagram", "signed, random values", "vehicle link: random telemetry")
VALUE_ATTACKS = ("signed, random values", "vehicle link: random telemetry")


def field_lengths(cls: Any) -> list[int]:
    """Array lengths of a message class in declaration order (0: a scalar), like its ``fieldtypes``
    (pymavlink keeps ``array_lengths`` in wire order)."""
    return [cls.array_lengths[cls.ordered_fieldnames.index(f)] for f in cls.fieldnames]


@dataclass(frozen=True)
class Datagram:
    """One generated datagram: its bytes, its kind (an :data:`ATTACKS` row), how many frames it was
    built from, the genuine fresh frames it holds (the only ones the listen link may pass), the link
    it goes to and the sender address."""

    data: bytes
    kind: str
    frames: int = 1
    genuine: frozenset[bytes] = frozenset()
    link: str = "listen"
    sender: int = 0             # index into the target's peer ports


class FrameGenerator:
    """Seeded hostile datagrams, one :class:`Datagram` (and one :data:`ATTACKS` kind) at a time."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.mav = load()
        names = set(TARGETED + BYSTANDERS + VEHICLE_MESSAGES)
        self.classes = {name: self.mav.mavlink_map[getattr(self.mav, f"MAVLINK_MSG_ID_{name}")] for name in names}
        self.sources = [*SOURCES, *((self.rng.randint(0, 255), self.rng.randint(0, 255)) for _ in range(RANDOM_SOURCES))]
        self.captured: list[bytes] = []     # good signed frames sent before, for replays
        self.seq = 0
        self.clock = wall_ticks()           # each signed frame is newer than the one before

    # --- field values ---
    def _int(self, kind: str) -> int:
        lo, hi = _INT_RANGES[kind]
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice((lo, hi, 0, 1, hi // 2, lo // 2 if lo else 2))
        if r < 0.5 and kind in ("int32_t",):       # degE7 around the valid range
            return self.rng.randint(-1_810_000_000, 1_810_000_000)
        if r < 0.7 and kind == "uint8_t":
            return self.rng.randint(0, 12)          # enum-ish values: actions, flags, types
        return self.rng.randint(lo, hi)

    def _float(self) -> float:
        r = self.rng.random()
        if r < 0.4:
            return self.rng.choice(_FLOATS)
        if r < 0.7:
            return self.rng.uniform(-1000.0, 1000.0)
        return struct.unpack("<f", self.rng.randbytes(4))[0]

    def _value(self, kind: str, length: int) -> Any:
        if kind == "char":
            return self.rng.randbytes(self.rng.randint(0, length or 1))
        one = self._float if kind in ("float", "double") else (lambda: self._int(kind))
        return [one() for _ in range(length)] if length else one()

    def message(self, names: tuple[str, ...] | None = None) -> Any:
        if names is None:
            names = TARGETED if self.rng.random() < 0.85 else BYSTANDERS
        cls = self.classes[self.rng.choice(names)]
        return cls(*[self._value(k, n) for k, n in zip(cls.fieldtypes, field_lengths(cls))])

    def _source(self) -> tuple[int, int]:
        return self.rng.choice(self.sources) if self.rng.random() < 0.2 else self.rng.choice(SOURCES)

    def _next_timestamp(self) -> int:
        self.clock = max(self.clock + 1, wall_ticks())
        return self.clock

    def frame(self, key: bytes | None, *, timestamp: int | None = None, names: tuple[str, ...] | None = None,
              src: tuple[int, int] | None = None) -> bytes | None:
        """A well-formed frame with random values (None when pack() refuses a value)."""
        self.seq += 1
        try:
            return signed_frame(self.mav, self.message(names), key, src or self._source(), seq=self.seq,
                                timestamp=(self._next_timestamp() if timestamp is None else timestamp) if key else None)
        except (struct.error, TypeError, ValueError, OverflowError):
            return None

    def _good(self) -> bytes | None:
        """A fresh good frame, kept for replays (a lone good frame always passes the signature
        check, so a later copy of it is a replay)."""
        frame = self.frame(KEY)
        if frame is not None:
            if len(self.captured) < 256:
                self.captured.append(frame)
            else:
                self.captured[self.rng.randrange(256)] = frame
        return frame

    def datagram(self) -> Datagram:
        r = self.rng.random()
        sender = self.rng.randrange(PEER_PORTS)
        if r < 0.08:
            return Datagram(self.rng.randbytes(self.rng.randint(0, 300)), "random bytes", sender=sender)
        if r < 0.30:
            signed = self.rng.random() < 0.5
            base = self.frame(KEY if signed else None)
            if base is None:
                return Datagram(self.rng.randbytes(20), "random bytes", sender=sender)
            data = self._mutated(base)
            # appended bytes leave a genuine frame genuine; any other change must stop it
            genuine = frozenset({base}) if signed and data.startswith(base) else frozenset()
            return Datagram(data, "mutated frames", genuine=genuine, sender=sender)
        if r < 0.42:
            frame = self.frame(None)
            return Datagram(frame or b"", "unsigned frames", sender=sender)
        if r < 0.48:
            frame = self.frame(WRONG_KEY)
            return Datagram(frame or b"", "wrong key", sender=sender)
        if r < 0.53 and self.captured:
            return Datagram(self.rng.choice(self.captured), "replayed captures", sender=sender)
        if r < 0.56:
            ahead = wall_ticks() + int((DEFAULT_MAX_FUTURE_S + self.rng.uniform(1.0, 86_400.0)) * TICKS_PER_S)
            return Datagram(self.frame(KEY, timestamp=ahead) or b"", "dated ahead", sender=sender)
        if r < 0.62:
            n = self.rng.randint(2, 6)
            frames: list[bytes] = []
            genuine: set[bytes] = set()
            for _ in range(n):
                signed = self.rng.random() < 0.5
                f = self.frame(KEY if signed else None)
                if f is not None:
                    frames.append(f)
                    genuine |= {f} if signed else set()
            if self.rng.random() < 0.5:
                frames.insert(self.rng.randrange(len(frames) + 1), self.rng.randbytes(self.rng.randint(1, 20)))
            return Datagram(b"".join(frames), "several frames per datagram", n, frozenset(genuine), sender=sender)
        if r < 0.90:
            frame = self._good()
            return Datagram(frame or b"", "signed, random values", genuine=frozenset({frame} if frame else ()),
                            sender=sender)
        frame = self.frame(None, names=VEHICLE_MESSAGES, src=(1, 1) if self.rng.random() < 0.8 else None)
        return Datagram(frame or b"", "vehicle link: random telemetry", link="vehicle")

    def _mutated(self, frame: bytes) -> bytes:
        data = bytearray(frame)
        for _ in range(self.rng.randint(1, 4)):
            op = self.rng.randrange(5)
            if op == 0 and data:
                i = self.rng.randrange(len(data))
                data[i] ^= 1 << self.rng.randrange(8)
            elif op == 1 and data:
                data[self.rng.randrange(len(data))] = self.rng.randrange(256)
            elif op == 2:
                data = data[: self.rng.randint(0, len(data))]
            elif op == 3:
                data += self.rng.randbytes(self.rng.randint(1, 16))
            elif op == 4 and len(data) > 2:   # the length byte: the parser's favourite input
                data[1] = self.rng.randrange(256)
        return bytes(data)
