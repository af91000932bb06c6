"""Signing on the real processes over real UDP: MAVProxy's ``signing setup`` / ``signing key`` with a passphrase
(mode, arming and a mission upload work signed; without the key MAVProxy is refused and the vehicle says why),
the signing clock across a MAVLink reboot and a restart, and a torn key store refused at start."""
from __future__ import annotations

import hashlib
import json
import subprocess
import time

import pytest

from auv_common.signing import KeyStore
from tests.conftest import PYTHON, free_udp_port, wait_until
from tests.fwproc import firmware_args, sitl_args

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
pytestmark = pytest.mark.e2e


def stamps(conn, seconds: float, src: int = 1) -> list[int]:
    """The signing timestamps of the vehicle's frames received over ``seconds`` (0 for an unsigned frame)."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != src:
            continue
        buf = m.get_msgbuf()
        out.append(int.from_bytes(buf[-12:-6], "little") if buf[2] & 1 else 0)
    return out


def test_mavproxy_signing_setup_key_and_refusal(spawn, tmp_path):
    try:
        import MAVProxy  # noqa: F401
    except ImportError:
        pytest.skip("MAVProxy is not installed")
    from tests.link.test_mavproxy import MavproxyShell, watch, write_wpl
    plant, gcs_port, obs_port = free_udp_port(), free_udp_port(), free_udp_port()
    store = tmp_path / "signing.toml"
    perf = tmp_path / "perf.json"
    fw = spawn(firmware_args(plant, gcs_port, "--signing-store", str(store), "--perf-json", str(perf)), name="fw")
    spawn(sitl_args(plant, "--speedup", "1", "--quiet"), name="sitl")
    obs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{obs_port}", source_system=254, dialect="common")
    state = tmp_path / "mavproxy"
    state.mkdir()
    mission = tmp_path / "m.waypoints"
    items = write_wpl(mission)
    mp = MavproxyShell([PYTHON, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{gcs_port}",
                        f"--out=udpout:127.0.0.1:{obs_port}", f"--state-basedir={state}"], tmp_path)

    def mode_is(n: int, timeout_s: float = 10.0):
        return watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.custom_mode == n,
                     timeout_s, f"custom_mode {n}")

    try:
        mp.wait(r"Detected vehicle 1:1", 30)
        mp.send("mode POSHOLD")                        # no key anywhere yet: plain MAVLink
        mode_is(16)
        mark = mp.send("signing setup seatrial")       # SETUP_SIGNING, then MAVProxy signs itself
        key = hashlib.sha256(b"seatrial").digest()
        assert wait_until(lambda: store.exists() and KeyStore(str(store)).load()[0] == key, 10), fw.output()
        hb = watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 5, "HEARTBEAT")
        assert hb.get_msgbuf()[2] & 1                  # the vehicle signs from now on
        mp.send("mode ALT_HOLD")
        mode_is(2)
        # MAVProxy stops signing: refused, and the vehicle says why
        mark = mp.send("signing disable")
        time.sleep(0.5)
        mp.send("mode MANUAL")
        mp.wait(r"Signing: refused \d+ unsigned", 15, mark)
        with pytest.raises(AssertionError):
            mode_is(19, 3.0)
        # the key again (MAVProxy's 'signing key'): mode, arming and a mission upload work signed
        mark = mp.send("signing key seatrial")
        time.sleep(0.5)
        mp.send("mode POSHOLD")
        mode_is(16)
        mark = mp.send("arm throttle")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10, mark)
        mark = mp.send(f"wp load {mission}")
        mp.wait(rf"Sent all {len(items)} waypoints", 20, mark)
        mark = mp.send("disarm")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10, mark)
        assert fw.alive(), fw.output()
    finally:
        obs.close()
        mp.stop()
    assert fw.stop() == 0
    report = json.loads(perf.read_text())["signing"]
    assert report["active"] and report["rejected_unsigned"] >= 1 and report["accepted"] > 10
    assert report["rejected_bad_signature"] == 0 and report["rejected_replay"] == 0


def test_signing_clock_is_monotonic_across_reboot_and_restart(spawn, tmp_path):
    plant, gcs_port = free_udp_port(), free_udp_port()
    store = tmp_path / "signing.toml"
    args = firmware_args(plant, gcs_port, "--signing-passphrase", "seatrial", "--signing-store", str(store))
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190,
                                     dialect="common")
    key = hashlib.sha256(b"seatrial").digest()
    try:
        fw = spawn(args, name="fw")
        first = stamps(gcs, 3.0)
        assert first and all(first), "the vehicle does not sign"
        assert all(b > a for a, b in zip(first, first[1:]))
        gcs.setup_signing(key, sign_outgoing=True)
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0)
        assert wait_until(lambda: "stopped (reboot)" in fw.output(), 15), fw.output()
        gcs.setup_signing(None, sign_outgoing=False)   # read the raw stamps again, without pymavlink's check
        gcs.mav.signing.secret_key = None
        after = [t for t in stamps(gcs, 3.0)]
        assert after and min(after) > max(first), (max(first), min(after))
        assert fw.stop() == 0
        stored = KeyStore(str(store)).load()[1]
        assert stored >= max(after)                     # written at shutdown
        # a restart: the clock starts 60 s beyond the stored timestamp at least
        stamps(gcs, 0.5)                                # the last frames of the first process (its goodbye)
        fw2 = spawn(args, name="fw2")
        again = stamps(gcs, 3.0)
        assert again and min(again) >= stored + 60 * 100_000
        assert fw2.stop() == 0
    finally:
        gcs.close()


def test_a_torn_store_and_bad_keys_are_one_line_errors_at_start(tmp_path):
    store = tmp_path / "signing.toml"
    KeyStore(str(store)).save(hashlib.sha256(b"k").digest(), 123456789)
    store.write_text(store.read_text()[:40])
    bad = tmp_path / "bad.key"
    bad.write_text("xyz")
    for extra, text in ((["--signing-store", str(store)], "torn"),
                        (["--signing-key", str(bad)], "32 raw bytes or 64 hex digits"),
                        (["--signing-key", str(bad), "--signing-passphrase", "x"], "not allowed with")):
        r = subprocess.run([PYTHON, "-m", "firmware_py", "--duration", "1", *extra], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2 and text in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_a_replayed_signed_packet_is_refused_by_the_process(spawn, tmp_path):
    """A signed DO_SET_MODE captured on the wire and sent again from another socket: taken once, refused as a
    replay the second time (the vehicle's counters in --perf-json)."""
    import socket as _socket
    plant, gcs_port = free_udp_port(), free_udp_port()
    perf = tmp_path / "perf.json"
    fw = spawn(firmware_args(plant, gcs_port, "--signing-passphrase", "seatrial", "--perf-json", str(perf)),
               name="fw")
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190,
                                     dialect="common")
    raw = _socket.socket(_socket.AF_INET, _socket.SOCK_DGRAM)
    try:
        assert stamps(gcs, 2.0)
        vehicle = next(iter(gcs.clients))
        mav = mavlink.MAVLink(None, 255, 190)
        mav.signing.secret_key = hashlib.sha256(b"seatrial").digest()
        mav.signing.sign_outgoing = True
        from auv_common.signing import wall_timestamp
        mav.signing.timestamp = wall_timestamp()
        captured = mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 16, 0, 0, 0, 0, 0).pack(mav)
        raw.sendto(captured, vehicle)
        hb = None
        end = time.monotonic() + 5
        while time.monotonic() < end and (hb is None or hb.custom_mode != 16):
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert hb is not None and hb.custom_mode == 16
        mav2 = mavlink.MAVLink(None, 255, 190)           # unsigned: back to MANUAL is refused
        raw.sendto(mav2.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 19, 0, 0, 0, 0, 0).pack(mav2),
                   vehicle)
        raw.sendto(captured, vehicle)                     # the replay
        time.sleep(1.0)
    finally:
        raw.close()
        gcs.close()
    assert fw.stop() == 0
    s = json.loads(perf.read_text())["signing"]
    assert s["rejected_replay"] == 1 and s["rejected_unsigned"] >= 1 and s["accepted"] >= 1
