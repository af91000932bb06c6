"""Fly a mission and follow it to the end: upload, arm, MISSION_START (which enters AUTO; AUTO is set if it
did not), then watch until the last waypoint is accepted and the vehicle has station-kept for the requested
time (vehicle time).

- ``fly_mission(client, mission, ...) -> RunResult``: never raises for a failed flight; ``RunResult.ok`` and a
  one-line ``reason`` tell what happened (link lost, vehicle disarmed or left AUTO, failsafe, timeout, a
  ``check`` callback that reports a dead simulator child).
- ``Progress``: the live display: waypoint k/N, distance to it, depth, speed and thrusts; a progress bar
  rewritten in place on a TTY, plain lines otherwise (one per event and every ``line_period_s`` of vehicle time).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

from pymavlink import mavutil

from gcs.client import LinkError, VehicleClient, mode_name
from gcs.missions.model import Home, Mission

__all__ = ["fly_mission", "RunResult", "Progress", "default_timeout_s"]

mavlink = mavutil.mavlink


def default_timeout_s(points, station_keep_s: float) -> float:
    """A mission's default time-out, vehicle s from its start: the path from home (0, 0, 0) through ``points``
    (local NED, m) flown at an average 0.2 m/s, at least 120 s, plus the station keeping."""
    length, prev = 0.0, (0.0, 0.0, 0.0)
    for p in points:
        length += math.dist(prev, p)
        prev = p
    return max(120.0, length / 0.2) + station_keep_s


@dataclass
class RunResult:
    ok: bool
    reason: str
    n_waypoints: int = 0
    reached: list = field(default_factory=list)      # [(seq, vehicle_time_s)]
    start_s: float = math.nan                         # vehicle time of MISSION_START
    complete_s: float = math.nan                      # vehicle time the last waypoint was accepted
    end_s: float = math.nan

    @property
    def mission_time_s(self) -> float:
        return self.complete_s - self.start_s


class Progress:
    """Live progress on a stream; ``tty`` picks the bar (in place) or plain lines."""

    def __init__(self, stream=None, tty: bool | None = None, line_period_s: float = 10.0, quiet: bool = False):
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty() if tty is None else tty
        self.line_period_s = line_period_s
        self.quiet = quiet
        self._next_line_s = -math.inf
        self._next_draw = 0.0
        self._drawn = False

    def event(self, text: str) -> None:
        if self.quiet:
            return
        if self.tty and self._drawn:
            self.stream.write("\r\x1b[K")
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def update(self, t_s: float, k: int, n: int, dist_m: float, depth_m: float, speed_m_s: float, thrusts,
               phase: str, fraction: float) -> None:
        if self.quiet:
            return
        thr = " ".join(f"{f:+6.1f}" for f in thrusts)
        core = (f"t={t_s:7.1f}s wp {k}/{n} dist {dist_m:6.1f} m depth {depth_m:5.1f} m "
                f"speed {speed_m_s:4.2f} m/s thrust [{thr}] N {phase}")
        if self.tty:
            now = time.monotonic()
            if now < self._next_draw:
                return
            self._next_draw = now + 0.1
            width = 20
            filled = int(round(max(0.0, min(1.0, fraction)) * width))
            self.stream.write("\r\x1b[K[" + "#" * filled + "-" * (width - filled) + f"] {core}")
            self.stream.flush()
            self._drawn = True
        elif t_s >= self._next_line_s:
            self._next_line_s = t_s + self.line_period_s
            self.stream.write(core + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.tty and self._drawn and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


def fly_mission(client: VehicleClient, mission: Mission, *, local: bool = False, station_keep_s: float = 60.0,
                timeout_s: float | None = None, link_timeout_s: float = 5.0, progress: Progress | None = None,
                check=None, home: Home | None = None, position_rate_hz: float | None = 0.0,
                ready_timeout_s: float = 10.0) -> RunResult:
    """Upload ``mission``, arm, MISSION_START (AUTO), follow to completion plus ``station_keep_s``.

    ``timeout_s`` is in vehicle time from the start (default: the path length flown at an average 0.2 m/s, at
    least 120 s, plus the station keeping). ``check()`` is called between messages and may return a failure
    reason (str) to abort. ``link_timeout_s`` is wall time without any message from the vehicle.
    ``position_rate_hz``: LOCAL_POSITION_NED and ACTUATOR_OUTPUT_STATUS are asked for at this rate
    (SET_MESSAGE_INTERVAL) so that the log holds the position and the thrusts of every control tick (the thrust
    extremes are then the flight's own, not those of a 10 Hz sample); 0 (default) means the vehicle's loop rate
    (param LOOP_RATE), None leaves the vehicle's defaults. ``ready_timeout_s``: arming waits this long for the
    vehicle to report itself ready (``VehicleClient.arm``).
    """
    progress = progress or Progress(quiet=True)
    n = len(mission.items)
    res = RunResult(ok=False, reason="", n_waypoints=n)
    tracker = None
    try:
        home = home or client.get_home()
        wire = mission if local else mission.to_global(home)
        if local and not mission.is_local:
            wire = mission.to_local(home)
        points = mission.local_points(home)
        if position_rate_hz is not None:
            _stream_every_tick(client, position_rate_hz)
        client.upload_mission(wire, home)
        progress.event(f"uploaded {n} waypoints ({'MAV_FRAME_LOCAL_NED' if local else 'global'}) about home "
                       f"{home.lat_deg:.6f},{home.lon_deg:.6f}")
        # Arm in the idle mode (zero thrust, at rest), then MISSION_START, which puts the vehicle in AUTO at one
        # control tick (ArduPilot semantics): the mission clock starts exactly when the vehicle starts to move.
        # Setting AUTO first would start the mission a ground-station round trip before MISSION_START, a
        # vehicle-time gap that grows with the lockstep speed-up.
        client.arm(True, wait_s=ready_timeout_s, check=check)    # waits for the vehicle to be ready (its plant's first state, say)
        tracker = _Tracker(n, res, progress, points, station_keep_s, first_seq=1 if client.home_on_wire else 0)
        client.hooks.append(tracker)     # sees every message, also those consumed inside the waits below
        client.start_mission()
        hb = client.wait("HEARTBEAT", 5.0, "vehicle heartbeat after MISSION_START",
                         cond=lambda m: m.type != mavlink.MAV_TYPE_GCS)
        if hb.custom_mode != 3:
            client.set_mode("AUTO")
        progress.event(f"mission started at vehicle time {client.vehicle_time_s:.1f} s")
        if timeout_s is None:
            timeout_s = default_timeout_s(points, station_keep_s)
        while True:
            if check is not None:
                why = check()
                if why:
                    res.reason = why
                    return res
            msg = client.pump(0.2)
            now_s = client.vehicle_time_s
            if msg is None:
                if time.monotonic() - client.last_rx_wall > link_timeout_s:
                    res.reason = f"vehicle silent for {link_timeout_s:g} s (link lost)"
                    return res
                continue
            if msg.get_srcSystem() != client.target_system:
                continue
            t = msg.get_type()
            if t == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
                if not client.armed:
                    res.reason = "vehicle disarmed during the mission" + _why(client)
                    return res
                if client.custom_mode != 3:
                    res.reason = f"vehicle left AUTO (now {mode_name(client.custom_mode)})" + _why(client)
                    return res
            elif t == "STATUSTEXT" and msg.severity <= mavlink.MAV_SEVERITY_WARNING:
                progress.event(f"vehicle: {msg.text}")
            if res.complete_s == res.complete_s and now_s - res.complete_s >= station_keep_s:
                res.end_s = now_s
                res.ok = True
                res.reason = (f"mission complete: {n} waypoints in {res.mission_time_s:.1f} s, "
                              f"station keeping {now_s - res.complete_s:.1f} s")
                return res
            if res.start_s == res.start_s and now_s - res.start_s > timeout_s:
                res.reason = (f"timeout: waypoint {tracker.current}/{n} not reached after {timeout_s:.0f} s of "
                              "vehicle time" if res.complete_s != res.complete_s else "timeout during station keeping")
                return res
    except LinkError as e:
        res.reason = str(e)
        return res
    finally:
        if tracker is not None and tracker in client.hooks:
            client.hooks.remove(tracker)
        progress.close()


class _Tracker:
    """Dates the mission's events and drives the progress display, from every message the client receives.

    Events carry no timestamp: like gcs.summary, an event (MISSION_START's accepted COMMAND_ACK, a
    MISSION_ITEM_REACHED) is dated by the next LOCAL_POSITION_NED sample, which, with positions streamed at the
    loop rate, is the control tick it happened at.
    """

    def __init__(self, n: int, res: RunResult, progress: Progress, points, station_keep_s: float,
                 first_seq: int = 1):
        self.n, self.res, self.progress, self.points = n, res, progress, points
        self.shift = 1 - first_seq       # wire seq + shift = waypoint number 1..n (first_seq 0: no home item)
        self.station_keep_s = station_keep_s
        self.pending: list = []
        self.reached: set[int] = set()
        self.current = 1
        self.thrusts = (0.0, 0.0, 0.0, 0.0)
        self.started = False

    def __call__(self, msg) -> None:
        t = msg.get_type()
        res, n = self.res, self.n
        if t == "COMMAND_ACK":
            if msg.command == mavlink.MAV_CMD_MISSION_START and msg.result == 0 and not self.started:
                self.started = True
                self.pending.append("start")
        elif t == "MISSION_ITEM_REACHED":
            wp = msg.seq + self.shift
            if self.started and 1 <= wp <= n and wp not in self.reached:
                self.reached.add(wp)
                self.pending.append(wp)
                self.current = min(wp + 1, n)
        elif t == "MISSION_CURRENT":
            wp = msg.seq + self.shift
            if self.started and 1 <= wp <= n and len(self.reached) < n:
                self.current = max(self.current, wp)
        elif t == "ACTUATOR_OUTPUT_STATUS":
            self.thrusts = tuple(msg.actuator[:4])
        elif t == "LOCAL_POSITION_NED":
            pos = (msg.x, msg.y, msg.z)
            t_s = msg.time_boot_ms / 1000.0
            for ev in self.pending:
                if ev == "start":
                    res.start_s = t_s
                    continue
                res.reached.append((ev, t_s))
                self.progress.event(f"waypoint {ev}/{n} reached at t={t_s - res.start_s:.1f} s "
                                    f"(distance {_planar(pos, self.points[ev - 1]):.2f} m)")
                if ev == n:
                    res.complete_s = t_s
                    self.progress.event(f"mission complete in {res.mission_time_s:.1f} s; station keeping "
                                        f"{self.station_keep_s:g} s")
            self.pending.clear()
            if res.start_s != res.start_s:
                return
            speed = math.sqrt(msg.vx * msg.vx + msg.vy * msg.vy + msg.vz * msg.vz)
            dist = _planar(pos, self.points[self.current - 1])
            if res.complete_s == res.complete_s:
                phase = f"station keeping {t_s - res.complete_s:4.0f}/{self.station_keep_s:g} s"
                frac = 1.0
            else:
                phase, frac = "AUTO", min(len(self.reached) / n, 1.0)
            self.progress.update(t_s - res.start_s, self.current, n, dist, msg.z, speed, self.thrusts, phase, frac)


def _stream_every_tick(client: VehicleClient, rate_hz: float) -> None:
    if rate_hz <= 0.0:
        try:
            rate_hz, _t = client.param_get("LOOP_RATE", timeout_s=1.5)
        except LinkError:
            rate_hz = 50.0
    for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                   mavlink.MAVLINK_MSG_ID_SIM_STATE):      # the truth, sent only when flying on sensors
        client.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz, check=False)


def _planar(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _why(client: VehicleClient, within_s: float = 2.0) -> str:
    """The vehicle's latest warning (severity WARNING or worse) of the last ``within_s`` s of vehicle time, which
    says why it disarmed or changed mode (a failsafe); "" when there is none: no older or informational text."""
    now_ms = client.vehicle_time_ms
    for t_ms, sev, text in reversed(client.statustexts):
        if now_ms - t_ms > within_s * 1000.0:
            break
        if sev <= mavlink.MAV_SEVERITY_WARNING:
            return f" ({text})"
    return ""
