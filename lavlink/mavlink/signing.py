"""MAVLink 2 signing for lavlink's links: keys on disk, the signing state across crashes, a strict check.

- **Keys**: 32 random bytes in a file of mode 0600 (``lavlink keygen FILE``). :func:`load_key` also
  reads the 64-hex-digit form, and refuses files other users can read.
- **Checking**: :class:`LinkSigning` replaces pymavlink's per-frame ``check_signature`` on one
  connection. pymavlink records a stream's timestamp *before* it verifies the signature (one forged
  frame with a future timestamp would make every genuine frame of that stream look like a replay),
  moves its own clock to the newest timestamp any peer sent, and keeps everything in memory only.
  Here, in this order: the signature is verified; a timestamp more than ``max_future_s`` (default
  60 s) ahead of the local wall clock is rejected (``future``); a timestamp not newer than the
  stream's last one is a replay, and so is a stream we never saw that starts more than a minute
  before the local wall clock. A stream is (link id, system, component). The bridge's own signing
  clock follows the local wall clock (plus one per frame sent) and is **never** moved by a peer's
  timestamp, so one frame dated a day ahead can neither lock out new senders nor be saved.
- **No replay window across a crash: persist before acting.** Before a frame whose timestamp passes
  its stream's *reservation* is handed on, the reservation is moved to that timestamp plus
  ``save_interval_s`` (default 5 s) and the state file is written (atomically, fsynced). Every frame
  acted on therefore has a timestamp at or below what is on disk, whenever the process dies
  (``kill -9`` included), and a restarted link rejects each of them as a replay. The file is
  written about once per ``save_interval_s`` per active stream, not once per frame. The price: after
  a crash a genuine sender is refused (counted as replayed) until its clock passes the reservation,
  at most ``save_interval_s`` after the last write before the crash. A clean close writes the exact
  last timestamps, so an orderly restart refuses nothing. Our own outgoing timestamp is reserved
  the same way, so a restarted link never re-uses one. (The alternative, requiring on restart that
  each stream exceed its saved value plus the save interval, trusts every sender to advance at
  wall-clock pace; the reservation makes no such assumption.) If the file cannot be written the
  frame is still accepted (refusing every frame because a disk is full would cut the ground station
  off), the failure is logged and counted (``state_write_failures``): only a crash while the disk is
  broken reopens a window.
- **Loading** a state file drops (and logs) stream timestamps and an outgoing timestamp further
  ahead of the wall clock than ``max_future_s``: they can only come from a faulty clock or from
  versions before this check, and kept they would lock the sender out until that date.
- **One process per state file**: the link holds an advisory lock (``STATE.lock``) while it runs; a
  second bridge with the same key and state directory refuses to start, and
  :func:`reset_streams` (``lavlink signing reset``) refuses while a bridge runs.
- **Resetting a stream** (a sender whose clock was far ahead, a GCS re-flashed with a lower clock):
  ``lavlink signing show --config bridge.toml`` lists the streams and ``lavlink signing reset
  --config bridge.toml --system N [--component C] [--link listen|vehicle]`` (or ``--all``) forgets
  them, with the bridge stopped. The forgotten stream is then treated as new: frames from more than
  a minute before the wall clock are still refused.
"""

from __future__ import annotations

import fcntl
import hmac
import json
import logging
import os
import secrets
import stat
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from hashlib import sha256
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAVLINK_SIGNATURE_BLOCK_LEN

log = logging.getLogger(__name__)

KEY_BYTES = 32
SIGNING_EPOCH_S = 1420070400          # MAVLink signing timestamps count from 2015-01-01 ...
TICKS_PER_S = 100_000                 # ... in units of 10 microseconds
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S   # a stream we never saw may start at most 1 min in the past
MAX_STREAMS = 4096                    # streams remembered (only frames with a valid signature add one)
DEFAULT_MAX_FUTURE_S = 60.0           # a frame dated further ahead of our wall clock is refused
DEFAULT_RESERVE_S = 5.0               # each state write reserves this much of a stream's time ahead
_FAILURE_LOG_EVERY_S = 30.0           # a failing state write is logged at most this often

Stream = tuple[int, int, int]         # (link id, system, component)


class SigningKeyError(ValueError):
    """A key file is missing, malformed or readable by others."""


class SigningStateError(RuntimeError):
    """A signing state file is in use by another process, or unreadable where it must be read."""


def wall_ticks(now_s: float | None = None) -> int:
    """The signing timestamp of the wall clock (10 us units since 2015-01-01)."""
    now = time.time() if now_s is None else now_s
    return int(max(now - SIGNING_EPOCH_S, 0.0) * TICKS_PER_S)


