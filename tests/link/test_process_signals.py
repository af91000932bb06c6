"""SIGINT/SIGTERM: thrust to zero (a zero, disarmed HIL_ACTUATOR_CONTROLS), a last STATUSTEXT, the timing table,
exit 0. The test plays both the plant (a scripted socket) and the ground station (pymavlink)."""
from __future__ import annotations

import signal

import pytest

from pymavlink import mavutil

from gcs.client import VehicleClient
from tests.conftest import free_udp_port
from tests.fwproc import ScriptedPlant, firmware_args, heard

mavlink = mavutil.mavlink
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_zero_thrust_last_statustext_table_exit_0(spawn, sig):
    plant = ScriptedPlant()
    gcs_port = free_udp_port()
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        fw = spawn(firmware_args(plant.port, gcs_port, "--arm", "--mode", "POSHOLD"), name="fw")   # no --perf
        hb = plant.recv(timeout_s=20, type_="HEARTBEAT")      # udpout: the firmware speaks first
        assert hb is not None, fw.output()
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.base_mode & ARMED
        gcs.wait_heartbeat(timeout_s=10)
        # the hold is taken at the first state (x = 0, 3 m down); then the vehicle is 5 m west, 2 m higher
        replies = []
        for k in range(5):
            plant.odometry(k * 20_000, x=0.0 if k == 0 else -5.0, z=3.0 if k == 0 else 1.0)
            r = plant.recv(timeout_s=5)
            assert r is not None and r.time_usec == k * 20_000
            replies.append(r)
        assert replies[-1].mode & ARMED
        assert any(abs(c) > 0.01 for c in replies[-1].controls[:4])
        fw.popen.send_signal(sig)
        rc = fw.popen.wait(10)
        assert rc == 0, fw.output()
        # the plant's last word from the autopilot: zero thrust, disarmed, the stamp it answered last
        zero = plant.recv(timeout_s=2, cond=lambda m: not m.mode & ARMED)
        assert zero is not None
        assert list(zero.controls) == [0.0] * 16
        assert zero.time_usec == 4 * 20_000
        # the ground station hears why
        name = signal.Signals(sig).name
        assert heard(gcs, f"firmware stopping ({name})", 3.0), list(gcs.statustexts)
        out = fw.output()
        assert "timing:" in out and "wake-up lateness" in out
        for task in ("control", "gcs_link", "plant_hb", "failsafe", "perf"):
            assert f"\n{task} " in out
        assert "Traceback" not in out
    finally:
        gcs.close()
        plant.close()
