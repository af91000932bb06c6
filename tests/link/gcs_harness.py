"""An in-process bench for the ground-station link: a real core, a real GcsLink, a pymavlink ground station.

The link sends over real loopback UDP (``udpout``) to a pymavlink ``udpin`` socket owned by the test. Both clocks
the link sees are simulated and advanced by ``step()``: vehicle time (telemetry pacing) and wall time (protocol
timeouts, the ground-station-loss failsafe), so rate and timeout behaviour is checked exactly and without sleeps.
Loopback UDP delivers a datagram into the receiving socket before ``sendto`` returns, so whatever one side sent is
readable by the other at its next poll.
"""
from __future__ import annotations

import collections
import os
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

from pymavlink import mavutil                        # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from firmware_py.flight.core import AutopilotCore           # noqa: E402
from firmware_py.config.gains import load_gains             # noqa: E402
from firmware_py.link.gcs import GcsLink             # noqa: E402
from firmware_py.config.params import build_default_table   # noqa: E402
from firmware_py.runtime.perf import Perf                    # noqa: E402
from firmware_py.flight.topics import Health                # noqa: E402
from tests.conftest import free_udp_port             # noqa: E402

HOME = (38.40, -9.30)
GCS_SYSID, GCS_COMPID = 255, 190


class LinkBench:
    """``bench.step()`` advances both clocks and runs one ``link.update``; ``bench.expect(type)`` pumps until the
    ground station receives a message of that type."""

    def __init__(self, dt_us: int = 20_000, sysid: int = 1, url: str | None = None, **link_kw):
        gains = load_gains()
        self.params = build_default_table(gains)
        self.core = AutopilotCore(self.params, gains)
        self.health = Health()
        self.perf = Perf(50.0)
        self.core.state.valid = True
        self.health.plant_ok = self.health.plant_seen = True
        self.port = free_udp_port()
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=GCS_SYSID,
                                              source_component=GCS_COMPID, dialect="common")
        url = (url or "udpout:127.0.0.1:{port}").format(port=self.port)     # "{port}": the station's port
        if "trusted" in link_kw:
            link_kw["trusted"] = [u.format(port=self.port) for u in link_kw["trusted"]]
        self.link = GcsLink(url, self.core, self.params, self.health, self.perf, *HOME, sysid=sysid, **link_kw)
        self.sysid = sysid
        self.dt_us = dt_us
        self.t_us = 0
        self.wall_s = 1000.0
        self.auto_heartbeat = True       # the ground station sends HEARTBEAT once per simulated wall second
        self._next_hb = self.wall_s
        self.inbox: collections.deque = collections.deque(maxlen=20000)   # received, not yet claimed

    def close(self) -> None:
        self.link.close()
        self.gcs.close()

    # --- clocks -------------------------------------------------------------------------------------------
    def step(self, n: int = 1, dt_us: int | None = None, dwall_s: float | None = None) -> None:
        dt = self.dt_us if dt_us is None else dt_us
        dw = dt * 1e-6 if dwall_s is None else dwall_s
        for _ in range(n):
            self.t_us += dt
            self.wall_s += dw
            if self.auto_heartbeat and self.wall_s >= self._next_hb and self.gcs_connected():
                self._next_hb = self.wall_s + 1.0
                self.gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.link.update(self.t_us, self.wall_s)
            self.drain()             # keep the ground station's socket buffer from overflowing

    def gcs_connected(self) -> bool:
        """udpin learns the vehicle's address from its first datagram."""
        return bool(self.gcs.clients)

    # --- ground-station side ------------------------------------------------------------------------------
    def drain(self) -> list:
        """Every message waiting at the ground station's socket (also kept in the inbox for ``expect``)."""
        out = []
        while True:
            m = self.gcs.recv_match(blocking=False)
            if m is None:
                return out
            if m.get_type() != "BAD_DATA":
                out.append(m)
                self.inbox.append(m)

    def flush(self) -> None:
        """Forget everything received so far."""
        self.drain()
        self.inbox.clear()

    def expect(self, mtype, cond=None, max_steps: int = 500, timeout_s: float = 10.0, **step_kw):
        """The oldest unclaimed ``mtype`` message (a name or a set) satisfying ``cond``, stepping until it comes."""
        types = {mtype} if isinstance(mtype, str) else set(mtype)
        end = time.monotonic() + timeout_s
        for _ in range(max_steps):
            self.drain()
            for i, m in enumerate(self.inbox):
                if m.get_type() in types and (cond is None or cond(m)):
                    del self.inbox[i]
                    return m
            if time.monotonic() > end:
                break
            self.step(**step_kw)
        raise AssertionError(f"no {sorted(types)} after {max_steps} steps")

    def expect_text(self, cond, max_steps: int = 500):
        """The next STATUSTEXT (chunks reassembled by id, MAVLink 2) whose text satisfies ``cond``; (severity, text)."""
        parts: dict[int, list] = {}
        for _ in range(100):
            m = self.expect("STATUSTEXT", max_steps=max_steps)
            if m.id == 0:
                text = m.text
            else:
                parts.setdefault(m.id, []).append(m)
                chunks = sorted(parts[m.id], key=lambda c: c.chunk_seq)
                if len(m.text) == 50 and [c.chunk_seq for c in chunks] == list(range(len(chunks))):
                    continue                      # a full chunk: more may follow
                text = "".join(c.text for c in chunks)
                del parts[m.id]
            if cond(text):
                return m.severity, text
        raise AssertionError("no such STATUSTEXT")

    def collect(self, steps: int, **step_kw) -> list:
        """Forget the inbox, step ``steps`` times and return everything the ground station received meanwhile."""
        self.flush()
        self.step(steps, **step_kw)
        return self.take()

    def take(self) -> list:
        """Everything received and not claimed yet, oldest first; the inbox is empty afterwards."""
        self.drain()
        out = list(self.inbox)
        self.inbox.clear()
        return out

    def connect(self):
        """Wait for the vehicle HEARTBEAT (the ground station learns the vehicle's address) and answer it."""
        hb = self.expect("HEARTBEAT")
        self.gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._next_hb = self.wall_s + 1.0
        self.step()
        return hb

    def command(self, cmd: int, *params: float, use_int: bool = False, x: int = 0, y: int = 0):
        """Send COMMAND_LONG (or COMMAND_INT) and return its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            self.gcs.mav.command_int_send(self.sysid, 1, mavlink.MAV_FRAME_GLOBAL, cmd, 0, 0, *p[:4], x, y, p[6])
        else:
            self.gcs.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        return self.expect("COMMAND_ACK", lambda m: m.command == cmd)

    def upload(self, items: list[dict], use_int: bool = True) -> int:
        """A well-behaved upload; returns the MISSION_ACK type."""
        mav = self.gcs.mav
        mav.mission_count_send(self.sysid, 1, len(items), 0)
        while True:
            m = self.expect({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})
            if m.get_type() == "MISSION_ACK":
                return m.type
            self.send_item(items[m.seq], m.seq, use_int=use_int)

    def send_item(self, item: dict, seq: int, use_int: bool = True) -> None:
        f = dict(frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, current=0, autocontinue=1,
                 param1=0.0, param2=0.0, param3=0.0, param4=float("nan"), x=0, y=0, z=0.0)
        f.update(item)
        send = self.gcs.mav.mission_item_int_send if use_int else self.gcs.mav.mission_item_send
        send(self.sysid, 1, seq, f["frame"], f["command"], f["current"], f["autocontinue"], f["param1"],
             f["param2"], f["param3"], f["param4"], f["x"], f["y"], f["z"], 0)

    def download(self, use_int: bool = True) -> list:
        mav = self.gcs.mav
        mav.mission_request_list_send(self.sysid, 1, 0)
        count = self.expect("MISSION_COUNT").count
        items = []
        for seq in range(count):
            if use_int:
                mav.mission_request_int_send(self.sysid, 1, seq, 0)
                items.append(self.expect("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
            else:
                mav.mission_request_send(self.sysid, 1, seq, 0)
                items.append(self.expect("MISSION_ITEM", lambda m, s=seq: m.seq == s))
        mav.mission_ack_send(self.sysid, 1, 0, 0)
        return items


def home_item() -> dict:
    return dict(frame=mavlink.MAV_FRAME_GLOBAL, x=int(HOME[0] * 1e7), y=int(HOME[1] * 1e7), z=0.0)


def global_item(north: float, east: float, depth: float, **kw) -> dict:
    from auv_common.geo import global_from_ned
    lat, lon = global_from_ned(north, east, *HOME)
    d = dict(frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=round(lat * 1e7), y=round(lon * 1e7), z=-depth)
    d.update(kw)
    return d


def local_item(north: float, east: float, depth: float, **kw) -> dict:
    d = dict(frame=mavlink.MAV_FRAME_LOCAL_NED, x=round(north * 1e4), y=round(east * 1e4), z=depth)
    d.update(kw)
    return d


TABLE1 = [(10.0, 20.0, 10.0), (40.0, 20.0, 20.0), (50.0, 50.0, 10.0), (80.0, 60.0, 0.0)]
