"""MAVLink 2 signing for lavlink's links: keys on disk, the signing state across restarts, a strict check.

- **Keys**: 32 random bytes in a file of mode 0600 (``lavlink keygen FILE``). :func:`load_key` also
  reads the 64-hex-digit form, and refuses files other users can read.
- **Signing state**: the outgoing timestamp and the last timestamp seen per stream (link id,
  system, component) are saved to a small JSON file every few seconds and at close, and restored
  at start. A restarted link therefore never re-uses its own timestamps, and rejects replays of
  frames it accepted before the restart (pymavlink keeps both in memory only).
- **Checking**: :class:`LinkSigning` replaces pymavlink's per-frame ``check_signature`` on one
  connection. pymavlink records a stream's timestamp *before* it verifies the signature, so one
  forged frame with a future timestamp would make every genuine frame of that stream look like a
  replay (and forged frames with made-up ids would grow the stream table without bound). Here the
  signature is verified first. Frames with a wrong signature or an old timestamp are always
  rejected; unsigned frames only when their message id is not allowed. Each case is counted.
"""

from __future__ import annotations

import hmac
import json
import logging
import os
import secrets
import stat
import threading
import time
from dataclasses import dataclass, field
from hashlib import sha256
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

KEY_BYTES = 32
SIGNING_EPOCH_S = 1420070400          # MAVLink signing timestamps count from 2015-01-01 ...
TICKS_PER_S = 100_000                 # ... in units of 10 microseconds
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S   # a stream we never saw may start at most 1 min in the past
MAX_STREAMS = 4096                    # streams remembered (only frames with a valid signature add one)


class SigningKeyError(ValueError):
    """A key file is missing, malformed or readable by others."""


def wall_ticks(now_s: float | None = None) -> int:
    """The signing timestamp of the wall clock (10 us units since 2015-01-01)."""
    now = time.time() if now_s is None else now_s
    return int(max(now - SIGNING_EPOCH_S, 0.0) * TICKS_PER_S)


def generate_key(path: Path, *, force: bool = False) -> bytes:
    """Write a new random key to ``path`` (mode 0600); refuse an existing file unless ``force``."""
    key = secrets.token_bytes(KEY_BYTES)
    path = Path(path)
    if force:
        # write beside it and rename: the old key stays intact if anything fails half-way
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, key)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    else:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)  # FileExistsError if present
        try:
            os.write(fd, key)
        finally:
            os.close(fd)
    os.chmod(path, 0o600)   # the umask may have narrowed it; make it exactly owner read/write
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


@dataclass(frozen=True)
class SigningConfig:
    """How one link signs and checks. ``key`` never appears in a repr."""

    key: bytes = field(repr=False)
    sign_outgoing: bool = True
    allow_unsigned_ids: frozenset[int] = frozenset()   # message ids accepted without a signature
    allow_all_unsigned: bool = False                   # migration/testing only: accept any unsigned frame
    state_file: Path | None = None                     # where the timestamps persist (None: memory only)
    link_id: int = 1
    save_interval_s: float = 5.0

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise ValueError(f"a signing key has {KEY_BYTES} bytes, not {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be 0..255")


@dataclass(frozen=True)
class SigningStats:
    """What the signature check did on one link since it started."""

    good: int = 0
    unsigned_allowed: int = 0
    unsigned_rejected: int = 0
    wrong_key: int = 0
    replayed: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned_rejected + self.wrong_key + self.replayed


@dataclass(frozen=True)
class SigningState:
    """What persists across restarts: our next timestamp and the last timestamp of each stream."""

    timestamp: int = 0
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"timestamp": self.timestamp,
                           "streams": [[*k, v] for k, v in sorted(self.streams.items())]})

    @classmethod
    def read(cls, path: Path | None) -> SigningState:
        if path is None or not path.exists():
            return cls()
        try:
            data = json.loads(path.read_text())
            streams = {(int(a), int(b), int(c)): int(ts) for a, b, c, ts in data.get("streams", [])}
            return cls(int(data["timestamp"]), streams)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            # a damaged state file must not stop the link; the wall clock still bounds replays
            log.warning("%s: signing state unreadable (%s): starting from the wall clock", path, exc)
            return cls()

    def write(self, path: Path) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(self.to_json())
        os.replace(tmp, path)       # atomic: a crash leaves the old state or the new one


class LinkSigning:
    """Signing on one pymavlink connection: attach once, then the connection's parser calls us.

    Thread-safety: the parser runs on the link's reader thread and packing on senders' threads;
    :class:`~lavlink.mavlink.link.MavLink` serialises both under its send lock, and so must any
    other caller.
    """

    def __init__(self, config: SigningConfig, name: str = "link") -> None:
        self.config = config
        self.name = name
        self._mav: Any = None
        self._counts = {"good": 0, "unsigned_allowed": 0, "unsigned_rejected": 0, "wrong_key": 0, "replayed": 0}
        self._signed_failed = False
        self._next_save = 0.0
        self._save_lock = threading.Lock()

    def attach(self, mav: Any) -> None:
        """Configure pymavlink ``MAVLink`` object ``mav`` (``conn.mav``) to sign and check."""
        cfg = self.config
        state = SigningState.read(cfg.state_file)
        signing = mav.signing
        signing.secret_key = cfg.key
        signing.sign_outgoing = cfg.sign_outgoing
        signing.link_id = cfg.link_id
        # never re-use a timestamp we may have sent before a restart
        signing.timestamp = max(wall_ticks(), state.timestamp + 1)
        signing.stream_timestamps = dict(state.streams)
        signing.allow_unsigned_callback = self._allow_unsigned
        mav.check_signature = self._check_signature   # an instance attribute shadows the method
        self._mav = mav
        self._next_save = time.monotonic() + cfg.save_interval_s

    # --- called by the parser (under the link's send lock) ------------------------------------------

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        signing = self._mav.signing
        digest = sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return self._failed("wrong_key")
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        stream = (link_id, src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return self._failed("replayed")
        if last is None and timestamp + NEW_STREAM_WINDOW_TICKS < signing.timestamp:
            return self._failed("replayed")      # an unknown stream starting in the past: an old capture
        if last is None and len(signing.stream_timestamps) >= MAX_STREAMS:
            self._prune(signing.stream_timestamps)
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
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

    @staticmethod
    def _prune(streams: dict[tuple[int, int, int], int]) -> None:
        # forget the quietest half; the new-stream window still refuses their old frames
        for key, _ in sorted(streams.items(), key=lambda kv: kv[1])[: len(streams) // 2]:
            del streams[key]

    # --- called by the link ------------------------------------------------------------------------

    def before_send(self) -> None:
        """Keep our timestamp at least the wall clock (as MAVLink asks of systems with a clock), so a
        peer that restarts does not take our stream for an old capture."""
        signing = self._mav.signing
        signing.timestamp = max(signing.timestamp, wall_ticks())

    def stats(self) -> SigningStats:
        return SigningStats(**self._counts)

    def state(self) -> SigningState:
        """The state to persist (call under the link's send lock)."""
        signing = self._mav.signing
        return SigningState(int(signing.timestamp), dict(signing.stream_timestamps))

    def save_due(self, now: float) -> bool:
        return self.config.state_file is not None and now >= self._next_save

    def save(self, state: SigningState) -> None:
        path = self.config.state_file
        if path is None:
            return
        self._next_save = time.monotonic() + self.config.save_interval_s
        with self._save_lock:
            try:
                state.write(path)
            except OSError as exc:
                log.warning("%s: cannot save the signing state to %s: %s", self.name, path, exc)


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
