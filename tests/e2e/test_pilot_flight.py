"""A pilot on the sticks against the real plant (lockstep): MANUAL_CONTROL forward in MANUAL drives the vehicle
north, neutral sticks give zero thrust, and in ALT_HOLD the heave stick takes it down while heading is held; at
release the vehicle stops near the depth where the stick was released and holds it."""
from __future__ import annotations

import time

import pytest

from gcs.client import VehicleClient
from tests.conftest import free_udp_port
from tests.fwproc import firmware_args, sitl_args

pytestmark = pytest.mark.e2e


def _fly(c: VehicleClient, sim_s: float, x=0, z=500, r=0):
    """Hold the sticks for ``sim_s`` of vehicle time (MANUAL_CONTROL every 20 ms of wall time); the last
    LOCAL_POSITION_NED and ACTUATOR_OUTPUT_STATUS."""
    end = c.vehicle_time_s + sim_s
    pos = out = None
    next_send = 0.0
    while c.vehicle_time_s < end or pos is None or out is None:
        now = time.monotonic()
        if now >= next_send:
            c.conn.mav.manual_control_send(1, x, 0, z, r, 0)
            next_send = now + 0.02
        m = c.pump(0.01)
        if m is not None and m.get_type() == "LOCAL_POSITION_NED":
            pos = m
        elif m is not None and m.get_type() == "ACTUATOR_OUTPUT_STATUS":
            out = m
    return pos, out


def test_sticks_drive_the_vehicle(spawn):
    plant_port, gcs_port = free_udp_port(), free_udp_port()
    spawn(sitl_args(plant_port, "--speedup", "4", "--quiet"), name="sitl")
    spawn(firmware_args(plant_port, gcs_port, "--controller", "pid"), name="fw")
    with VehicleClient(f"udpin:127.0.0.1:{gcs_port}") as c:
        c.wait_heartbeat(30)
        c.arm(True)                                           # MANUAL at boot
        start, _ = _fly(c, 1.0)
        pos, out = _fly(c, 20.0, x=800)                       # 80 % forward for 20 s
        assert pos.x - start.x > 10.0 and abs(pos.y - start.y) < 2.0, (start, pos)
        assert out.actuator[0] > 50.0 and out.actuator[1] > 50.0        # both horizontal thrusters ahead
        _pos, out = _fly(c, 1.0)                              # neutral sticks: no thrust
        assert list(out.actuator[:4]) == [0.0, 0.0, 0.0, 0.0]
        c.set_mode("ALT_HOLD")
        before, _ = _fly(c, 1.0)
        pos, _ = _fly(c, 15.0, z=0)                           # full down stick: the held depth on its leash
        assert pos.z - before.z > 1.0, (before.z, pos.z)      # the vehicle dives (1.4 m here)
        held, _ = _fly(c, 20.0)                               # stick released at pos.z
        assert abs(held.z - pos.z) < 0.5, (pos.z, held.z)     # it stops near the release depth (no runaway)
        later, _ = _fly(c, 5.0)
        assert abs(later.z - held.z) < 0.1, (held.z, later.z) # and holds it