def write_key(path: Path | str, key: bytes, *, force: bool = False) -> None:
    """Write ``key`` to ``path`` with mode 0600, refusing an existing file unless ``force`` (then
    written beside it and renamed, so a failure half-way leaves the old key intact)."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key has {KEY_BYTES} bytes")
    path = Path(path)
    target = path.with_name(f".{path.name}.{os.getpid()}.tmp") if force else path
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)   # FileExistsError if present
    try:
        os.write(fd, key)
    finally:
        os.close(fd)
    if force:
        os.replace(target, path)
    os.chmod(path, 0o600)   # the umask may have narrowed it; make it exactly owner read/write


def generate_key(path: Path | str, *, force: bool = False) -> bytes:
    """Write a new random key to ``path`` (as :func:`write_key`) and return it."""
    key = secrets.token_bytes(KEY_BYTES)
    write_key(path, key, force=force)
    return key


def load_key(path: Path | str) -> bytes:
    """The 32-byte key in ``path`` (raw bytes, or 64 hex digits and an optional newline)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot read the signing key: {exc.strerror or exc}") from exc
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(f"{path}: the signing key is accessible by other users "
                              f"(mode {stat.S_IMODE(mode):o}); chmod 600 it")
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(f"{path}: expected {KEY_BYTES} bytes (lavlink keygen FILE), got {len(data)}")


def state_file_for(key_file: Path | str, which: str, state_dir: Path | str = "") -> Path:
    """Where link ``which`` ("listen" or "vehicle") of a bridge keeps its signing state: in
    ``state_dir``, or beside the key file when that is empty."""
    key = Path(key_file).expanduser()
    folder = Path(state_dir).expanduser() if state_dir else key.parent
    return folder / f"{key.name}.{which}.signing.json"


@dataclass(frozen=True)
class SigningConfig:
    """How one link signs and checks. ``key`` never appears in a repr."""

    key: bytes = field(repr=False)
    sign_outgoing: bool = True
    allow_unsigned_ids: frozenset[int] = frozenset()   # message ids accepted without a signature
    allow_all_unsigned: bool = False                   # migration/testing only: accept any unsigned frame
    state_file: Path | None = None                     # where the timestamps persist (None: memory only)
    link_id: int = 1
    save_interval_s: float = DEFAULT_RESERVE_S         # the reservation of each state write (see above)
    max_future_s: float = DEFAULT_MAX_FUTURE_S         # how far ahead of our clock a timestamp may be

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise ValueError(f"a signing key has {KEY_BYTES} bytes, not {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be 0..255")
        if not self.save_interval_s > 0:
            raise ValueError(f"save_interval_s must be > 0, not {self.save_interval_s}")
        if not self.max_future_s > 0:
            raise ValueError(f"max_future_s must be > 0, not {self.max_future_s}")


@dataclass(frozen=True)
class SigningStats:
    """What the signature check did on one link since it started."""

    good: int = 0
    unsigned_allowed: int = 0
    unsigned_rejected: int = 0
    wrong_key: int = 0
    replayed: int = 0
    future: int = 0                  # correctly signed, but dated beyond max_future_s
    state_writes: int = 0
    state_write_failures: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned_rejected + self.wrong_key + self.replayed + self.future


