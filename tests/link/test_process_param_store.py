"""Parameter storage of the real firmware process: a PARAM_SET survives a restart, the command line still wins,
and MAV_CMD_PREFLIGHT_STORAGE writes, reads and resets it (refused while armed, and read/write without a store);
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN restarts the process in place (with the stored values) or ends it."""
from __future__ import annotations

import pytest

from gcs.client import VehicleClient
from tests.conftest import free_udp_port, wait_until
from tests.fwproc import ScriptedPlant, firmware_args

mavlink = pytest.importorskip("pymavlink.dialects.v20.common")

STORAGE = mavlink.MAV_CMD_PREFLIGHT_STORAGE
RESET = 2          # PARAM_RESET_CONFIG_DEFAULT (PARAM_RESET_FACTORY_DEFAULT in pymavlink 2.4.50's common.xml)


class Vehicle:
    """One firmware process (real time, no plant states needed) and a ground station on its link."""

    def __init__(self, spawn, *extra: str):
        self.plant = ScriptedPlant()
        port = free_udp_port()
        self.gcs = VehicleClient(f"udpin:127.0.0.1:{port}")
        self.proc = spawn(firmware_args(self.plant.port, port, "--realtime", "--rate", "20", *extra), name="fw")
        self.gcs.wait_heartbeat(timeout_s=20)

    def stop(self) -> None:
        self.proc.stop()
        self.gcs.close()
        self.plant.close()


def test_a_param_set_survives_a_restart_and_the_command_line_wins(spawn, tmp_path):
    store = tmp_path / "store.toml"
    v = Vehicle(spawn, "--param-store", str(store))
    try:
        assert v.gcs.param_get("WP_KU")[0] == pytest.approx(0.8)
        assert v.gcs.param_set("WP_KU", 1.25) == pytest.approx(1.25)
        assert v.gcs.param_set("CTL_TYPE", 1) == 1
        # written by the 1 Hz task, not in the PARAM_SET
        assert wait_until(lambda: store.exists() and "KU = 1.25" in store.read_text(), 5.0)
        assert "TYPE = 1" in store.read_text()
    finally:
        v.stop()
    assert v.proc.popen.returncode == 0

    v = Vehicle(spawn, "--param-store", str(store))
    try:
        assert v.gcs.param_get("WP_KU")[0] == pytest.approx(1.25)
        assert v.gcs.param_get("CTL_TYPE")[0] == 1
    finally:
        v.stop()

    v = Vehicle(spawn, "--param-store", str(store), "--param", "WP_KU=0.5", "--controller", "pid")
    try:
        assert v.gcs.param_get("WP_KU")[0] == pytest.approx(0.5)
        assert v.gcs.param_get("CTL_TYPE")[0] == 0
    finally:
        v.stop()
    assert "KU = 1.25" in store.read_text()                  # a one-run override is not stored


def test_preflight_storage_write_read_and_reset(spawn, tmp_path):
    store = tmp_path / "store.toml"
    v = Vehicle(spawn, "--param-store", str(store), "--param", "WP_KS=2.0")
    g = v.gcs
    try:
        assert g.param_set("WP_KU", 1.5) == pytest.approx(1.5)
        assert g.command(STORAGE, mavlink.PARAM_WRITE_PERSISTENT, -1) == mavlink.MAV_RESULT_ACCEPTED
        assert "KU = 1.5" in store.read_text()               # written before the ACK
        assert g.param_set("WP_KU", 2.5) == pytest.approx(2.5)
        assert g.command(STORAGE, mavlink.PARAM_READ_PERSISTENT, -1) == mavlink.MAV_RESULT_ACCEPTED
        assert g.param_get("WP_KU")[0] == pytest.approx(1.5)  # the stored value again

        assert g.command(STORAGE, RESET, -1) == mavlink.MAV_RESULT_ACCEPTED
        # the vehicle announces the new values itself (every PARAM_VALUE, as after a PARAM_REQUEST_LIST)
        pv = g.wait("PARAM_VALUE", 3.0, "PARAM_VALUE of WP_KU", cond=lambda m: m.param_id == "WP_KU")
        assert pv.param_value == pytest.approx(0.8)
        assert g.param_get("WP_KU")[0] == pytest.approx(0.8)
        assert g.param_get("WP_KS")[0] == pytest.approx(2.0)  # the start-up value is the default of the run
        assert "KU =" not in store.read_text()

        # armed (forced: no plant state): refused, nothing changes
        assert g.param_set("WP_KU", 1.75) == pytest.approx(1.75)
        g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
        assert g.command(STORAGE, RESET, -1, check=False) == \
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert g.param_get("WP_KU")[0] == pytest.approx(1.75)
        g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert g.command(STORAGE, 7, -1, check=False) == mavlink.MAV_RESULT_DENIED     # no such action
    finally:
        v.stop()
    assert "KU = 1.75" in store.read_text()                  # written at shutdown at the latest


