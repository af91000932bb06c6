"""``auv-gcs`` with signing, against the real autopilot process over real UDP: ``signing setup`` (switching only
once the vehicle answers signed), signed commands, a station without the key or with the wrong one told why,
``signing disable``, no SETUP_SIGNING in the .tlog, and an idle station whose clock moved on by minutes (without
sleeping that long) still getting its command through."""
from __future__ import annotations

import hashlib
import subprocess

import pytest

from auv_common.signing import KeyStore, wall_timestamp
from gcs.client import LinkError, VehicleClient
from gcs.tlog import read_tlog
from tests.conftest import PYTHON, free_udp_port

pytestmark = pytest.mark.e2e
KEY = hashlib.sha256(b"seatrial").digest()


def vehicle(spawn, *extra: str) -> int:
    """An autopilot with no plant (a free, silent plant port) whose ground-station link sends to the port returned."""
    port = free_udp_port()
    spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{free_udp_port()}",
           "--gcs", f"udpout:127.0.0.1:{port}", *extra], name="fw")
    return port


def gcs(port: int, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "6", *args],
                          capture_output=True, text=True, timeout=timeout_s)


def test_auv_gcs_signing_setup_commands_refusals_and_disable(spawn, tmp_path):
    store = tmp_path / "signing.toml"
    port = vehicle(spawn, "--signing-store", str(store))
    tlog = tmp_path / "setup.tlog"
    r = gcs(port, "--tlog", str(tlog), "--signing-passphrase", "seatrial", "signing", "setup")
    assert r.returncode == 0 and "signing on" in r.stdout, (r.stdout, r.stderr)
    assert KeyStore(str(store)).load()[0] == KEY
    assert "SETUP_SIGNING" not in {m.get_type() for m in read_tlog(tlog)}     # a key never goes into a log
    assert KEY.hex() not in tlog.read_bytes().hex()

    r = gcs(port, "--signing-passphrase", "seatrial", "param", "set", "WP_KU", "0.6")
    assert r.returncode == 0 and "0.6" in r.stdout, (r.stdout, r.stderr)
    # no key: the vehicle ignores it and says why (its STATUSTEXT can be read without the key)
    r = gcs(port, "param", "get", "WP_KU")
    assert r.returncode == 1 and "Signing: refused" in r.stderr, r.stderr
    # the wrong key: the vehicle's frames do not verify, and the error says so instead of a bare time-out
    r = gcs(port, "--signing-passphrase", "not the key", "param", "get", "WP_KU")
    assert r.returncode == 1 and "bad signature" in r.stderr and "different key" in r.stderr, r.stderr
    # a key change without the current key, on an untrusted link: refused, a clear error, nothing changed
    r = gcs(port, "--signing-passphrase", "another", "signing", "setup")
    assert r.returncode == 1 and "nothing changed" in r.stderr, r.stderr
    assert KeyStore(str(store)).load()[0] == KEY
    # with the current key it is changed, then turned off
    r = gcs(port, "--signing-passphrase", "another", "signing", "setup", "--current-passphrase", "seatrial")
    assert r.returncode == 0, r.stderr
    assert KeyStore(str(store)).load()[0] == hashlib.sha256(b"another").digest()
    r = gcs(port, "--signing-passphrase", "another", "signing", "disable")
    assert r.returncode == 0 and "signing off" in r.stdout, (r.stdout, r.stderr)
    assert KeyStore(str(store)).load()[0] == bytes(32)
    r = gcs(port, "param", "get", "WP_KU")
    assert r.returncode == 0 and "0.6" in r.stdout, r.stderr


def test_a_station_that_signs_refuses_an_unsigned_vehicle(spawn):
    port = vehicle(spawn)
    r = gcs(port, "--signing-passphrase", "seatrial", "param", "get", "WP_KU")
    assert r.returncode == 1 and "unsigned" in r.stderr and "signing setup" in r.stderr, r.stderr


def test_an_idle_station_still_gets_its_command_through(spawn):
    """The station's signing timestamp follows its clock at every message. A station whose timestamp was set
    minutes ago and only counted up since (pymavlink's own behaviour) is a stream too old for a vehicle that has
    not seen it yet: refused. The clock is moved, not slept through."""
    port = vehicle(spawn, "--signing-passphrase", "seatrial")
    t0 = wall_timestamp() - 5 * 60 * 100_000               # the session started five minutes ago
    stale = VehicleClient(f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_clock=lambda: t0)
    try:
        stale.wait_heartbeat(10)
        with pytest.raises(LinkError, match="no COMMAND_ACK"):
            stale.command(512, 148, timeout_s=0.5)          # REQUEST_MESSAGE AUTOPILOT_VERSION
    finally:
        stale.close()
    offset = [t0 - wall_timestamp()]
    c = VehicleClient(f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_clock=lambda: wall_timestamp() + offset[0])
    try:
        c.wait_heartbeat(10)
        offset[0] = 0                                        # five minutes later, and nothing sent meanwhile
        assert c.command(512, 148, timeout_s=1.0) == 0
        assert c.param_get("WP_KU")[0] == pytest.approx(0.8)
    finally:
        c.close()
