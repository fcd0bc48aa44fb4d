"""``lavlink bench fuzz``: hostile datagrams into the live bridge, through the path real ones take.

The target (:class:`FuzzTarget`) is a real :class:`~lavlink.bridge.bridge.Bridge` in this process,
running with the **default configuration** (signed listen link: unsigned frames are rejected) plus
a key, an allow-list of sources and a small threat limit, its threads started, its vehicle link
talking to the SITL vehicle over UDP. Each datagram goes into a link's own reader path
(:meth:`MavLink.receive <lavlink.mavlink.link.MavLink.receive>`: the parser of the lavlink dialect,
the signature check with its replay, future and new-stream rules, the answered-peer table, the
addressing filter), then into the bridge's listen filter (frames with the vehicle's ids dropped,
the per-source token bucket), its inbox, the world thread (ingestion, world updates, triggers) and,
for the jobs the world thread posts, the mission thread: a share of the fuzzed worlds is really
planned and uploaded to the SITL (superseded jobs are skipped, as live). Most datagrams go to the
listen link (from 64 local source ports the harness owns); a tenth go to the vehicle link, as
spoofed unsigned telemetry would.

Checked throughout: no frame that is not a genuine, fresh, correctly signed frame of its datagram
gets past the listen link (**accepted wrongly**); every threat, the target, home and the vehicle
state in the bridge's world stay valid (finite, in range, within the limits; sampled every 64
datagrams and at the end); the link answers no address that never sent a good signed frame; no
exception is logged by the bridge's threads or escapes the reader path (**crashes**). A planner
timeout under the load is reported, not counted as a crash.

Inputs come from seeded generators (:class:`FrameGenerator`), one kind per datagram (the rows of
the README's table): random bytes; valid frames mutated (bit flips, byte overwrites, truncation,
appended bytes, the length byte); well-formed unsigned frames; frames signed with a wrong key;
replays of captured good frames; good frames dated beyond the future bound; several frames in one
datagram; correctly signed frames with random field values biased to edge cases (NaN, inf, zero,
negative, type limits); and unsigned random telemetry on the vehicle link. The test suite runs a
few thousand datagrams and drives the same target from hypothesis; the bench runs ``--minutes``
(default: 10⁶ frames, ``--quick``: 10⁵).

Where atheris is installed (``pip install lavlink[fuzz]``), the bench then runs it too, coverage-
guided over the lavlink code, in a subprocess (``python -m lavlink.bench.fuzz --atheris
-runs=N``): each input is decoded into listen-link datagrams, raw or well-formed frames whose
message type, source and field values libFuzzer chooses (:func:`atheris_datagrams`).
"""

from __future__ import annotations

import logging
import math
import os
import re
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.fuzz_frames import (ATTACKS, BYSTANDERS, CHECK_EVERY, HOME, KEY, PEER_PORTS, TARGET,
                                       TARGETED, VALUE_ATTACKS, Datagram, FrameGenerator, _INT_RANGES,
                                       field_lengths)
from lavlink.bench.report import markdown_table, write_results
from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, SecurityConfig, TargetConfig
from lavlink.bridge.ingest import MAX_ALTITUDE_M
from lavlink.bridge.world import ThreatTrack, World
from lavlink.mavlink.dialect import load
from lavlink.mavlink.link import MavLink
from lavlink.foundations.progress import StatusLine
from lavlink.mavlink.signing import signed_frame, wall_ticks

log = logging.getLogger(__name__)


class FuzzFailure(AssertionError):
    """An invariant of the world model broke, or the bridge raised."""


@dataclass
class AttackStats:
    """One kind of hostile datagram: frames tried, stopped at the link, handed to the bridge, and
    frames that got past the link without being genuine (must be 0)."""

    tried: int = 0
    stopped: int = 0
    delivered: int = 0
    accepted_wrongly: int = 0


