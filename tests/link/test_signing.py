"""MAVLink 2 signing on the vehicle (auv_common/signing.py): the verifier against pymavlink's signer both
ways, the order of its checks (nothing but a rejection counter changes for a refused frame), the key store and
the signing clock, SETUP_SIGNING's rules, SYSID_MYGCS, and the link fuzzed with signing on. The link runs in
process over real loopback UDP (tests/link/gcs_harness.py); a pymavlink ground station signs with the key."""
from __future__ import annotations

import hashlib
import math
import os
import random
import socket
import stat

import pytest
from pymavlink.dialects.v20 import common as mavlink

from auv_common import signing as sg
from auv_common.signing import (DISCOVERY, MAX_STREAMS, NEW_STREAM_WINDOW, SIGNED, UNSIGNED_OK, KeyStore,
                                      Signing, SigningError, key_from_file, key_from_passphrase)
from firmware_py.flight.topics import FAILSAFE_GCS
from tests.link.gcs_harness import LinkBench

KEY = hashlib.sha256(b"sea trial").digest()
OTHER = hashlib.sha256(b"somebody else").digest()
T0 = 300_000_000_000          # a signing timestamp (10 us units since 2015): late 2024


class Clock:
    """A wall clock for the signing state that the test moves (no sleeping)."""

    def __init__(self, ts: int = T0):
        self.ts = ts

    def __call__(self) -> int:
        return self.ts


def signer(key: bytes = KEY, ts: int = T0, sysid: int = 255, compid: int = 190, link_id: int = 0):
    """A pymavlink encoder that signs (pymavlink's own signer)."""
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = ts
    mav.signing.link_id = link_id
    return mav


def frame(mav, msg) -> bytes:
    return msg.pack(mav)


def cmd(mav, command: int = 400, p1: float = 1.0):
    return frame(mav, mav.command_long_encode(1, 1, command, 0, p1, 0, 0, 0, 0, 0, 0))


