"""MAVLink 2 message signing: the verifier, the signing clock and the key store (the vehicle's, and auv-gcs's).

The verifier is the vehicle's own (pymavlink's receive-side check records a stream's timestamp before it knows
the signature is good, so a forged packet can poison a stream; it is never used here: the link's parsers have no
key and only frame). The rules are the MAVLink signing specification's
(https://mavlink.io/en/guide/message_signing.html):

- signature = the first 48 bits of SHA-256(key + header + payload + CRC + link id + timestamp), the timestamp in
  10 us units since 2015-01-01 00:00 UTC (48 bits)
- checks, in this order: MAVLink 1 frames refused; unsigned frames refused (except RADIO_STATUS, and HEARTBEAT
  for discovery only); the signature, compared in constant time (``hmac.compare_digest``); then, for a well-signed
  frame only, the stream's timestamp: a known stream (system, component, link id) must increase, a new stream
  may be at most 60 s behind the vehicle's signing clock
- only a frame that passes every check changes any state: the stream table, the signing clock (raised to the
  frame's timestamp), and then everything the link does with a message; a refused frame changes only the
  rejection counter of its reason
- the stream table is bounded (``MAX_STREAMS``): a new stream evicts the one with the oldest timestamp
- a link started as trusted (``--gcs-trusted``) also takes unsigned frames (never a bad signature or a replay)

The signing clock never goes backwards: at start it is max(stored timestamp + 60 s, wall clock); it follows the
wall clock, every frame sent or accepted raises it, and the key store keeps it (written every ``STORE_EVERY_S``
and at shutdown).

Key store (``--signing-store FILE``): a small TOML file, written atomically (a temporary file beside it, fsync,
rename) with mode 0600, holding the key (64 hex digits), the timestamp and a check value over both; a torn or
unreadable store is a one-line ``SigningError`` at start; a failed write keeps the last good store.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import time
import tomllib
from pathlib import Path

__all__ = ["Signing", "KeyStore", "SigningError", "key_from_file", "key_from_passphrase", "wall_timestamp",
           "REASONS", "SIGNED", "UNSIGNED_OK", "DISCOVERY", "MAX_STREAMS", "NEW_STREAM_WINDOW", "STORE_EVERY_S",
           "sign_frame"]

EPOCH_2015 = 1420070400            # 2015-01-01 00:00:00 UTC, the signing timestamp's origin
TICKS_PER_S = 100_000              # 10 us units
NEW_STREAM_WINDOW = 60 * TICKS_PER_S   # a new stream may be this far behind the signing clock
START_MARGIN = 60 * TICKS_PER_S    # at start the clock is at least the stored timestamp plus this
MAX_STREAMS = 64
STORE_EVERY_S = 30.0
TEXT_EVERY_S = 5.0                 # at most one "why you are refused" STATUSTEXT per this many seconds

MSG_HEARTBEAT = 0
MSG_RADIO_STATUS = 109
IFLAG_SIGNED = 0x01

# verdicts (>= 0: take the message)
SIGNED = 0          # signed, and the signature and timestamp are good
UNSIGNED_OK = 1     # unsigned, taken: RADIO_STATUS, or any message on a trusted link
DISCOVERY = 2       # an unsigned HEARTBEAT: a peer to answer, nothing more (never a ground station present)
# rejection reasons (the verdict is -1 - index)
REASONS = ("bad_signature", "replay", "old_stream", "unsigned", "mavlink1")
_BAD_SIG, _REPLAY, _OLD, _UNSIGNED, _MAV1 = (-1, -2, -3, -4, -5)


class SigningError(ValueError):
    """A key or key store that cannot be used; one line."""


def wall_timestamp() -> int:
    """The wall clock as a signing timestamp (10 us since 2015-01-01 UTC)."""
    return int((time.time() - EPOCH_2015) * TICKS_PER_S)


def key_from_passphrase(text: str) -> bytes:
    """SHA-256 of the passphrase, as MAVProxy's ``signing setup`` and QGroundControl make the key."""
    if not text:
        raise SigningError("--signing-passphrase: empty passphrase")
    return hashlib.sha256(text.encode("utf-8")).digest()