@dataclass
class FuzzStats:
    frames: int = 0
    datagrams: int = 0
    delivered: int = 0         # frames the links handed to the bridge (its filters and inbox next)
    bad_data: int = 0          # BAD_DATA and unparseable input at the links
    crashes: int = 0
    invalid_accepted: int = 0
    answered_wrongly: int = 0  # answered addresses that never sent a good signed frame
    attacks: dict[str, AttackStats] = field(default_factory=lambda: {k: AttackStats() for k in ATTACKS})
    accepted: Counter[str] = field(default_factory=Counter)     # by the ingestion, per message type
    rejected: Counter[str] = field(default_factory=Counter)     # by the ingestion, per reason
    dropped: dict[str, int] = field(default_factory=dict)       # by the bridge's filters, per reason
    signing: dict[str, int] = field(default_factory=dict)       # the listen link's signature check
    cycles: int = 0            # planning cycles the mission thread ran on fuzzed worlds
    outcomes: Counter[str] = field(default_factory=Counter)
    planner_timeouts: int = 0
    failures: list[str] = field(default_factory=list)


def fuzz_config(key_file: str = "", state_dir: str = "") -> BridgeConfig:
    """The default configuration (signed listen link) with small limits, so that the fuzzer reaches
    them, an allow-list, so that it is exercised, and a quick planner, so that many jobs are planned."""
    base = BridgeConfig()
    return replace(base, threats=replace(base.threats, max_count=8),
                   planner=replace(base.planner, n=10, evaluations=1200),
                   security=SecurityConfig(key_file=key_file, state_dir=state_dir, sources=(250, 1)))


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


class _Crashes(logging.Handler):
    """Counts what the bridge's threads log with a traceback (a world input or a cycle that raised)."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.records: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.exc_info:
            self.records.append(f"{record.name}: {record.getMessage()} ({record.exc_info[1]!r})")


class FuzzTarget:
    """The live bridge (default configuration, a key, threads running) next to the SITL vehicle;
    :meth:`feed` puts one datagram into a link's reader path. Use as a context manager."""

    def __init__(self, folder: Path | None = None, config: BridgeConfig | None = None) -> None:
        from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

        self._tmp = tempfile.TemporaryDirectory(prefix="lavlink-fuzz-") if folder is None else None
        self.folder = Path(self._tmp.name) if self._tmp is not None else Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        key_file = self.folder / "fuzz.key"
        key_file.unlink(missing_ok=True)
        fd = os.open(key_file, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)   # KEY: the generator signs with it
        os.write(fd, KEY)
        os.close(fd)
        for old in self.folder.glob("fuzz.key.*.signing.json"):
            old.unlink()             # a fresh signing state: the generator's timestamps start now
        base = config if config is not None else fuzz_config()
        self.config = replace(base, security=replace(base.security, key_file=str(key_file), state_dir=str(self.folder)))
        self.mav = load()
        self.stats = FuzzStats()
        self._crashes = _Crashes()
        self._logged = 0
        logging.getLogger("lavlink").addHandler(self._crashes)
        self.vehicle = SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)).start()
        self.bridge = Bridge(self.config, self.vehicle.url, "udpin:127.0.0.1:0",
                             target=TargetConfig(*TARGET)).start()
        # the listen-link senders: ports of ours, so that whatever the bridge answers stays here
        self._peers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(PEER_PORTS)]
        for s in self._peers:
            s.bind(("127.0.0.1", 0))
        self.addresses = [s.getsockname() for s in self._peers]
        self._vouched: set[tuple[str, int]] = set()
        self._vehicle_address = ("127.0.0.1", self.vehicle.port)
        self._closed = False

    def __enter__(self) -> FuzzTarget:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- feeding -----------------------------------------------------------------------------------

    def feed(self, dg: Datagram) -> None:
        s = self.stats
        s.datagrams += 1
        s.frames += dg.frames
        attack = s.attacks.setdefault(dg.kind, AttackStats())
        attack.tried += dg.frames
        link: MavLink = self.bridge.listen_link if dg.link == "listen" else self.bridge.vehicle_link
        sender = self.addresses[dg.sender % PEER_PORTS] if dg.link == "listen" else self._vehicle_address
        bad = link.bad
        try:
            delivered = link.receive(dg.data, sender)
        except Exception as exc:          # the reader path must never raise: the link would die
            self._fail(f"{dg.link} link: receive({dg.kind}) raised {exc!r}")
            delivered = []
        s.bad_data += link.bad - bad
        s.delivered += len(delivered)
        attack.delivered += len(delivered)
        attack.stopped += max(dg.frames - len(delivered), 0)
        if dg.link == "listen":
            wrong = [m for m in delivered if bytes(m.get_msgbuf()) not in dg.genuine]
            if wrong:
                attack.accepted_wrongly += len(wrong)
                self._fail(f"listen link passed a {wrong[0].get_type()} from a {dg.kind!r} datagram: "
                           f"{bytes(dg.data).hex()[:200]}", crash=False)
            if len(wrong) < len(delivered):
                self._vouched.add(sender)
        if s.datagrams % CHECK_EVERY == 0:
            self.check()

    def check(self) -> None:
        """The bridge's current world must be valid; no thread may have logged an exception."""
        problems = world_problems(self.bridge.world, self.config)
        if problems:
            self.stats.invalid_accepted += 1
            self._fail(f"invalid world: {problems[0]}", crash=False)
        while self._logged < len(self._crashes.records):
            self._fail(self._crashes.records[self._logged])
            self._logged += 1

    def _fail(self, what: str, crash: bool = True) -> None:
        if crash:
            self.stats.crashes += 1
        if len(self.stats.failures) < 20:
            self.stats.failures.append(what)
            log.error("fuzz: %s", what)

    # --- the end -----------------------------------------------------------------------------------

    def settle(self, timeout_s: float = 10.0) -> None:
        """Wait (bounded) until the world thread has taken in what was fed, then until the cycles it
        started on the fuzzed worlds have ended (a planner or an upload may still be running)."""
        if not self.bridge.sync(timeout_s):
            self._fail(f"the world thread did not take in the fed frames within {timeout_s:g} s", crash=False)
        elif not self.bridge.sync(timeout_s, cycles=True):
            log.warning("fuzz: planning cycles still running or due %g s after the last frame", timeout_s)

    def finish(self) -> FuzzStats:
        """Settle, check a last time, collect the counters (the target keeps running)."""
        self.settle()
        self.check()
        s = self.stats
        snap = self.bridge.snapshot()
        s.rejected = Counter(snap.rejected)
        s.dropped = dict(snap.dropped)
        s.accepted = Counter(dict(self.bridge.ingestor.accepted))
        sig = snap.signing.get("listen")
        s.signing = {} if sig is None else {k: getattr(sig, k) for k in ("good", "unsigned_rejected", "wrong_key",
                                                                      "replayed", "future")}
        s.cycles = snap.cycles
        s.outcomes = Counter(_state_name(o.state) for o in snap.outcomes)
        s.planner_timeouts = getattr(snap, "planner_timeouts", 0)
        s.answered_wrongly = len(self.bridge.listen_link.answered - self._vouched)
        if s.answered_wrongly:
            self._fail(f"the listen link answers {s.answered_wrongly} address(es) that never sent a good frame")
        return s

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        logging.getLogger("lavlink").removeHandler(self._crashes)
        try:
            self.bridge.stop()
        finally:
            self.vehicle.stop()
            for s in self._peers:
                s.close()
            if self._tmp is not None:
                self._tmp.cleanup()


