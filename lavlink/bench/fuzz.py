"""``lavlink bench fuzz``: hostile bytes into the bridge's ingestion path, for a million frames or more.

The target (:class:`FuzzTarget`) is what a datagram on the listen or vehicle link goes through in
the live bridge: the MAVLink 2 parser of the lavlink dialect with the bridge's signature check
(:class:`~lavlink.security.LinkSigning`, allowing unsigned frames so that they get further), then
:class:`~lavlink.bridge.core.BridgeCore` (ingestion, world updates, triggers), with ``poll`` and a
cycle outcome now and then so the replanning decisions see the fuzzed worlds too. After every
message the world is checked: every threat valid (finite, in range, within the limits), the
target and home valid. A **crash** is an exception out of the core or a check that fails
(exceptions inside the parser are what the link catches and counts, so they are counted apart).

Inputs come from three generators, seeded (:class:`FrameGenerator`): random bytes; valid frames
mutated (bit flips, byte overwrites, truncation, splicing, duplicated frames); and well-formed
frames (right length and CRC, optionally signed with the right or a wrong key, or replayed) of the
messages the bridge acts on, with random field values biased to edge cases (NaN, inf, zero,
negative, type limits). The test suite runs a few thousand frames, and drives the same target from
hypothesis; this bench runs ``--minutes`` (default: 10⁶ frames, ``--quick``: 10⁵).

Where atheris is installed (``pip install lavlink[fuzz]``), the bench then runs it too, coverage-
guided over the lavlink code, in a subprocess (``python -m lavlink.bench.fuzz --atheris
-runs=N``): each input is decoded into datagrams, raw or well-formed frames whose message type,
source and field values libFuzzer chooses (:func:`atheris_datagrams`).
"""

from __future__ import annotations

import logging
import math
import os
import random
import re
import struct
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.bridge.config import BridgeConfig, SecurityConfig
from lavlink.bridge.core import BridgeCore, CycleOutcome, PlanState
from lavlink.bridge.ingest import MAX_ALTITUDE_M
from lavlink.bridge.world import ThreatTrack, World
from lavlink.mavlink.dialect import load
from lavlink.progress import StatusLine
from lavlink.security import LinkSigning, SigningConfig, signed_frame, wall_ticks

log = logging.getLogger(__name__)

KEY = bytes(range(32))
WRONG_KEY = bytes(32)
#: the messages the bridge acts on (most weight) and a few it only passes by
TARGETED = ("LAV_THREAT", "LAV_TARGET", "ADSB_VEHICLE", "GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT",
            "HEARTBEAT")
BYSTANDERS = ("MISSION_ITEM_INT", "MISSION_COUNT", "STATUSTEXT", "COMMAND_LONG", "LAV_PLAN_STATUS")
SOURCES = ((1, 1), (250, 190), (251, 190), (1, 195), (255, 190))
POLL_EVERY = 64            # frames between core.poll() calls
_INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
               "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
_FLOATS = (0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e-45, 3.4e38, -3.4e38, 50_000.0, 50_000.1,
           100.0, 100.1, 400.0, 401.0, 20_000.0, 20_001.0)


def field_lengths(cls: Any) -> list[int]:
    """Array lengths of a message class in declaration order (0: a scalar), like its ``fieldtypes``
    (pymavlink keeps ``array_lengths`` in wire order)."""
    return [cls.array_lengths[cls.ordered_fieldnames.index(f)] for f in cls.fieldnames]


class FuzzFailure(AssertionError):
    """An invariant of the world model broke, or the core raised."""


@dataclass
class FuzzStats:
    frames: int = 0
    datagrams: int = 0
    messages: int = 0          # decoded messages that reached the core
    parser_errors: int = 0     # exceptions inside pymavlink (the link catches and counts these)
    bad_data: int = 0          # BAD_DATA: CRC, length, signature
    crashes: int = 0
    invalid_accepted: int = 0
    accepted: Counter[str] = field(default_factory=Counter)
    rejected: Counter[str] = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)