# --- the verifier -------------------------------------------------------------------------------------------
def test_a_frame_signed_by_pymavlink_is_taken_and_the_vehicles_frames_verify_in_pymavlink():
    s = Signing(KEY, wall=Clock())
    assert s.check(cmd(signer()), 0) == SIGNED and s.accepted == 1
    # the other way: what the vehicle signs (pymavlink's encoder armed by Signing, and the fast telemetry framer)
    from firmware_py.link import fastpack as fp
    out = mavlink.MAVLink(None, 1, 1)
    s.arm_sender(out, 3)

    class Sink:
        mav = out
        frames: list = []

        def write(self, buf):
            self.frames.append(bytes(buf))
    sink = Sink()
    out.file = sink
    out.heartbeat_send(12, 3, 0, 19, 3, 3)
    fp.FastSender(sink).send(fp.ATTITUDE, 1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY                       # pymavlink's receive-side check, as a ground station has it
    got = [rx.parse_char(f) for f in sink.frames]
    assert [m.get_type() for m in got] == ["HEARTBEAT", "ATTITUDE"] and all(m._signed for m in got)
    assert rx.signing.goodsig_count == 2 and rx.signing.badsig_count == 0
    assert all(f[-13] == 3 for f in sink.frames)     # the link id
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = OTHER
    with pytest.raises(mavlink.MAVError, match="signature"):
        wrong.parse_char(sink.frames[0])


def test_replay_of_a_captured_packet_is_refused():
    s = Signing(KEY, wall=Clock())
    captured = cmd(signer())
    assert s.check(captured, 0) == SIGNED
    assert s.check(captured, 0) == -2 and s.rejected["replay"] == 1
    assert s.check(cmd(signer(ts=T0 + 1)), 0) == SIGNED        # the next one in the stream is fine


def test_a_new_stream_more_than_60_s_behind_is_refused():
    s = Signing(KEY, wall=Clock(T0))
    old = cmd(signer(ts=T0 - 61 * 100_000, sysid=200))
    assert s.check(old, 0) == -3 and s.rejected["old_stream"] == 1 and not s.streams
    assert s.check(cmd(signer(ts=T0 - 59 * 100_000, sysid=201)), 0) == SIGNED


def test_a_bad_signature_changes_no_stream_and_no_clock():
    """pymavlink's check stores the stream's timestamp before it checks the signature: a forged frame with a
    timestamp far ahead would lock the real station out. Here a forgery changes nothing."""
    s = Signing(KEY, wall=Clock())
    forged = bytearray(cmd(signer(key=OTHER, ts=T0 + 10 ** 9)))
    assert s.check(forged, 0) == -1 and s.rejected["bad_signature"] == 1
    assert s.streams == {} and s.timestamp == T0 and s.accepted == 0
    assert s.check(cmd(signer()), 0) == SIGNED                 # the real station is not locked out
    # and against pymavlink's own receive-side check, the same forgery does lock it out
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = T0
    with pytest.raises(mavlink.MAVError):
        rx.parse_char(bytes(forged))
    with pytest.raises(mavlink.MAVError):
        rx.parse_char(cmd(signer()))                      # refused as "old timestamp" by pymavlink


def test_a_flipped_bit_anywhere_is_a_bad_signature():
    s = Signing(KEY, wall=Clock())
    good = cmd(signer())
    for i in range(10, len(good) - 13):          # payload and CRC (the header's ids would change the stream)
        bad = bytearray(good)
        bad[i] ^= 0x01
        assert s.check(bad, 0) < 0
    assert s.streams == {}


def test_wrong_key_mavlink1_unsigned_and_the_exceptions():
    s = Signing(KEY, wall=Clock())
    assert s.check(cmd(signer(key=OTHER)), 0) == -1
    v1 = mavlink.MAVLink(None, 255, 190)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    m1 = v1.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(v1, force_mavlink1=True)
    assert m1[0] == 0xFE and s.check(m1, 0) == -5
    plain = mavlink.MAVLink(None, 255, 190)
    assert s.check(cmd(plain), 0) == -4
    assert s.check(frame(plain, plain.radio_status_encode(200, 190, 50, 0, 0, 0, 0)), 0) == UNSIGNED_OK
    assert s.check(frame(plain, plain.heartbeat_encode(6, 8, 0, 0, 0)), 0) == DISCOVERY
    assert s.check(cmd(plain), 0, trusted=True) == UNSIGNED_OK
    assert s.check(cmd(signer(key=OTHER)), 0, trusted=True) == -1      # a trusted link takes no forgery
    assert s.rejected == {"bad_signature": 2, "replay": 0, "old_stream": 0, "unsigned": 1, "mavlink1": 1}
    assert s.streams == {}


def test_the_stream_table_is_bounded_and_evicts_the_stalest():
    s = Signing(KEY, wall=Clock())
    for k in range(MAX_STREAMS):
        assert s.check(cmd(signer(sysid=1 + k, ts=T0 + 1000 + k)), 0) == SIGNED
    assert s.check(cmd(signer(sysid=250, ts=T0 + 5000)), 0) == SIGNED
    assert len(s.streams) == MAX_STREAMS and (1, 190, 0) not in s.streams and (2, 190, 0) in s.streams


def test_streams_are_per_link_id():
    s = Signing(KEY, wall=Clock())
    assert s.check(cmd(signer(link_id=0, ts=T0 + 5)), 0) == SIGNED
    assert s.check(cmd(signer(link_id=1, ts=T0 + 1)), 0) == SIGNED      # another stream: its own timestamps
    assert set(s.streams) == {(255, 190, 0), (255, 190, 1)}


# --- key and store ------------------------------------------------------------------------------------------
def test_keys_from_files_and_passphrases(tmp_path):
    assert key_from_passphrase("sea trial") == KEY
    raw, hexed, bad = tmp_path / "raw", tmp_path / "hex", tmp_path / "bad"
    raw.write_bytes(KEY)
    hexed.write_text(KEY.hex() + "\n")
    bad.write_text("not a key")
    assert key_from_file(str(raw)) == KEY and key_from_file(str(hexed)) == KEY
    with pytest.raises(SigningError, match="32 raw bytes or 64 hex digits"):
        key_from_file(str(bad))
    with pytest.raises(SigningError, match="cannot read"):
        key_from_file(str(tmp_path / "none"))


def test_the_store_is_atomic_private_checked_and_keeps_the_clock(tmp_path):
    path = tmp_path / "signing.toml"
    store = KeyStore(str(path))
    assert store.load() is None
    assert store.save(KEY, T0)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert store.load() == (KEY, T0)
    # a restart: the clock starts at max(stored + 60 s, wall clock), even with the wall clock behind
    s = Signing.from_store(store, wall=Clock(T0 - 10 ** 7))
    assert s.key == KEY and s.now() == T0 + 60 * 100_000
    s2 = Signing.from_store(store, wall=Clock(T0 + 10 ** 9))
    assert s2.now() == T0 + 10 ** 9
    # a failed write keeps the last good store
    (tmp_path / ".signing.toml.tmp").mkdir()          # the temporary file cannot be created
    assert not store.save(OTHER, T0 + 5) and "signing store" in store.last_error
    assert store.load() == (KEY, T0)
    os.rmdir(tmp_path / ".signing.toml.tmp")
    # torn or edited: a one-line error
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(SigningError, match="torn") as e:
        store.load()
    assert "\n" not in str(e.value)
    path.write_text(text.replace(f"timestamp = {T0}", f"timestamp = {T0 + 1}"))
    with pytest.raises(SigningError, match="check value"):
        store.load()


def test_an_all_zero_key_turns_signing_off():
    s = Signing(KEY, wall=Clock())
    s.set(bytes(32), 0)
    assert not s.active
    with pytest.raises(SigningError):
        s.set(b"short")


# --- the link with signing on -------------------------------------------------------------------------------
def sign_gcs(bench: LinkBench, key: bytes = KEY, ts: int | None = None) -> None:
    s = bench.gcs.mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.timestamp = sg.wall_timestamp() if ts is None else ts
    rx = bench.gcs.mav.signing               # pymavlink's parser of the station checks what it receives too
    rx.secret_key = key


def unsign_gcs(bench: LinkBench) -> None:
    s = bench.gcs.mav.signing
    s.sign_outgoing = False
    s.secret_key = None


@pytest.fixture
def signed(tmp_path):
    """A link with signing on (key KEY, a key store) and a station that signs with the same key."""
    sig = Signing(KEY, store=KeyStore(str(tmp_path / "store.toml")))
    b = LinkBench(signing=sig)
    sign_gcs(b)
    b.connect()
    yield b
    b.close()


def test_signed_commands_work_and_unsigned_ones_are_refused_with_a_signed_reason(signed):
    b = signed
    ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and b.core.armed and ack._signed
    b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert b.link.signing.accepted >= 3
    unsign_gcs(b)
    b.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    b.step(5)
    assert not b.core.armed and b.link.signing.rejected["unsigned"] == 1
    sign_gcs(b)                                     # the station checks what it receives: the text is signed
    _sev, text = b.expect_text(lambda t: t.startswith("Signing: refused"))
    assert "1 unsigned" in text
    perf = [m for m in b.collect(60) if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "SIG_UNSIGN"]
    assert perf and perf[-1].value == 1.0 and perf[-1]._signed


def test_an_unsigned_heartbeat_is_no_ground_station(tmp_path):
    b = LinkBench(signing=Signing(KEY))
    try:
        b.params.set("FS_GCS_ACTION", 1)
        b.expect("HEARTBEAT")
        for _ in range(5):
            b.step(50)                              # unsigned GCS heartbeats from the bench once a second
        assert not b.health.gcs_ok and b.link.stats.rx_msgs == 0
        sign_gcs(b)
        b.step(60)
        assert b.health.gcs_ok
    finally:
        b.close()


def test_setup_signing_rules(tmp_path):
    store = KeyStore(str(tmp_path / "store.toml"))
    b = LinkBench(signing=Signing(None, store=store))
    try:
        b.connect()
        mav = b.gcs.mav
        # no key yet: a first key over any link, disarmed (as on ArduPilot) ... but never while armed
        b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        mav.setup_signing_send(1, 1, list(KEY), sg.wall_timestamp())
        b.expect_text(lambda t: t == "Signing setup refused: disarm first")
        assert not b.link.signing.active
        b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        mav.setup_signing_send(1, 1, list(KEY), sg.wall_timestamp())
        b.step(3)
        assert b.link.signing.key == KEY and store.load()[0] == KEY
        sign_gcs(b)
        b.expect_text(lambda t: t == "Signing on: new key")
        # an unsigned key change on an untrusted link: refused (the frame is not even taken)
        unsign_gcs(b)
        mav.setup_signing_send(1, 1, list(OTHER), sg.wall_timestamp())
        b.step(3)
        assert b.link.signing.key == KEY and b.link.signing.rejected["unsigned"] >= 1
        # a signed one: taken, and a wrong-key station is refused from then on
        sign_gcs(b)
        mav.setup_signing_send(1, 1, list(OTHER), sg.wall_timestamp())
        b.step(3)
        assert b.link.signing.key == OTHER and store.load()[0] == OTHER
        before = b.link.signing.rejected["bad_signature"]
        mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        b.step(3)
        assert not b.core.armed and b.link.signing.rejected["bad_signature"] == before + 1
        # disable: all-zero key and timestamp 0, signed with the current key
        sign_gcs(b, OTHER)
        mav.setup_signing_send(1, 1, [0] * 32, 0)
        b.step(3)
        assert not b.link.signing.active and store.load()[0] == bytes(32)
    finally:
        b.close()


def test_a_trusted_link_takes_unsigned_frames_and_an_unsigned_key_change():
    b = LinkBench(signing=Signing(KEY), trusted=("udpout:127.0.0.1:{port}",))
    try:
        b.connect()                                  # the bench's station does not sign
        assert b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
        b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        b.gcs.mav.setup_signing_send(1, 1, list(OTHER), 0)
        b.step(3)
        assert b.link.signing.key == OTHER
    finally:
        b.close()


def test_sysid_mygcs_only_the_own_station_pilots_and_steers(bench):
    from pymavlink import mavutil
    from tests.link.gcs_harness import GCS_SYSID
    assert bench.params.get("SYSID_MYGCS") == GCS_SYSID == 255
    other = mavutil.mavlink_connection(f"udpout:127.0.0.1:{next(iter(bench.gcs.clients))[1]}", source_system=245,
                                       source_component=190, dialect="common")
    try:
        other.mav.manual_control_send(1, 800, 0, 500, 0, 0)
        bench.step(3)
        assert bench.link.pilot.ignored_other == 1 and bench.core.pilot.surge == 0.0
        bench.gcs.mav.manual_control_send(1, 800, 0, 500, 0, 0)
        bench.step(3)
        assert bench.core.pilot.surge == pytest.approx(0.8)
        # arming stays open to any ground station (MAVSDK speaks as 245)
        other.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        bench.step(3)
        assert bench.core.armed
        assert bench.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4).result == mavlink.MAV_RESULT_ACCEPTED   # GUIDED
        other.mav.set_position_target_local_ned_send(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                     10, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0)
        bench.step(3)
        assert bench.link.guided.not_my_gcs == 1 and bench.core.guided_target != (10.0, 0.0, 2.0)
        # the failsafe watches the own station only: 245's heartbeats do not keep it quiet
        bench.params.set("FS_GCS_ACTION", 1)
        bench.params.set("FS_GCS_TIMEOUT", 1.0)
        bench.auto_heartbeat = False
        for _ in range(100):
            other.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            bench.step(1, dwall_s=0.05)
        assert not bench.health.gcs_ok and bench.health.failsafe & FAILSAFE_GCS
    finally:
        other.close()