def _state_name(state: Any) -> str:
    name = getattr(state, "name", None)           # an enum
    if isinstance(name, str):
        return name
    from lavlink.bridge.bridge import PlanState
    return str(PlanState.name(state))


def run_fuzz(frames: int, seed: int = 0, *, seconds: float | None = None, status: StatusLine | None = None,
             folder: Path | None = None, config: BridgeConfig | None = None) -> FuzzStats:
    """Feed ``frames`` generated frames (or for ``seconds``) into a fresh :class:`FuzzTarget`
    (``config``: instead of :func:`fuzz_config`; its key and state settings are the target's)."""
    gen = FrameGenerator(seed)
    with FuzzTarget(folder, config) as target:
        started = time.monotonic()
        for i in range(frames):
            target.feed(gen.datagram())
            if target.stats.frames >= frames:
                break
            if i % 4096 == 0:
                elapsed = time.monotonic() - started
                if seconds is not None and elapsed >= seconds:
                    break
                if status is not None:
                    st = target.stats
                    status.show(f"[fuzz] {st.frames:9d} frames  {st.delivered:9d} delivered  "
                                f"crashes {st.crashes}  {elapsed:6.0f} s")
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

    logging.disable(logging.WARNING)      # rejections are counted; millions of log lines are not useful
    target = FuzzTarget()
    # this module (and with it the bridge and the dialect) is already imported: instrument what is
    # loaded, so that coverage of the parser, the checks and the core guides libFuzzer
    atheris.instrument_all()
    mav = target.mav
    classes = [mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{n}")] for n in TARGETED + BYSTANDERS]
    inputs = [0]

    def one_input(data: bytes) -> None:
        for k, datagram in enumerate(atheris_datagrams(data, mav, classes)):
            # libFuzzer's frames are signed with the key at its own timestamps: genuine when they pass
            target.feed(Datagram(datagram, "atheris", genuine=frozenset({datagram}), sender=k))
        if target.stats.crashes or target.stats.invalid_accepted:
            raise FuzzFailure(target.stats.failures[0])    # libFuzzer saves the input that did it
        inputs[0] += 1
        if inputs[0] % ATHERIS_REPORT_EVERY == 0:
            st = target.stats
            print(f"ATHERIS inputs={inputs[0]} frames={st.frames} messages={st.delivered} crashes={st.crashes} "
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
    attacks: list[dict[str, Any]] = []
    status = StatusLine(every_s=30.0)
    seeds = options.seeds or 1
    for seed in range(seeds):
        started = time.monotonic()
        s = run_fuzz(frames // seeds if seconds is None else frames, seed,
                     seconds=seconds / seeds if seconds else None, status=status)
        elapsed = time.monotonic() - started
        rows.append({"experiment": "fuzz", "seed": seed, "frames": s.frames, "datagrams": s.datagrams,
                     "delivered": s.delivered, "bad_data": s.bad_data,
                     "core_accepted": sum(s.accepted.values()), "core_rejected": sum(s.rejected.values()),
                     "dropped_by_filters": sum(s.dropped.values()), "cycles": s.cycles,
                     "crashes": s.crashes, "invalid_accepted": s.invalid_accepted,
                     "answered_wrongly": s.answered_wrongly, "seconds": elapsed,
                     "frames_per_s": s.frames / elapsed if elapsed else float("nan"),
                     "accepted_by_type": dict(s.accepted), "rejected_by_reason": dict(s.rejected),
                     "dropped_by_reason": s.dropped, "signing": s.signing, "outcomes": dict(s.outcomes),
                     "failures": s.failures})
        for kind, a in s.attacks.items():
            if a.tried:
                attacks.append({"seed": seed, "attack": kind, "tried": a.tried, "stopped_at_link": a.stopped,
                                "delivered": a.delivered,
                                "accepted_wrongly": s.invalid_accepted if kind in VALUE_ATTACKS else a.accepted_wrongly})
    status.close()
    guided = run_atheris(20_000 if options.quick else 200_000, options.out / "atheris")
    if guided is not None:
        rows.append(guided)
    columns = ["seed", "frames", "inputs", "datagrams", "delivered", "bad_data", "core_accepted", "core_rejected",
               "dropped_by_filters", "cycles", "crashes", "invalid_accepted", "answered_wrongly", "coverage_edges",
               "seconds", "frames_per_s"]
    def total(key: str) -> Counter[str]:
        return sum((Counter(r.get(key, {})) for r in rows), Counter())
    md = ("## fuzz: hostile datagrams into the live bridge (default configuration, signed listen link)\n\n"
          + markdown_table(rows, columns)
          + "\n\n### by attack (accepted wrongly: frames past the listen link that were not genuine; for the "
            "value attacks, invalid states found in the bridge's world)\n\n"
          + markdown_table(attacks, ["seed", "attack", "tried", "stopped_at_link", "delivered", "accepted_wrongly"])
          + "\n\nlisten-link signature check: " + ", ".join(f"{k} {v}" for k, v in total("signing").items())
          + "\n\ndropped by the bridge's filters: " + ", ".join(f"{k} {v}" for k, v in
                                                                total("dropped_by_reason").most_common())
          + "\n\nrejected by the ingestion: " + ", ".join(f"{k} {v}" for k, v in total("rejected_by_reason").most_common())
          + "\n\nplanning cycles on fuzzed worlds, by outcome: " + ", ".join(f"{k} {v}" for k, v in
                                                                           total("outcomes").most_common()) + "\n")
    for r in rows:
        for f in r.get("failures", []):
            md += f"\n- seed {r['seed']}: {f}"
    print(md)
    write_results(options.out, [*rows, *({"experiment": "fuzz-attack", **a} for a in attacks)], md)
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--atheris":
        atheris_main(sys.argv[2:])
    else:
        print("usage: python -m lavlink.bench.fuzz --atheris [libFuzzer options]; "
              "or lavlink bench fuzz", file=sys.stderr)
        sys.exit(2)