def fuzz_config() -> BridgeConfig:
    """Small limits, so that the fuzzer reaches them; an allow-list, so that it is exercised."""
    base = BridgeConfig()
    return replace(base, threats=replace(base.threats, max_count=8),
                   security=SecurityConfig(sign_listen=False, sources=(250, 1)))


def threat_problem(t: ThreatTrack, config: BridgeConfig) -> str | None:
    """Why ``t`` should never have entered the world (None: it is valid)."""
    lim = config.threats
    values = (t.lat_deg, t.lon_deg, t.radius_m, t.degree, t.vel_north_mps, t.vel_east_mps, t.stamp_s)
    if not all(isinstance(v, float | int) and math.isfinite(v) for v in values):
        return "non-finite field"
    if not (-90 <= t.lat_deg <= 90 and -180 <= t.lon_deg <= 180):
        return "position out of range"
    if t.source not in ("lav", "adsb", "fence"):
        return f"unknown source {t.source}"
    if not 0 < t.radius_m <= lim.max_radius_m:
        return "radius out of range"
    if t.source == "lav" and not 0 < t.degree <= lim.max_degree:
        return "degree out of range"
    if math.hypot(t.vel_north_mps, t.vel_east_mps) > lim.max_speed_mps:
        return "speed out of range"
    sources = config.security.sources
    if t.source == "lav" and sources and int(t.key.split(":")[1]) not in sources:
        return "source not allowed"
    return None


def world_problems(world: World, config: BridgeConfig) -> list[str]:
    problems = [f"threat {t.key}: {p}" for t in world.threats if (p := threat_problem(t, config))]
    if len(world.threats) > config.threats.max_count:
        problems.append(f"{len(world.threats)} threats > max_count {config.threats.max_count}")
    if len({t.key for t in world.threats}) != len(world.threats):
        problems.append("duplicate threat keys")
    tg = world.target
    if tg is not None and not (math.isfinite(tg.lat_deg + tg.lon_deg + tg.alt_m + tg.loiter_radius_m)
                               and 0 < tg.alt_m <= MAX_ALTITUDE_M and 0 < tg.loiter_radius_m
                               <= config.threats.max_radius_m and abs(tg.lat_deg) <= 90 and abs(tg.lon_deg) <= 180):
        problems.append(f"invalid target {tg}")
    h = world.home
    if h is not None and not (math.isfinite(h.lat_deg + h.lon_deg + h.alt_m) and abs(h.lat_deg) <= 90
                              and abs(h.lon_deg) <= 180 and abs(h.alt_m) <= MAX_ALTITUDE_M):
        problems.append(f"invalid home {h}")
    v = world.vehicle
    if v is not None and not math.isfinite(v.lat_deg + v.lon_deg + v.rel_alt_m + v.vel_north_mps + v.vel_east_mps):
        problems.append(f"invalid vehicle state {v}")
    return problems