def test_the_fuzz_with_signing_on_changes_nothing(signed):
    """Random unsigned, wrongly signed and garbage frames of every kind: no crash, no state change."""
    b = signed
    rng = random.Random(7)
    addr = next(iter(b.gcs.clients))
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plain = mavlink.MAVLink(None, 255, 190)
    wrong = signer(key=OTHER, ts=sg.wall_timestamp() + 10 ** 8)
    floats = [0.0, 1.0, -1.0, 1e30, math.inf, math.nan, 16.0, 400.0]
    encoders = [
        lambda m: m.command_long_encode(1, 1, rng.choice([400, 176, 300, 511, 246]), 0,
                                        *[rng.choice(floats) for _ in range(7)]),
        lambda m: m.mission_count_encode(1, 1, rng.choice([0, 3]), 0),
        lambda m: m.mission_clear_all_encode(1, 1, 0),
        lambda m: m.param_set_encode(1, 1, b"WP_KU", rng.choice(floats), 9),
        lambda m: m.setup_signing_encode(1, 1, [0] * 32, 0),
        lambda m: m.setup_signing_encode(1, 1, list(OTHER), 0),
        lambda m: m.manual_control_encode(1, 900, 0, 900, 0, 0),
        lambda m: m.set_mode_encode(1, 1, 16),
        lambda m: m.heartbeat_encode(6, 8, 0, 0, 0),
    ]
    state0 = (b.core.armed, b.core.mode, b.params.get("WP_KU"), b.link.missions.store.count, b.link.signing.key)
    try:
        for _ in range(400):
            kind = rng.random()
            if kind < 0.4:
                buf = rng.choice(encoders)(plain).pack(plain)
            elif kind < 0.8:
                buf = rng.choice(encoders)(wrong).pack(wrong)
            else:
                buf = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120)))
            raw.sendto(buf, addr)
            if rng.random() < 0.3:
                b.step()
        b.step(30)
    finally:
        raw.close()
    st = b.link.signing
    assert (b.core.armed, b.core.mode, b.params.get("WP_KU"), b.link.missions.store.count, st.key) == state0[:5]
    assert set(st.streams) == {(255, 190, 0)}           # only the real station's stream: no forgery made one
    assert st.streams[(255, 190, 0)] < sg.wall_timestamp() + 10 ** 7     # and none moved it ahead
    assert b.link.stats.rx_errors == 0 and sum(st.rejected.values()) > 300
    assert b.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0


def test_the_signing_benchmark_frames_and_verifies_what_it_times():
    from firmware_py.bench.signing import per_frame_us
    r = per_frame_us(200)                  # its own assert: every signed frame timed was also accepted
    assert set(r) == {"frame_unsigned_us", "frame_signed_us", "verify_us"} and all(v > 0 for v in r.values())
