"""Lockstep determinism: the plant's trajectory is bit-identical with 0 % and 5 % packet loss between plant and
firmware, and at different ``--speedup`` paces.

Each run: the firmware starts first and the ground station (pymavlink, gcs.client) uploads the Table 1 mission,
arms and selects AUTO while no plant exists yet; then the loss-injecting proxy and the plant start, and the plant
flies 15 s of simulated time and logs every control step's state (float64) to a file. Lost states and lost
replies are both recovered by the plant's re-send of the same state (answered from the firmware's cache), so
the logs must be equal byte for byte.
"""
from __future__ import annotations

import re
import struct

from pymavlink import mavutil

from gcs.client import VehicleClient
from gcs.missions import load_mission, table1_path
from gcs.missions.model import Home
from tests.conftest import free_udp_port
from tests.fwproc import firmware_args, proxy_args, sitl_args

mavlink = mavutil.mavlink
SIM_TIME_S = 15
RECORD = struct.Struct("<q12d")        # sitl --log-states: t_us, then u v w p q r x y z phi theta psi
FORCE_ARM = 21196.0                    # MAV_CMD_COMPONENT_ARM_DISARM param2: arm although no plant is there yet


class Run:
    """One flight: firmware, ground station, proxy and plant on their own ports."""

    def __init__(self, spawn, tmp_path, name: str, loss: float, speedup: float):
        self.spawn, self.name, self.loss, self.speedup = spawn, name, loss, speedup
        self.proxy_port, self.plant_port, gcs_port = free_udp_port(), free_udp_port(), free_udp_port()
        self.log = tmp_path / f"{name}.states"
        self.gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
        self.fw = spawn(firmware_args(self.proxy_port, gcs_port), name=f"fw-{name}")
        self.plant = self.proxy = None

    def prepare(self) -> None:
        """Mission, arm, AUTO: all before the plant exists, so every run starts from the same state."""
        gcs = self.gcs
        gcs.wait_heartbeat(timeout_s=30)
        mission = load_mission(table1_path())
        gcs.upload_mission(mission, mission.home or Home(38.40, -9.30))
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_ARM)
        gcs.set_mode("AUTO")

    def start_plant(self) -> None:
        self.proxy = self.spawn(proxy_args(self.proxy_port, self.plant_port, self.loss, seed=7),
                                name=f"proxy-{self.name}")
        self.plant = self.spawn(sitl_args(self.plant_port, "--max-time", str(SIM_TIME_S), "--speedup",
                                          str(self.speedup), "--log-states", str(self.log), "--quiet"),
                                name=f"sitl-{self.name}")

    def finish(self) -> tuple[bytes, str, str]:
        """The state log, the plant's summary and the proxy's counters."""
        assert self.plant.popen.wait(5) == 0, self.plant.output()
        assert self.fw.alive(), self.fw.output()
        self.proxy.stop()
        self.fw.stop()
        self.gcs.close()
        return self.log.read_bytes(), self.plant.log_path.read_text(), self.proxy.log_path.read_text()


def fly_all(runs: list[Run]) -> list[tuple[bytes, str, str]]:
    """The runs side by side (each waits mostly on its peer): set up, start the plants, fly to the end."""
    try:
        for r in runs:
            r.prepare()
        for r in runs:
            r.start_plant()
        while any(r.plant.alive() for r in runs):
            for r in runs:
                r.gcs.pump(0.02)         # the ground stations keep their heartbeat going
        return [r.finish() for r in runs]
    finally:
        for r in runs:
            r.gcs.close()


def test_same_trajectory_with_loss_and_speedup(spawn, tmp_path):
    (ref, _, _), (lossy, lossy_summary, proxy_out), (paced, _, _) = fly_all([
        Run(spawn, tmp_path, "ref", loss=0.0, speedup=0),
        Run(spawn, tmp_path, "loss5", loss=0.05, speedup=0),
        Run(spawn, tmp_path, "speedup10", loss=0.0, speedup=10),
    ])
    n = len(ref) // RECORD.size
    assert n == SIM_TIME_S * 50 + 1 and len(ref) == n * RECORD.size     # t = 0 .. 15 s
    first, last = RECORD.unpack_from(ref, 0), RECORD.unpack_from(ref, (n - 1) * RECORD.size)
    moved = ((last[7] - first[7]) ** 2 + (last[8] - first[8]) ** 2) ** 0.5
    assert moved > 3.0 and last[9] > 1.0, (first, last)   # it flies toward waypoint 1 and dives
    # (the reference may have retries too: on a loaded machine a reply can take longer than the retry interval)

    retries = int(re.search(r"(\d+) retries", lossy_summary).group(1))
    dropped = re.search(r"up_dropped (\d+), down \d+, down_dropped (\d+)", proxy_out)
    assert dropped and int(dropped.group(1)) > 0 and int(dropped.group(2)) > 0, proxy_out
    assert retries > 0, lossy_summary
    assert lossy == ref, first_difference(ref, lossy)
    assert paced == ref, first_difference(ref, paced)


def first_difference(a: bytes, b: bytes) -> str:
    for i in range(min(len(a), len(b)) // RECORD.size):
        ra, rb = RECORD.unpack_from(a, i * RECORD.size), RECORD.unpack_from(b, i * RECORD.size)
        if ra != rb:
            return f"step {i}: {ra} != {rb}"
    return f"lengths {len(a)} != {len(b)}"
