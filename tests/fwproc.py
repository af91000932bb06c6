"""Test utilities for driving ``python -m firmware_py`` as a process: command lines and a scripted plant socket."""
from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from tests.conftest import PYTHON  # noqa: E402

NAN21 = [math.nan] * 21
PROXY = str(Path(__file__).resolve().parent / "udp_proxy.py")


def firmware_args(sim_port: int, gcs_port: int, *extra: str) -> list[str]:
    return [PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}",
            "--gcs", f"udpout:127.0.0.1:{gcs_port}", *extra]


def sitl_args(port: int, *extra: str) -> list[str]:
    return [PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{port}", *extra]


def proxy_args(listen_port: int, plant_port: int, loss: float, seed: int = 1) -> list[str]:
    return [PYTHON, PROXY, "--listen", f"127.0.0.1:{listen_port}", "--to", f"127.0.0.1:{plant_port}",
            "--loss", str(loss), "--seed", str(seed)]


def quaternion(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """q = (w, x, y, z), body -> NED, from Euler zyx angles (rad)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


class ScriptedPlant:
    """The plant's end of the HIL link, played by the test: a udpin socket; ODOMETRY out, replies in."""

    def __init__(self, port: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_PERIPHERAL)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.peer = None
        self.received: list = []

    def close(self) -> None:
        self.sock.close()

    def recv(self, timeout_s: float = 2.0, type_: str = "HIL_ACTUATOR_CONTROLS", cond=None):
        """The next message of ``type_`` (all messages are kept in ``received``), or None after the timeout."""
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(max(1e-3, left))
            try:
                data, addr = self.sock.recvfrom(4096)
            except socket.timeout:
                return None
            self.peer = addr
            for m in self.rx.parse_buffer(data) or ():
                self.received.append(m)
                if m.get_type() == type_ and (cond is None or cond(m)):
                    return m

    def odometry(self, t_us: int, x=0.0, y=0.0, z=0.0, q=(1.0, 0.0, 0.0, 0.0), uvw=(0.0, 0.0, 0.0),
                 pqr=(0.0, 0.0, 0.0), frame=mavlink.MAV_FRAME_LOCAL_NED) -> None:
        msg = mavlink.MAVLink_odometry_message(t_us, frame, mavlink.MAV_FRAME_BODY_FRD, x, y, z, list(q),
                                               *uvw, *pqr, NAN21, NAN21, 0,
                                               mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
        self.send_raw(msg.pack(self.mav))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)


def heard(gcs, text: str, timeout_s: float) -> bool:
    """Pump a ``gcs.client.VehicleClient`` until a STATUSTEXT containing ``text`` has arrived, or the timeout."""
    end = time.monotonic() + timeout_s
    while True:
        if any(text in t for _, _, t in gcs.statustexts):
            return True
        if time.monotonic() > end:
            return False
        gcs.pump(0.05)