def test_without_a_store_write_and_read_are_denied_and_reset_works(spawn):
    v = Vehicle(spawn)
    g = v.gcs
    try:
        assert g.param_set("WP_KU", 1.5) == pytest.approx(1.5)
        for action in (mavlink.PARAM_WRITE_PERSISTENT, mavlink.PARAM_READ_PERSISTENT):
            assert g.command(STORAGE, action, -1, check=False) == mavlink.MAV_RESULT_DENIED
        assert "--param-store" in g.last_statustext()
        assert g.param_get("WP_KU")[0] == pytest.approx(1.5)
        assert g.command(STORAGE, RESET, -1) == mavlink.MAV_RESULT_ACCEPTED
        assert g.param_get("WP_KU")[0] == pytest.approx(0.8)
    finally:
        v.stop()


def test_auv_gcs_param_store_and_reset(spawn, tmp_path):
    import subprocess

    from tests.conftest import PYTHON
    store = tmp_path / "store.toml"
    v = Vehicle(spawn, "--param-store", str(store), "--param", "FS_GCS_TIMEOUT=60")
    port = v.gcs.conn.port.getsockname()[1]
    v.gcs.close()                                            # the ground-station port is auv-gcs's now

    def cli(*args):
        return subprocess.run([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20",
                               *args], capture_output=True, text=True, timeout=60)
    try:
        assert cli("param", "set", "WP_KU", "1.5").returncode == 0
        r = cli("param", "store")
        assert r.returncode == 0 and "Parameters stored" in r.stdout, (r.stdout, r.stderr)
        assert "KU = 1.5" in store.read_text()
        r = cli("reboot")
        assert r.returncode == 0 and "Rebooting" in r.stdout, (r.stdout, r.stderr)
        assert cli("param", "get", "WP_KU").stdout.split() == ["WP_KU", "1.5"]    # from the store, after the boot
        r = cli("param", "reset")
        assert r.returncode == 0 and "reset to defaults" in r.stdout, (r.stdout, r.stderr)
        assert cli("param", "get", "WP_KU").stdout.split() == ["WP_KU", "0.8"]
        assert "KU =" not in store.read_text()
        r = cli("param", "store", "extra")
        assert r.returncode == 2 and "expected 0 argument" in r.stderr
    finally:
        v.proc.stop()
        v.plant.close()


def test_reboot_starts_again_in_place_with_the_stored_parameters_and_shutdown_ends(spawn, tmp_path):
    store = tmp_path / "store.toml"
    v = Vehicle(spawn, "--param-store", str(store), "--arm")
    g = v.gcs
    pid = v.proc.popen.pid
    REBOOT = mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
    try:
        assert g.param_set("WP_KU", 1.5) == pytest.approx(1.5)
        assert g.command(REBOOT, 1, check=False) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED   # armed
        g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert g.command(REBOOT, 3, check=False) == mavlink.MAV_RESULT_UNSUPPORTED           # bootloader
        before = g.wait("SYSTEM_TIME", 5.0, "SYSTEM_TIME").time_boot_ms
        assert g.command(REBOOT, 1) == mavlink.MAV_RESULT_ACCEPTED
        # the same process boots again: vehicle time starts over, the stored value is back, not armed
        again = g.wait("SYSTEM_TIME", 20.0, "SYSTEM_TIME after the reboot", cond=lambda m: m.time_boot_ms < before)
        assert again is not None and v.proc.popen.poll() is None and v.proc.popen.pid == pid
        hb = g.wait("HEARTBEAT", 5.0, "HEARTBEAT", cond=lambda m: m.type == mavlink.MAV_TYPE_SUBMARINE)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED      # --arm is not applied at a reboot
        assert g.param_get("WP_KU")[0] == pytest.approx(1.5)
        assert g.command(REBOOT, 2) == mavlink.MAV_RESULT_ACCEPTED         # shut down: the process ends, 0
        assert v.proc.popen.wait(20) == 0
    finally:
        v.stop()
    assert "stopped (reboot)" in v.proc.output() and "stopped (shutdown)" in v.proc.output()


def test_the_mission_store_keeps_the_mission_across_a_reboot_and_a_restart(spawn, tmp_path):
    from gcs.missions import load_mission, table1_path
    store = tmp_path / "mission.toml"
    v = Vehicle(spawn, "--mission-store", str(store), "--home", "38.40,-9.30")
    g = v.gcs
    REBOOT = mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
    try:
        home = g.get_home()
        g.upload_mission(load_mission(table1_path()), home)
        _home, sent = g.download_mission()
        assert wait_until(lambda: store.exists() and store.read_text().count("[[waypoint]]") == 4, 5.0)
        assert g.command(REBOOT, 1) == mavlink.MAV_RESULT_ACCEPTED
        g.wait("SYSTEM_TIME", 20.0, "SYSTEM_TIME after the reboot", cond=lambda m: m.time_boot_ms < 2000)
        _home, got = g.download_mission()
        assert got.items == sent.items and len(got.items) == 4          # the same items, bit for bit
        g.clear_mission()
        assert wait_until(lambda: "[[waypoint]]" not in store.read_text(), 5.0)
        g.upload_mission(load_mission(table1_path()), home)
    finally:
        v.stop()
    assert store.read_text().count("[[waypoint]]") == 4       # the last upload, written at shutdown at the latest
    v = Vehicle(spawn, "--mission-store", str(store), "--home", "38.40,-9.30")
    try:
        _home, got = v.gcs.download_mission()
        assert got.items == sent.items
    finally:
        v.stop()