def key_from_file(path: str) -> bytes:
    """A 32-byte key from a file: the raw 32 bytes, or 64 hex digits (surrounding whitespace ignored)."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise SigningError(f"--signing-key {path}: cannot read: {e.strerror or e}") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningError(f"--signing-key {path}: expected 32 raw bytes or 64 hex digits, found {len(data)} bytes")


def _check_value(key: bytes, timestamp: int) -> str:
    return hashlib.sha256(b"auv-signing-store\0" + key + timestamp.to_bytes(8, "little")).hexdigest()[:16]


class KeyStore:
    """The key and the signing clock kept across restarts (see the module docstring)."""

    def __init__(self, path: str):
        self.path = Path(path)
        self.write_errors = 0
        self.last_error = ""

    def load(self) -> tuple[bytes, int] | None:
        """(key, timestamp) as stored, None when there is no store yet; ``SigningError`` when it is unusable."""
        p = self.path
        if not p.exists():
            return None
        try:
            doc = tomllib.loads(p.read_text(encoding="ascii"))
            key = bytes.fromhex(doc["key"])
            ts = int(doc["timestamp"])
            check = doc["check"]
        except OSError as e:
            raise SigningError(f"--signing-store {p}: cannot read: {e.strerror or e}") from None
        except (UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, ValueError, TypeError):
            raise SigningError(f"--signing-store {p}: torn or not a key store (key, timestamp, check expected); "
                               f"restore it or remove it and set the key again") from None
        if len(key) != 32 or not 0 <= ts < 1 << 48 or check != _check_value(key, ts):
            raise SigningError(f"--signing-store {p}: check value does not match (torn or edited); restore it or "
                               f"remove it and set the key again")
        return key, ts

    def save(self, key: bytes, timestamp: int) -> bool:
        """Write atomically with mode 0600; False (``last_error`` says why) keeps the last good store."""
        p = self.path
        text = (f"# auv-firmware MAVLink signing key store: keep it secret (mode 0600)\n"
                f"key = \"{key.hex()}\"\ntimestamp = {int(timestamp)}\ncheck = \"{_check_value(key, timestamp)}\"\n")
        tmp = p.with_name(f".{p.name}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.fchmod(fd, 0o600)
                os.write(fd, text.encode("ascii"))
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, p)
        except OSError as e:
            self.write_errors += 1
            self.last_error = f"signing store {p}: {e.strerror or e}"
            try:
                os.unlink(tmp)
            except OSError:
                pass
            return False
        self.last_error = ""
        return True


def sign_frame(frame: bytearray, key: bytes, link_id: int, timestamp: int) -> None:
    """Append the 13-byte signature block to ``frame`` (header with the signed flag set, payload, CRC)."""
    frame += bytes((link_id & 0xFF,)) + (timestamp & 0xFFFFFFFFFFFF).to_bytes(6, "little")
    frame += hashlib.sha256(key + frame).digest()[:6]


class Signing:
    """The vehicle's signing state: one key for every link (each link signs with its own link id)."""

    def __init__(self, key: bytes | None = None, timestamp: int = 0, store: KeyStore | None = None,
                 wall=wall_timestamp):
        self.store = store
        self._wall = wall
        self.key: bytes | None = None
        self.timestamp = 0
        self.streams: dict[tuple[int, int, int], int] = {}
        self.rejected = dict.fromkeys(REASONS, 0)
        self.rejections = 0               # all reasons together (a cheap "anything new?" for the text)
        self._reported_total = 0
        self.accepted = 0
        self.unsigned_taken = 0
        self._reported = dict.fromkeys(REASONS, 0)
        self._text_due = 0.0
        self._store_due = 0.0
        self.set(key, timestamp)

    @classmethod
    def from_store(cls, store: KeyStore, key: bytes | None = None, wall=wall_timestamp) -> "Signing":
        """The key given (``--signing-key``/``--signing-passphrase``) or the stored one, and the clock at
        max(stored + 60 s, wall clock)."""
        stored = store.load()
        ts = 0
        if stored is not None:
            skey, sts = stored
            ts = sts + START_MARGIN
            if key is None:
                key = skey
        return cls(key, ts, store, wall)

    # --- the key ------------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.key is not None

    def set(self, key: bytes | None, timestamp: int = 0) -> None:
        """Use ``key`` (None or all zeros: signing off); the clock never goes back."""
        if key is not None:
            if len(key) != 32:
                raise SigningError(f"signing key of {len(key)} bytes (32 expected)")
            if not any(key):
                key = None                     # all zeros: no secret, signing off (SETUP_SIGNING's "disable")
        key = None if key is None else bytes(key)
        self.key = key
        self.streams.clear()
        self.timestamp = max(self.timestamp, int(timestamp), self._wall())

    def now(self) -> int:
        """The signing clock: the wall clock, never below the last timestamp sent or accepted."""
        w = self._wall()
        if w > self.timestamp:
            self.timestamp = w
        return self.timestamp

    # --- receive ------------------------------------------------------------------------------------------
    def check(self, buf, link_id: int, trusted: bool = False) -> int:
        """The verdict on one received frame ``buf`` (its raw bytes): SIGNED, UNSIGNED_OK, DISCOVERY, or a
        negative rejection (counted in ``rejected``). Only SIGNED changes the stream table and the clock."""
        if buf[0] != 0xFD:
            return self._reject(_MAV1)
        n = len(buf)
        if not buf[2] & IFLAG_SIGNED:
            msg_id = buf[7] | (buf[8] << 8) | (buf[9] << 16)
            if trusted or msg_id == MSG_RADIO_STATUS:
                self.unsigned_taken += 1
                return UNSIGNED_OK
            if msg_id == MSG_HEARTBEAT:
                return DISCOVERY
            return self._reject(_UNSIGNED)
        if n != 10 + buf[1] + 2 + 13:
            return self._reject(_BAD_SIG)
        sig = hashlib.sha256(self.key + bytes(buf[:-6])).digest()[:6]
        if not hmac.compare_digest(sig, bytes(buf[-6:])):
            return self._reject(_BAD_SIG)
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[5], buf[6], buf[-13])
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return self._reject(_REPLAY)
        elif ts + NEW_STREAM_WINDOW < self.now():
            return self._reject(_OLD)
        # every check passed: now, and only now, state changes
        if last is None and len(self.streams) >= MAX_STREAMS:
            del self.streams[min(self.streams, key=self.streams.get)]     # the stalest stream
        self.streams[stream] = ts
        if ts > self.timestamp:
            self.timestamp = ts
        self.accepted += 1
        return SIGNED

    def _reject(self, verdict: int) -> int:
        self.rejected[REASONS[-1 - verdict]] += 1
        self.rejections += 1
        return verdict

    def rejection_text(self, wall_s: float) -> str | None:
        """At most every TEXT_EVERY_S: what was refused since the last text, or None."""
        if self.rejections == self._reported_total or wall_s < self._text_due:
            return None
        self._reported_total = self.rejections
        new = {k: v - self._reported[k] for k, v in self.rejected.items() if v != self._reported[k]}
        if not new:
            return None
        self._reported = dict(self.rejected)
        self._text_due = wall_s + TEXT_EVERY_S
        parts = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in new.items())
        return f"Signing: refused {parts} (a key is needed)"

    # --- send ---------------------------------------------------------------------------------------------
    def arm_sender(self, mav, link_id: int) -> None:
        """Make a pymavlink encoder sign with this key (or stop signing), with its timestamp on this clock."""
        s = mav.signing
        if self.key is None:
            s.secret_key = None
            s.sign_outgoing = False
            return
        s.secret_key = self.key
        s.link_id = link_id & 0xFF
        s.sign_outgoing = True
        s.timestamp = max(s.timestamp, self.now())

    def tick_sender(self, mav) -> None:
        """Once per link update: the encoder's timestamp follows the clock, and the clock the encoder's."""
        s = mav.signing
        if s.timestamp > self.timestamp:
            self.timestamp = s.timestamp
        now = self.now()
        if s.timestamp < now:
            s.timestamp = now

    # --- the store ----------------------------------------------------------------------------------------
    def save(self) -> bool:
        """Write the key and clock to the store (nothing to do without one); False when the write failed."""
        if self.store is None:
            return True
        return self.store.save(self.key or bytes(32), self.now())

    def maybe_save(self, wall_s: float) -> bool:
        """Every STORE_EVERY_S; True unless a write failed."""
        if wall_s < self._store_due:
            return True
        self._store_due = wall_s + STORE_EVERY_S
        return self.save()

    def counters(self) -> dict:
        return {"active": self.active, "accepted": self.accepted, "unsigned_taken": self.unsigned_taken,
                "streams": len(self.streams), **{f"rejected_{k}": v for k, v in self.rejected.items()}}