class FuzzTarget:
    """Datagrams in, through the parser (with the signature check) and the bridge core."""

    def __init__(self, config: BridgeConfig | None = None) -> None:
        self.config = config or fuzz_config()
        self.mav = load()
        self.parser = self.mav.MAVLink(None)
        self.parser.robust_parsing = True        # as every mavutil connection (and so every link) parses
        # the signature check of a signed link, letting unsigned frames through (so they reach the
        # core): signed frames with the right key pass, wrong keys and replays are refused
        self.signing = LinkSigning(SigningConfig(KEY, allow_all_unsigned=True), "fuzz")
        self.signing.attach(self.parser)
        self.core = BridgeCore(self.config)
        self.stats = FuzzStats()
        self.now = 1000.0

    def feed(self, datagram: bytes, frames: int = 1) -> None:
        """One datagram (``frames``: how many frames it was built from, for the count)."""
        s = self.stats
        s.datagrams += 1
        s.frames += frames
        self.now += 0.001
        mav = self.parser
        try:
            msgs = mav.parse_buffer(datagram) or []
        except Exception:          # what MavLink._run catches and counts as unparseable
            s.parser_errors += 1
            msgs = []
        finally:                   # as MavLink._read_datagram: a datagram holds whole frames only
            if mav.buf_len():
                mav.buf, mav.buf_index = bytearray(), 0
                mav.expected_length = self.mav.HEADER_LEN_V1 + 2
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                s.bad_data += 1
                continue
            s.messages += 1
            self._message(msg)
            if s.messages % POLL_EVERY == 0:
                self._poll()

    def _message(self, msg: Any) -> None:
        s = self.stats
        try:
            self.core.on_message(msg, self.now)
        except Exception as exc:
            self._fail(f"core.on_message({msg.get_type()}) raised {exc!r}")
            return
        problems = world_problems(self.core.world, self.config)
        if problems:
            s.invalid_accepted += 1
            self._fail(f"after {msg.get_type()} from {msg.get_srcSystem()}: {problems[0]}")

    def _poll(self) -> None:
        try:
            job = self.core.poll(self.now)
            self.core.housekeeping(self.now)
            if job is not None:            # no planning here: the cycle "fails", as a planner error would
                self.core.on_outcome(CycleOutcome(job=job, state=PlanState.ERROR, note="fuzz"))
        except Exception as exc:
            self._fail(f"core.poll/on_outcome raised {exc!r}")

    def _fail(self, what: str) -> None:
        self.stats.crashes += 1
        if len(self.stats.failures) < 20:
            self.stats.failures.append(what)
            log.error("fuzz: %s", what)

    def finish(self) -> FuzzStats:
        self.stats.accepted = Counter(self.core.ingestor.accepted)
        self.stats.rejected = Counter(self.core.ingestor.rejected)
        return self.stats


