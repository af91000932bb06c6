"""Plant silence against the real plant process: the plant is paused (SIGSTOP) and resumed (SIGCONT).

Expected: thrust to zero, the failsafe visible to the ground station (HEARTBEAT system_status CRITICAL, a
STATUSTEXT), and recovery when states come again (ACTIVE, thrust back, a STATUSTEXT).
"""
from __future__ import annotations

import os
import signal
import time

from pymavlink import mavutil

from gcs.client import VehicleClient
from tests.conftest import free_udp_port, wait_until
from tests.fwproc import firmware_args, heard, sitl_args

mavlink = mavutil.mavlink
AOS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS


def thrusts(gcs: VehicleClient, timeout_s: float = 3.0) -> list[float]:
    """The four thrusts (N) of a fresh ACTUATOR_OUTPUT_STATUS, asked for with MAV_CMD_REQUEST_MESSAGE."""
    gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, AOS)
    return list(gcs.wait("ACTUATOR_OUTPUT_STATUS", timeout_s, "ACTUATOR_OUTPUT_STATUS").actuator[:4])


def working(t: list[float]) -> list[float] | None:
    """The thrusts if some thruster pushes more than 0.5 N, else None."""
    return t if any(abs(v) > 0.5 for v in t) else None


def status(gcs: VehicleClient, timeout_s: float = 3.0) -> int:
    """system_status of the next vehicle HEARTBEAT."""
    hb = gcs.wait("HEARTBEAT", timeout_s, "vehicle HEARTBEAT", cond=lambda m: m.type == mavlink.MAV_TYPE_SUBMARINE)
    return hb.system_status


def test_plant_silence_failsafe_and_recovery(spawn):
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        plant = spawn(sitl_args(sim_port, "--speedup", "1", "--depth", "5", "--quiet"), name="sitl")
        fw = spawn(firmware_args(sim_port, gcs_port, "--param", "PLANT_TIMEOUT=0.3"), name="fw")
        gcs.wait_heartbeat(timeout_s=20)
        assert heard(gcs, "plant link up", 10), fw.output()
        gcs.arm(True)
        gcs.set_mode("POSHOLD")          # hold 5 m down against the residual buoyancy: the thrusters work
        before = wait_until(lambda: working(thrusts(gcs)), 5.0, interval_s=0.1)
        assert before, "no thrust in POSHOLD"
        assert status(gcs) == mavlink.MAV_STATE_ACTIVE

        os.kill(plant.pid, signal.SIGSTOP)
        try:
            assert heard(gcs, "plant silent", 5), list(gcs.statustexts)
            assert status(gcs) == mavlink.MAV_STATE_CRITICAL
            assert thrusts(gcs) == [0.0] * 4
            assert gcs.armed                # the failsafe cuts thrust, it does not disarm
        finally:
            os.kill(plant.pid, signal.SIGCONT)
        assert heard(gcs, "plant link restored", 5), list(gcs.statustexts)
        t_end = time.monotonic() + 5
        while status(gcs) != mavlink.MAV_STATE_ACTIVE:
            assert time.monotonic() < t_end, "system_status did not return to ACTIVE"
        assert wait_until(lambda: working(thrusts(gcs)), 5.0, interval_s=0.1), "no thrust after recovery"
        assert fw.alive() and plant.alive()
    finally:
        gcs.close()
