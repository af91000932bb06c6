"""The same flight with the two real processes in lockstep over UDP, for comparison with the in-process flight.

``fly_lockstep(mission, controller, sim_time_s, workdir)`` starts ``auv-firmware`` (``--controller``, ``--home``
the mission's), uploads the mission as ``gcs.run.fly_mission`` does (global frames), arms and selects AUTO
before the plant exists (so both start from the same state, as the in-process flight does), then starts
``auv-sitl --max-time sim_time_s --log-states`` and waits for it to finish. Returns the plant's state log
(``sitl.hil.read_state_log`` records) and the wall time from the plant's first logged state to its exit.
Every child is stopped by PID, also on failure. ``sensors`` (a preset name or a sensor file) and ``seed`` fly the
plant's sensors (``auv-sitl --sensors --seed``, the GPS origin at home) and ``params`` are ``--param`` values of the
autopilot (e.g. ``{"NAV_SOURCE": 1}``: on the filter; the arming is forced, as before the plant exists the filter
cannot be aligned, and the core gives no thrust until it is).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import gcs  # noqa: F401
from auv_common.child import ChildProcess
from gcs.client import VehicleClient
from gcs.missions.model import Home, Mission
from pymavlink import mavutil

__all__ = ["fly_lockstep", "FORCE_ARM"]

FORCE_ARM = 21196.0          # MAV_CMD_COMPONENT_ARM_DISARM param2: arm although no plant is there yet
mavlink = mavutil.mavlink


def _free_udp_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly_lockstep(mission: Mission, controller: str, sim_time_s: float, workdir: Path,
                 home: Home | None = None, timeout_s: float = 600.0, sensors: str | None = None, seed: int = 0,
                 params: dict | None = None):
    """(state log records, plant wall time s) of one lockstep flight (see the module docstring)."""
    from sitl.hil import read_state_log
    home = home or mission.home or Home(38.40, -9.30, 0.0)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    plant_port, gcs_port = _free_udp_port(), _free_udp_port()
    log = workdir / f"lockstep-{controller}.states"
    children: list[ChildProcess] = []
    client = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        children.append(ChildProcess([py, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{plant_port}",
                                      "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--controller", controller,
                                      "--home", f"{home.lat_deg!r},{home.lon_deg!r}"]
                                     + [a for n, v in (params or {}).items() for a in ("--param", f"{n}={float(v)!r}")],
                                     workdir / f"firmware-{controller}.log"))
        client.wait_heartbeat(timeout_s=30)
        client.upload_mission(mission.to_global(home), home)
        client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_ARM)
        client.set_mode("AUTO")
        plant = ChildProcess([py, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{plant_port}", "--max-time",
                              repr(float(sim_time_s)), "--log-states", str(log), "--quiet"]
                             + ([] if sensors is None else
                                ["--sensors", sensors, "--seed", str(int(seed)),
                                 "--sensor", f"gps.origin_lat_deg={home.lat_deg!r}",
                                 "--sensor", f"gps.origin_lon_deg={home.lon_deg!r}"]),
                             workdir / f"sitl-{controller}.log")
        children.append(plant)
        end = time.monotonic() + timeout_s
        t0 = None
        while plant.poll() is None:
            if t0 is None and log.exists() and log.stat().st_size > 0:
                t0 = time.perf_counter()          # the plant is up and has logged its first state
            if time.monotonic() > end:
                raise TimeoutError(f"lockstep flight not finished after {timeout_s:g} s")
            client.pump(0.005)                     # the ground station's heartbeat keeps going
        wall = time.perf_counter() - (t0 if t0 is not None else time.perf_counter())
        if plant.poll() != 0:
            raise RuntimeError(f"auv-sitl exited with code {plant.poll()}: {' '.join(plant.tail()[-1:])}")
        return read_state_log(str(log)), wall
    finally:
        client.close()
        for c in reversed(children):
            c.stop()