class FrameGenerator:
    """Seeded hostile datagrams: (bytes, frames it holds)."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.mav = load()
        self.classes = {name: self.mav.mavlink_map[self.mav.__dict__[f"MAVLINK_MSG_ID_{name}"]]
                        for name in TARGETED + BYSTANDERS}
        self.captured: list[bytes] = []     # signed frames sent before, for replays
        self.seq = 0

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

    def message(self) -> Any:
        names = TARGETED if self.rng.random() < 0.85 else BYSTANDERS
        cls = self.classes[self.rng.choice(names)]
        return cls(*[self._value(k, n) for k, n in zip(cls.fieldtypes, field_lengths(cls))])

    def _source(self) -> tuple[int, int]:
        if self.rng.random() < 0.8:
            return self.rng.choice(SOURCES)
        return self.rng.randint(0, 255), self.rng.randint(0, 255)

    def valid_frame(self) -> bytes:
        """A well-formed frame: random values, right CRC; unsigned, signed, wrong key or a replay."""
        msg = self.message()
        self.seq += 1
        r = self.rng.random()
        key = None if r < 0.6 else (KEY if r < 0.9 else WRONG_KEY)
        try:
            frame = signed_frame(self.mav, msg, key, self._source(), seq=self.seq,
                                 timestamp=wall_ticks() + self.seq if key else None)
        except (struct.error, TypeError, ValueError, OverflowError):   # a value pack() refuses: raw bytes
            return self.rng.randbytes(self.rng.randint(1, 64))
        if key is KEY:
            if len(self.captured) < 256:
                self.captured.append(frame)
            else:
                self.captured[self.rng.randrange(256)] = frame
        return frame

    def datagram(self) -> tuple[bytes, int]:
        r = self.rng.random()
        if r < 0.10:
            return self.rng.randbytes(self.rng.randint(0, 300)), 1
        if r < 0.45:
            return self._mutated(self.valid_frame()), 1
        if r < 0.50 and self.captured:
            return self.rng.choice(self.captured), 1                       # a replay
        if r < 0.58:
            n = self.rng.randint(2, 6)                                     # several frames in one datagram
            frames = [self.valid_frame() for _ in range(n)]
            if self.rng.random() < 0.5:
                frames.insert(self.rng.randrange(n), self.rng.randbytes(self.rng.randint(1, 20)))
            return b"".join(frames), n
        return self.valid_frame(), 1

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


def run_fuzz(frames: int, seed: int = 0, *, seconds: float | None = None, status: StatusLine | None = None) -> FuzzStats:
    """Feed ``frames`` generated frames (or for ``seconds``) into a fresh :class:`FuzzTarget`."""
    target, gen = FuzzTarget(), FrameGenerator(seed)
    started = time.monotonic()
    for i in range(frames):
        data, n = gen.datagram()
        target.feed(data, n)
        if target.stats.frames >= frames:
            break
        if i % 4096 == 0:
            elapsed = time.monotonic() - started
            if seconds is not None and elapsed >= seconds:
                break
            if status is not None:
                status.show(f"[fuzz] {target.stats.frames:9d} frames  {target.stats.messages:9d} messages  "
                            f"crashes {target.stats.crashes}  {elapsed:6.0f} s")
    return target.finish()


# --- atheris (coverage-guided, optional) ------------------------------------------------------------

ATHERIS_REPORT_EVERY = 5000


def atheris_datagrams(data: bytes, mav: Any, classes: list[Any]) -> list[bytes]:
    """Datagrams chosen by libFuzzer's bytes: raw ones, or frames of the bridge's messages with the
    field values, source and signature it picks (so that coverage guides the values past the CRC)."""
    import atheris

    fdp = atheris.FuzzedDataProvider(data)
    out: list[bytes] = []
    for _ in range(16):
        if fdp.remaining_bytes() <= 0:
            break
        mode = fdp.ConsumeIntInRange(0, 3)
        if mode == 0:
            out.append(fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 280)))
            continue
        cls = classes[fdp.ConsumeIntInRange(0, len(classes) - 1)]
        values: list[Any] = []
        for kind, n in zip(cls.fieldtypes, field_lengths(cls)):
            if kind == "char":
                values.append(fdp.ConsumeBytes(n or 1))
                continue
            def one(kind: str = kind) -> Any:
                if kind in ("float", "double"):
                    return fdp.ConsumeFloat()
                return fdp.ConsumeIntInRange(*_INT_RANGES[kind])
            values.append([one() for _ in range(n)] if n else one())
        src = (fdp.ConsumeIntInRange(0, 255), fdp.ConsumeIntInRange(0, 255))
        try:
            frame = signed_frame(mav, cls(*values), KEY if mode == 2 else None, src,
                                 timestamp=wall_ticks() + fdp.ConsumeIntInRange(0, 10**6))
        except (struct.error, TypeError, ValueError, OverflowError):
            continue
        if mode == 3 and frame:            # one byte changed: a near-valid frame
            data2 = bytearray(frame)
            data2[fdp.ConsumeIntInRange(0, len(data2) - 1)] = fdp.ConsumeIntInRange(0, 255)
            frame = bytes(data2)
        out.append(frame)
    return out


def atheris_main(argv: list[str]) -> None:
    """The atheris entry point (runs until libFuzzer stops: pass ``-runs=N`` or ``-max_total_time=S``)."""
    import atheris

    logging.disable(logging.CRITICAL)     # the rejections are counted; millions of log lines are not useful
    target = FuzzTarget()
    # this module (and with it the bridge and the dialect) is already imported: instrument what is
    # loaded, so that coverage of the parser, the checks and the core guides libFuzzer
    atheris.instrument_all()
    mav = target.mav
    classes = [mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{n}")] for n in TARGETED + BYSTANDERS]
    inputs = [0]

    def one_input(data: bytes) -> None:
        for datagram in atheris_datagrams(data, mav, classes):
            target.feed(datagram)
        if target.stats.crashes:
            raise FuzzFailure(target.stats.failures[0])    # libFuzzer saves the input that did it
        inputs[0] += 1
        if inputs[0] % ATHERIS_REPORT_EVERY == 0:
            st = target.stats
            print(f"ATHERIS inputs={inputs[0]} frames={st.frames} messages={st.messages} crashes={st.crashes} "
                  f"invalid={st.invalid_accepted}", file=sys.stderr, flush=True)

    atheris.Setup([sys.argv[0], *argv], one_input)
    atheris.Fuzz()


def run_atheris(runs: int, folder: Any) -> dict[str, Any] | None:
    """Run atheris in a subprocess for ``runs`` inputs; None when atheris is not installed."""
    try:
        import atheris  # noqa: F401
    except ImportError:
        log.info("atheris is not installed: coverage-guided fuzzing skipped (pip install lavlink[fuzz])")
        return None
    folder.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "lavlink.bench.fuzz", "--atheris", f"-runs={runs}",
                           f"-artifact_prefix={folder}{os.sep}"], capture_output=True, text=True, timeout=3600)
    elapsed = time.monotonic() - started
    (folder / "atheris.log").write_text(proc.stderr[-200_000:])
    reports = re.findall(r"ATHERIS inputs=(\d+) frames=(\d+) messages=(\d+) crashes=(\d+) invalid=(\d+)", proc.stderr)
    last = [int(v) for v in reports[-1]] if reports else [0, 0, 0, 0, 0]
    cov = re.findall(r"cov: (\d+) ft: (\d+)", proc.stderr)
    return {"experiment": "fuzz", "seed": "atheris", "inputs": last[0], "frames": last[1], "messages": last[2],
            "crashes": last[3] + (proc.returncode != 0), "invalid_accepted": last[4], "seconds": elapsed,
            "frames_per_s": last[1] / elapsed if elapsed else float("nan"),
            "coverage_edges": int(cov[-1][0]) if cov else None, "exit_code": proc.returncode}


def run(options: BenchOptions) -> list[dict[str, Any]]:
    frames = 100_000 if options.quick else 1_000_000
    seconds = options.minutes * 60 if options.minutes else None
    if seconds is not None:
        frames = 10**12                       # the time decides
    rows = []
    status = StatusLine(every_s=30.0)
    seeds = options.seeds or 1
    for seed in range(seeds):
        started = time.monotonic()
        s = run_fuzz(frames // seeds if seconds is None else frames, seed,
                     seconds=seconds / seeds if seconds else None, status=status)
        elapsed = time.monotonic() - started
        rows.append({"experiment": "fuzz", "seed": seed, "frames": s.frames, "datagrams": s.datagrams,
                     "messages": s.messages, "parser_errors": s.parser_errors, "bad_data": s.bad_data,
                     "accepted": sum(s.accepted.values()), "rejected": sum(s.rejected.values()),
                     "crashes": s.crashes, "invalid_accepted": s.invalid_accepted, "seconds": elapsed,
                     "frames_per_s": s.frames / elapsed if elapsed else float("nan"),
                     "accepted_by_type": dict(s.accepted), "rejected_by_reason": dict(s.rejected),
                     "failures": s.failures})
    status.close()
    guided = run_atheris(20_000 if options.quick else 200_000, options.out / "atheris")
    if guided is not None:
        rows.append(guided)
    columns = ["seed", "frames", "inputs", "datagrams", "messages", "bad_data", "parser_errors", "accepted", "rejected",
               "crashes", "invalid_accepted", "coverage_edges", "seconds", "frames_per_s"]
    md = ("## fuzz: hostile datagrams into the parser, the signature check and the bridge core\n\n"
          + markdown_table(rows, columns) + "\n\nrejections by reason (all seeds): "
          + ", ".join(f"{k} {v}" for k, v in sum((Counter(r.get("rejected_by_reason", {})) for r in rows), Counter())
                      .most_common()) + "\n")
    for r in rows:
        for f in r.get("failures", []):
            md += f"\n- seed {r['seed']}: {f}"
    print(md)
    write_results(options.out, rows, md)
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--atheris":
        atheris_main(sys.argv[2:])
    else:
        print("usage: python -m lavlink.bench.fuzz --atheris [libFuzzer options]; "
              "or lavlink bench fuzz", file=sys.stderr)
        sys.exit(2)