@dataclass(frozen=True)
class SigningState:
    """What persists across restarts: our next timestamp and the last timestamp of each stream
    (reservations while a link runs, exact values after a clean close)."""

    timestamp: int = 0
    streams: dict[Stream, int] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"timestamp": self.timestamp,
                           "streams": [[*k, v] for k, v in sorted(self.streams.items())]})

    @classmethod
    def load(cls, path: Path) -> SigningState:
        """The state in ``path`` (empty when the file does not exist); raises SigningStateError."""
        if not path.exists():
            return cls()
        try:
            data = json.loads(path.read_text())
            streams = {(int(a), int(b), int(c)): int(ts) for a, b, c, ts in data.get("streams", [])}
            return cls(int(data["timestamp"]), streams)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SigningStateError(f"{path}: signing state unreadable ({exc})") from exc

    @classmethod
    def read(cls, path: Path | None) -> SigningState:
        """Like :meth:`load`, but a damaged file gives an empty state (logged): it must not stop the
        link, and the new-stream window and the future bound still refuse old and far-ahead frames."""
        if path is None:
            return cls()
        try:
            return cls.load(path)
        except SigningStateError as exc:
            log.warning("%s: starting from the wall clock", exc)
            return cls()

    def write(self, path: Path) -> None:
        """Atomically (a crash leaves the old state or the new one) and durably (fsynced)."""
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, self.to_json().encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        try:                            # the rename itself survives a power cut once the folder is synced
            dir_fd = os.open(path.parent, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(dir_fd)
        except OSError:
            pass
        finally:
            os.close(dir_fd)


class StateLock:
    """An advisory lock on ``STATE.lock``: one running link per signing state file."""

    def __init__(self, path: Path) -> None:
        self.path = path.with_name(path.name + ".lock")
        self._fd: int | None = None

    def acquire(self) -> StateLock:
        """Take the lock or raise :class:`SigningStateError` (another process holds it)."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as exc:
            # no crash protection without a writable state: refuse at start rather than run unprotected
            raise SigningStateError(f"{self.path.parent}: cannot keep the signing state there "
                                    f"({exc.strerror or exc}); security.state_dir must be a writable folder") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise SigningStateError(f"{self.path.with_suffix('')}: the signing state is in use by another "
                                    "running link (a second bridge with the same key and state_dir?)") from None
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)          # closing the descriptor drops the lock
            self._fd = None

    def __enter__(self) -> StateLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def reset_streams(path: Path, match: Callable[[Stream], bool], *, outgoing: bool = False) -> tuple[Stream, ...]:
    """Forget the streams of state file ``path`` for which ``match`` holds (and our own outgoing
    timestamp too when ``outgoing``); the streams removed. Refuses (SigningStateError) while a link
    holds the file: it would write its own state back."""
    with StateLock(path):
        state = SigningState.load(path)
        removed = tuple(s for s in sorted(state.streams) if match(s))
        kept = {s: ts for s, ts in state.streams.items() if s not in removed}
        SigningState(0 if outgoing else state.timestamp, kept).write(path)
    return removed


def stream_filter(link_id: int | None = None, system: int | None = None,
                  component: int | None = None) -> Callable[[Stream], bool]:
    """A :func:`reset_streams` predicate; None matches anything."""
    def match(stream: Stream) -> bool:
        return all(want is None or got == want for want, got in zip((link_id, system, component), stream))
    return match


class LinkSigning:
    """Signing on one pymavlink connection: attach once, then the connection's parser calls us.

    Thread-safety: the parser runs on the link's reader thread and packing on senders' threads;
    :class:`~lavlink.mavlink.link.MavLink` serialises both under its send lock, and so must any
    other caller. State writes happen under that lock too (before the frame is handed on).
    """

    def __init__(self, config: SigningConfig, name: str = "link", clock: Callable[[], float] = time.time) -> None:
        self.config = config
        self.name = name
        self._clock = clock                  # the wall clock (tests move it); never a peer's
        self._mav: Any = None
        self._counts = {f: 0 for f in SigningStats.__dataclass_fields__}
        self._signed_failed = False
        self._future_ticks = int(config.max_future_s * TICKS_PER_S)
        self._reserve_ticks = int(config.save_interval_s * TICKS_PER_S)
        self._reserved: dict[Stream, int] = {}   # per stream: the timestamp on disk (>= every accepted one)
        self._out_reserved = 0                   # our own: every timestamp we used is below this
        self._lock = StateLock(config.state_file) if config.state_file is not None else None
        self._failure_logged = -float("inf")

    def _now_ticks(self) -> int:
        return wall_ticks(self._clock())

    def attach(self, mav: Any) -> None:
        """Configure pymavlink ``MAVLink`` object ``mav`` (``conn.mav``) to sign and check.
        Raises :class:`SigningStateError` when another running link holds the state file."""
        cfg = self.config
        if self._lock is not None:
            self._lock.acquire()
        state = SigningState.read(cfg.state_file)
        now = self._now_ticks()
        limit = now + self._future_ticks
        ahead = sorted(s for s, ts in state.streams.items() if ts > limit)
        if ahead:
            log.warning("%s: %s: forgetting %d stream(s) dated more than %.0f s ahead of this clock "
                        "(a faulty peer clock, or a state saved before that bound existed): %s", self.name,
                        cfg.state_file, len(ahead), cfg.max_future_s, ", ".join(map(str, ahead[:8])))
        streams = {s: ts for s, ts in state.streams.items() if ts <= limit}
        out = state.timestamp
        if out > limit:
            log.warning("%s: %s: our saved signing clock is %.0f s ahead of the wall clock; restarting it from "
                        "the wall clock (peers that remember the later value must reset this stream)",
                        self.name, cfg.state_file, (out - now) / TICKS_PER_S)
            out = 0
        signing = mav.signing
        signing.secret_key = cfg.key
        signing.sign_outgoing = cfg.sign_outgoing
        signing.link_id = cfg.link_id
        signing.timestamp = max(now, out + 1)         # never re-use a timestamp we may have sent
        signing.stream_timestamps = dict(streams)
        signing.allow_unsigned_callback = self._allow_unsigned
        mav.check_signature = self._check_signature   # an instance attribute shadows the method
        self._mav = mav
        self._reserved = dict(streams)
        self._out_reserved = out

    def close(self, *, save: bool = True) -> None:
        """Write the exact state (nothing more is accepted after this; ``save=False``: a link that
        never ran) and release the state file."""
        try:
            if save and self._mav is not None and self.config.state_file is not None:
                self._write(self.state())
        finally:
            if self._lock is not None:
                self._lock.release()

    # --- called by the parser (under the link's send lock) ------------------------------------------

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        signing = self._mav.signing
        digest = sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return self._failed("wrong_key")
        link_id = msgbuf[-MAVLINK_SIGNATURE_BLOCK_LEN]
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        now = self._now_ticks()
        if timestamp > now + self._future_ticks:
            return self._failed("future")        # a peer's clock far ahead: never let it set ours
        stream = (link_id, src_system, src_component)
        streams = signing.stream_timestamps
        last = streams.get(stream)
        if last is not None and timestamp <= last:
            return self._failed("replayed")
        if last is None and timestamp + NEW_STREAM_WINDOW_TICKS < now:
            return self._failed("replayed")      # an unknown stream starting in the past: an old capture
        if last is None and len(streams) >= MAX_STREAMS:
            self._prune(streams)
        streams[stream] = timestamp
        if timestamp > self._reserved.get(stream, -1):
            # persist before acting: the parser hands this frame on only after we return
            self._reserved[stream] = timestamp + self._reserve_ticks
            self._persist()
        self._counts["good"] += 1
        return True

    def _failed(self, why: str) -> bool:
        self._counts[why] += 1
        self._signed_failed = True      # tells _allow_unsigned, called next for this frame, to refuse
        return False

    def _allow_unsigned(self, mav: Any, msg_id: int) -> bool:
        if self._signed_failed:         # a signed frame that failed the check: never let it through
            self._signed_failed = False
            return False
        cfg = self.config
        if cfg.allow_all_unsigned or msg_id in cfg.allow_unsigned_ids:
            self._counts["unsigned_allowed"] += 1
            return True
        self._counts["unsigned_rejected"] += 1
        return False

    def _prune(self, streams: dict[Stream, int]) -> None:
        # forget the quietest half; the new-stream window still refuses their old frames
        for key, _ in sorted(streams.items(), key=lambda kv: kv[1])[: len(streams) // 2]:
            del streams[key]
            self._reserved.pop(key, None)

    # --- called by the link (under its send lock) ---------------------------------------------------

    def before_send(self) -> None:
        """Keep our timestamp at least the wall clock (as MAVLink asks of systems with a clock), so a
        peer that restarts does not take our stream for an old capture; reserve ahead on disk so a
        restarted link never re-uses one."""
        signing = self._mav.signing
        signing.timestamp = max(signing.timestamp, self._now_ticks())
        if signing.timestamp >= self._out_reserved:
            self._out_reserved = signing.timestamp + self._reserve_ticks
            self._persist()

    def stats(self) -> SigningStats:
        return SigningStats(**self._counts)

    def state(self) -> SigningState:
        """The exact state: our next timestamp and each stream's last (call under the send lock)."""
        signing = self._mav.signing
        return SigningState(int(signing.timestamp), dict(signing.stream_timestamps))

    def _persist(self) -> None:
        if self.config.state_file is not None:
            self._write(SigningState(self._out_reserved, dict(self._reserved)))

    def _write(self, state: SigningState) -> None:
        path = self.config.state_file
        assert path is not None
        try:
            state.write(path)
            self._counts["state_writes"] += 1
        except OSError as exc:
            self._counts["state_write_failures"] += 1
            now = time.monotonic()
            if now - self._failure_logged >= _FAILURE_LOG_EVERY_S:
                self._failure_logged = now
                log.error("%s: cannot save the signing state to %s (%s): a crash now would let frames "
                          "accepted since the last save be replayed", self.name, path, exc.strerror or exc)


def describe_streams(state: SigningState, now_s: float | None = None) -> Iterable[str]:
    """One line per stream of ``state`` with its last timestamp's age (for ``lavlink signing show``)."""
    now = wall_ticks(now_s)
    for (link_id, system, component), ts in sorted(state.streams.items()):
        yield (f"link {link_id} system {system} component {component}: last {ts} "
               f"({(ts - now) / TICKS_PER_S:+.1f} s from now)")


def signed_frame(mav: Any, msg: Any, key: bytes | None, src: tuple[int, int], *, timestamp: int | None = None,
                 link_id: int = 1, seq: int = 0) -> bytes:
    """``msg`` packed as one MAVLink 2 frame from ``src`` (system, component), signed with ``key``
    (unsigned when None) at ``timestamp`` (default: the wall clock). ``mav`` is the dialect module.

    For tests and the fuzz harness: frames built outside any link, to be sent, replayed or mutated."""
    packer = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    packer.seq = seq & 0xFF
    if key is not None:
        packer.signing.secret_key = key
        packer.signing.sign_outgoing = True
        packer.signing.link_id = link_id
        packer.signing.timestamp = wall_ticks() if timestamp is None else timestamp
    return bytes(msg.pack(packer))
