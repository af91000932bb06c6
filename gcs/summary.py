"""The paper's results judged from a flight's .tlog alone (never from the autopilot's internal state).

- ``load_flight(path) -> Flight``: positions (LOCAL_POSITION_NED), pitch (ATTITUDE), thrusts
  (ACTUATOR_OUTPUT_STATUS, N), the mission as it was uploaded (the ground station's MISSION_ITEM_INT frames
  and HOME_POSITION), MISSION_START's acknowledgement, MISSION_ITEM_REACHED events, the parameters read
  (PARAM_VALUE) and the loop statistics (NAMED_VALUE_FLOAT), all on the vehicle's clock (time_boot_ms).
- ``summarize(flight) -> dict``: the public keys of ``summary.json`` per run:
  ``waypoints`` [{seq, time_s, miss_distance_m, depth_error_m, radius_m, overshoot_m, depth_m (the waypoint's)}],
  ``mission_time_s``, ``station_keeping`` {duration_s, max_radius_m, neighbourhood_m, required_s}, ``max_thrust_n``,
  ``min_thrust_n``, ``max_abs_pitch_deg``, ``loop`` {rate_hz, ticks_per_wall_s, realtime_factor, overruns,
  wake_p99_us}, ``overshoot_m``, ``at_surface_end_s`` (how long a run short of its last waypoint ends within
  SURFACE_DEPTH_M of the surface; None for a completed mission) and ``checks`` (the section 3 assertions, each True/False).
- ``conclusions(runs) -> dict``: LQR faster than PID; beta > 0 overshoots less than beta = 0.
- ``track_errors(flight) -> dict``: cross-track and depth error along the mission's legs (RMS and max).
- ``verdict(summary, ended) -> (success, reason)``: one run judged from its summary: every waypoint in order,
  station keeping held, every check true. A time-out short of a waypoint deeper than 1 m, after the last
  SURFACED_S (10 s) or more at the surface, is ``surfaced: waypoint k/N not reached, ...`` (a thruster lost, a
  failsafe's SURFACE), other time-outs ``timeout: ...``. auv-sim and the in-process flights of ``auv-campaign``
  (``gcs.campaign``, which builds a ``Flight`` from what its autopilot saw) are judged by these same functions.
- Flown on the navigation filter (``auv-sim --nav ekf``): the vehicle relays the plant's truth as SIM_STATE
  right after each LOCAL_POSITION_NED (the estimate); then ``pos`` is the truth, ``est_pos`` the estimate, every
  figure above is judged from the truth, and ``navigation`` gives the estimate's error (RMS and max,
  horizontal and depth) from MISSION_START to the end (docs/navigation.md). One exception: the circle of
  acceptance (eq. 3) is the autopilot's test on its own position, so ``within_coa`` checks the estimate's
  distance (``estimate_miss_distance_m``, beside the truth's ``miss_distance_m``, which may exceed the radius
  by up to the navigation error).

Definitions (docs/simulation.md):
- ``time_s`` of a waypoint: vehicle time of the first LOCAL_POSITION_NED sample after its
  MISSION_ITEM_REACHED, minus the same for MISSION_START's acknowledgement; ``mission_time_s`` is that of
  the last waypoint (station keeping excluded). With positions streamed at the loop rate (``fly_mission``
  asks for it) that sample is the control tick at which the autopilot decided, so both are exact to a tick.
- ``miss_distance_m``: planar distance to the waypoint at that sample (eq. 3, must be <= the radius);
  ``depth_error_m``: |z - z_k| there (eq. 6, must be < 1 m).
- ``overshoot_m`` of a turning waypoint k < N: after the switch the LOS law (eq. 2) steers straight at
  waypoint k+1, so the ideal path is the line from the switch point to it; the overshoot is the largest
  planar distance from that line until waypoint k+1 is accepted: how wide the turn swings out. For the last
  waypoint it is how far the vehicle went beyond the waypoint along its incoming leg while station keeping.
  The run's ``overshoot_m`` is the mean over the turning waypoints 1..N-1.
- ``track_errors``: leg k runs from waypoint k-1 (the start position for k = 1) to waypoint k and is flown from the
  acceptance of waypoint k-1 (the start) to that of waypoint k (the end of the log if never accepted); the
  station keeping is not part of it. The cross-track error is the planar distance to the leg's segment, the depth
  error |z - z_leg| with z_leg interpolated between the two waypoints' depths at the along-track position.
- ``loop.rate_hz``: the control loop rate in vehicle time, from the LOCAL_POSITION_NED stamps of the flight
  (MISSION_START to the end of the log), which ``fly_mission`` streams once per control tick: ticks over the
  vehicle time they span, a gap of k median spacings counted as k ticks (a dropped frame is not a slower loop;
  a gap within the 1 ms resolution of ``time_boot_ms`` is one tick).
  ``loop.realtime_factor``: vehicle time over wall time (the tlog's receive stamps) of the same samples.
  ``loop.ticks_per_wall_s``: the autopilot's own LOOP_HZ (median), control ticks per wall second.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from auv_common.geo import ned_from_global
from gcs.tlog import read_tlog, vehicle_time_ms

__all__ = ["Flight", "load_flight", "summarize", "conclusions", "track_errors", "verdict", "nav_error", "LIMITS",
           "LOOP_NAMES"]

mavlink = mavutil.mavlink

LIMITS = {"thrust_max_n": 120.0, "thrust_min_n": -85.0, "pitch_max_deg": 20.0, "depth_tol_m": 1.0,
          "station_keeping_s": 60.0}
# NAMED_VALUE_FLOAT names the autopilot publishes its loop statistics under (docs/mavlink.md)
LOOP_NAMES = {"ticks_per_wall_s": ("LOOPHZ", "LOOP_HZ"), "overruns": ("OVERRUN", "OVERRUNS"),
              "wake_p99_us": ("WAKEP99", "WAKE_P99", "WAKE_P99US")}
_TOL = 1e-6


@dataclass
class Flight:
    path: str
    vehicle_sysid: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))      # s, vehicle time of LOCAL_POSITION_NED
    t_wall: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s, the tlog's wall stamp of each of them
    pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # north, east, down, m
    pitch_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pitch_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    thrust_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    thrust_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    home: tuple | None = None                                       # (lat, lon, alt)
    waypoints: list = field(default_factory=list)                   # [(north, east, depth, radius_m, hold_s)]
    start_s: float = math.nan
    reached: list = field(default_factory=list)                     # [(seq, vehicle_time_s)], in order
    params: dict = field(default_factory=dict)
    loop: dict = field(default_factory=dict)                        # name -> [(vehicle time s, value)]
    statustexts: list = field(default_factory=list)                 # [(vehicle_time_s, severity, text)]
    end_s: float = math.nan
    est_pos: np.ndarray | None = None      # the estimate (LOCAL_POSITION_NED) when pos is the truth (SIM_STATE)

    @property
    def label(self) -> str:
        return Path(self.path).stem

    def default_radius_m(self) -> float:
        r = self.params.get("WP_RADIUS", 0.0)
        if r > 0.0:
            return r
        return 2.0 * self.params.get("VEH_LENGTH", 2.4)          # eq. (3): rho = 2 L


def load_flight(path: str | Path) -> Flight:
    """Read one flight's .tlog (see module docstring)."""
    fl = Flight(path=str(path))
    t_ms = None
    ts, tws, ps, pts, pds, tts, tns = [], [], [], [], [], [], []
    truth: list = []              # SIM_STATE position paired with each LOCAL_POSITION_NED (None: none came)
    pending: list = []            # events waiting for the next position sample: ("start" | seq)
    last_stamp = math.nan
    gcs_items: dict[int, object] = {}
    count = 0
    home_pos = None
    first = 1                     # wire seq of the first waypoint: 1 on ArduPilot (home is item 0), else 0
    for m in read_tlog(path):
        typ = m.get_type()
        src = m.get_srcSystem()
        if typ == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS and not fl.vehicle_sysid:
            fl.vehicle_sysid = src
            first = 1 if m.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else 0
        from_vehicle = src == fl.vehicle_sysid and src != 255
        if not from_vehicle:
            if typ == "MISSION_COUNT" and getattr(m, "mission_type", 0) == 0:
                count, gcs_items = m.count, {}
            elif typ == "MISSION_ITEM_INT" and getattr(m, "mission_type", 0) == 0 and m.seq < count:
                gcs_items[m.seq] = m
            continue
        ms = vehicle_time_ms(m)
        if ms is not None:
            t_ms = ms
            last_stamp = ms / 1000.0 if last_stamp != last_stamp else max(last_stamp, ms / 1000.0)
        now = t_ms / 1000.0 if t_ms is not None else math.nan
        if typ == "SIM_STATE":
            if ps and home_pos is not None and len(truth) < len(ps):     # the truth of the last position sample
                n_, e_ = ned_from_global(m.lat_int / 1e7, m.lon_int / 1e7, home_pos[0], home_pos[1])
                truth.extend([None] * (len(ps) - 1 - len(truth)))
                truth.append((n_, e_, -m.alt))
            continue
        if typ == "LOCAL_POSITION_NED":
            ts.append(m.time_boot_ms / 1000.0)
            tws.append(getattr(m, "_timestamp", math.nan))
            ps.append((m.x, m.y, m.z))
            for ev in pending:
                if ev == "start":
                    fl.start_s = ts[-1]
                else:
                    fl.reached.append((ev, ts[-1]))
            pending.clear()
        elif typ == "ATTITUDE":
            pts.append(m.time_boot_ms / 1000.0)
            pds.append(math.degrees(m.pitch))
        elif typ == "ACTUATOR_OUTPUT_STATUS":
            tts.append(m.time_usec / 1e6)
            tns.append(tuple(m.actuator[:4]))
        elif typ == "HOME_POSITION":
            home_pos = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        elif typ == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_MISSION_START \
                and m.result == mavlink.MAV_RESULT_ACCEPTED and math.isnan(fl.start_s) and "start" not in pending:
            pending.append("start")
        elif typ == "MISSION_ITEM_REACHED":
            wp = m.seq + 1 - first                    # waypoint number, 1..N
            if wp not in {s for s, _ in fl.reached} and wp not in pending:
                pending.append(wp)
        elif typ == "PARAM_VALUE":
            fl.params[m.param_id] = float(m.param_value)
        elif typ == "NAMED_VALUE_FLOAT":
            fl.loop.setdefault(m.name, []).append((now, float(m.value)))
        elif typ == "STATUSTEXT":
            fl.statustexts.append((now, m.severity, m.text))
    fl.t, fl.t_wall, fl.pos = np.asarray(ts, float), np.asarray(tws, float), np.asarray(ps, float).reshape(-1, 3)
    if truth and sum(v is not None for v in truth) >= 0.5 * len(ps):
        truth.extend([None] * (len(ps) - len(truth)))
        first_t = next(v for v in truth if v is not None)
        tp = np.empty((len(ps), 3))
        last = first_t
        for i, v in enumerate(truth):            # a sample without its SIM_STATE takes the one before
            last = v if v is not None else last
            tp[i] = last
        fl.est_pos, fl.pos = fl.pos, tp
    fl.pitch_t, fl.pitch_deg = np.asarray(pts, float), np.asarray(pds, float)
    fl.thrust_t, fl.thrust_n = np.asarray(tts, float), np.asarray(tns, float).reshape(-1, 4)
    for ev in pending:            # events after the last position sample (a log cut short)
        if ev == "start":
            fl.start_s = last_stamp
        else:
            fl.reached.append((ev, last_stamp))
    fl.end_s = last_stamp
    fl.home = home_pos
    if home_pos is None and first == 1 and 0 in gcs_items:
        fl.home = (gcs_items[0].x / 1e7, gcs_items[0].y / 1e7, gcs_items[0].z)
    for seq in range(first, count):
        it = gcs_items.get(seq)
        if it is None:
            break
        if it.frame == mavlink.MAV_FRAME_LOCAL_NED:
            n, e, d = it.x / 1e4, it.y / 1e4, it.z
        else:
            if fl.home is None:
                break
            n, e = ned_from_global(it.x / 1e7, it.y / 1e7, fl.home[0], fl.home[1])
            d = -it.z if it.frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) \
                else fl.home[2] - it.z
        fl.waypoints.append((n, e, d, float(it.param2), float(it.param1)))
    return fl


def _pos_at(fl: Flight, t_s: float) -> np.ndarray:
    """The position sample at vehicle time ``t_s`` (the first one at or after it)."""
    i = min(int(np.searchsorted(fl.t, t_s - 1e-9)), len(fl.t) - 1)
    return fl.pos[i].copy()


def _line_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar distance of each point to the infinite line through a and b."""
    d = b - a
    norm = float(np.hypot(*d))
    if norm < 1e-9:
        return np.hypot(*(points - a).T)
    return np.abs((points[:, 0] - a[0]) * d[1] - (points[:, 1] - a[1]) * d[0]) / norm


def summarize(fl: Flight, station_keep_s: float | None = None) -> dict:
    """The summary.json entry of one run (see module docstring). ``station_keep_s``: the station keeping the run
    asked for, which the ``station_keeping`` check requires (default the paper's 60 s, ``LIMITS``)."""
    n = len(fl.waypoints)
    start = fl.start_s if fl.start_s == fl.start_s else (float(fl.t[0]) if len(fl.t) else math.nan)
    reached = {seq: t for seq, t in fl.reached}
    order = [seq for seq, _ in fl.reached]
    p_start = _pos_at(fl, start) if len(fl.t) else np.zeros(3)
    wps = []
    for k in range(1, n + 1):
        wn, we, wd, rad, _hold = fl.waypoints[k - 1]
        radius = rad if rad > 0.0 else fl.default_radius_m()
        entry = {"seq": k, "time_s": None, "miss_distance_m": None, "depth_error_m": None, "radius_m": radius,
                 "overshoot_m": None, "depth_m": round(float(wd), 3)}
        if k in reached and len(fl.t):
            tr = reached[k]
            p = _pos_at(fl, tr)
            entry["time_s"] = round(tr - start, 3)
            entry["miss_distance_m"] = round(math.hypot(p[0] - wn, p[1] - we), 3)
            if fl.est_pos is not None:     # the autopilot decided on its own position: the estimate's distance
                i = min(int(np.searchsorted(fl.t, tr - 1e-9)), len(fl.t) - 1)
                q = fl.est_pos[i]
                entry["estimate_miss_distance_m"] = round(math.hypot(q[0] - wn, q[1] - we), 3)
            entry["depth_error_m"] = round(abs(p[2] - wd), 3)
            t_next = reached.get(k + 1, fl.end_s)
            window = (fl.t >= tr) & (fl.t <= t_next)
            if window.any():
                if k < n:      # the turn: distance from the line switch point -> next waypoint
                    nxt = np.array(fl.waypoints[k][:2])
                    entry["overshoot_m"] = round(float(_line_distance(fl.pos[window, :2], p[:2], nxt).max()), 3)
                else:          # the stop: beyond the last waypoint along the incoming leg
                    prev = np.array(fl.waypoints[k - 2][:2]) if k >= 2 else p_start[:2]
                    leg = np.array([wn, we]) - prev
                    norm = float(np.hypot(*leg))
                    if norm > 1e-9:
                        past = (fl.pos[window, :2] - np.array([wn, we])) @ (leg / norm)
                        entry["overshoot_m"] = round(max(0.0, float(past.max())), 3)
        wps.append(entry)
    last_t = reached.get(n) if n else None
    mission_time = round(last_t - start, 3) if last_t is not None else None
    sk = {"duration_s": None, "max_radius_m": None, "neighbourhood_m": None}
    if last_t is not None and len(fl.t):
        after = fl.t >= last_t
        wn, we = fl.waypoints[n - 1][:2]
        r = np.hypot(fl.pos[after, 0] - wn, fl.pos[after, 1] - we)
        sk["duration_s"] = round(float(fl.end_s - last_t), 3)
        sk["max_radius_m"] = round(float(r.max()), 3) if len(r) else None
        sk_r = fl.params.get("SK_RADIUS", 0.0)
        sk["neighbourhood_m"] = (sk_r if sk_r > 0 else wps[-1]["radius_m"]) + fl.params.get("SK_HYST", 1.0)
    end = fl.end_s
    in_run = (fl.thrust_t >= start) & (fl.thrust_t <= end) if len(fl.thrust_t) else np.zeros(0, bool)
    thr = fl.thrust_n[in_run] if in_run.any() else np.zeros((0, 4))
    pit = fl.pitch_deg[(fl.pitch_t >= start) & (fl.pitch_t <= end)] if len(fl.pitch_t) else np.zeros(0)
    loop = _loop(fl, start, end)
    turns = [w["overshoot_m"] for w in wps[:-1] if w["overshoot_m"] is not None]
    out = {
        "waypoints": wps,
        "mission_time_s": mission_time,
        "station_keeping": sk,
        "max_thrust_n": round(float(thr.max()), 3) if thr.size else None,
        "min_thrust_n": round(float(thr.min()), 3) if thr.size else None,
        "max_abs_pitch_deg": round(float(np.abs(pit).max()), 3) if pit.size else None,
        "loop": loop,
        "overshoot_m": round(float(np.mean(turns)), 3) if turns else None,
        "params": {k: fl.params[k] for k in ("CTL_TYPE", "ALLOC_BETA", "VEH_LENGTH", "WP_RADIUS", "WP_KU", "WP_KS",
                                             "SK_RADIUS", "SK_HYST") if k in fl.params},
    }
    if fl.est_pos is not None:
        out["navigation"] = _nav_error(fl, start, end)
    # only a run short of its last waypoint has one (for a completed run it would be the station keeping's length,
    # which depends on when the log stops)
    out["at_surface_end_s"] = _at_surface_end(fl, start, end) if last_t is None else None
    need = LIMITS["station_keeping_s"] if station_keep_s is None else float(station_keep_s)
    sk["required_s"] = need
    out["checks"] = _checks(out, order, n)
    return out


SURFACE_DEPTH_M = 0.5      # within this of the surface: surfaced (the vehicle floats at 0.27 m at rest)
SURFACED_S = 10.0          # a failed run that ends after this long at the surface, short of a deeper waypoint


def _at_surface_end(fl: Flight, start: float, end: float) -> float:
    """How long (s) the run ends with the vehicle within SURFACE_DEPTH_M of the surface without a break (0: it ends
    deeper)."""
    sel = (fl.t >= start - 1e-9) & (fl.t <= end + 1e-9) if len(fl.t) else np.zeros(0, bool)
    z, t = fl.pos[sel, 2], fl.t[sel]
    if not len(z) or z[-1] > SURFACE_DEPTH_M:
        return 0.0
    deep = np.nonzero(z > SURFACE_DEPTH_M)[0]
    since = float(t[deep[-1] + 1]) if len(deep) else float(t[0])
    return round(float(t[-1]) - since, 3)


def nav_error(fl: Flight) -> dict | None:
    """The ``navigation`` entry of a flight flown on the filter (None when the log holds no truth)."""
    if fl.est_pos is None:
        return None
    start = fl.start_s if fl.start_s == fl.start_s else (float(fl.t[0]) if len(fl.t) else math.nan)
    return _nav_error(fl, start, fl.end_s)


def _nav_error(fl: Flight, start: float, end: float) -> dict:
    """The estimate's error against the truth over the run: RMS and max, horizontal and depth, m."""
    sel = (fl.t >= start - 1e-9) & (fl.t <= end + 1e-9)
    d = fl.est_pos[sel] - fl.pos[sel]
    if not len(d):
        return {"judged_from": "truth (SIM_STATE)", "samples": 0}
    h = np.hypot(d[:, 0], d[:, 1])
    z = np.abs(d[:, 2])
    return {"judged_from": "truth (SIM_STATE)", "samples": int(len(d)),
            "horizontal_rms_m": round(float(np.sqrt(np.mean(h * h))), 3), "horizontal_max_m": round(float(h.max()), 3),
            "depth_rms_m": round(float(np.sqrt(np.mean(z * z))), 3), "depth_max_m": round(float(z.max()), 3)}


def _loop(fl: Flight, start: float, end: float) -> dict:
    """``loop``: the control rate and pace on the vehicle clock from the positions, the perf values as sent."""
    sel = (fl.t >= start - 1e-9) & (fl.t <= end + 1e-9) if len(fl.t) else np.zeros(0, bool)
    t, wall = fl.t[sel], fl.t_wall[sel]
    keep = np.concatenate(([True], np.diff(t) > 0)) if len(t) else sel[:0]     # one sample per stamp
    t, wall = t[keep], wall[keep]
    rate = factor = None
    if len(t) >= 3:
        dt = np.diff(t)
        med = float(np.median(dt))
        gap = dt > max(1.5 * med, med + 0.0015)        # beyond the 1 ms resolution of time_boot_ms: frames lost
        ticks = float(np.where(gap, np.rint(dt / med), 1.0).sum())
        rate = round(float(ticks / (t[-1] - t[0])), 2)
        w = float(wall[-1] - wall[0])
        if w > 0:
            factor = round(float((t[-1] - t[0]) / w), 2)
    loop = {"rate_hz": rate, "realtime_factor": factor}
    for key, names in LOOP_NAMES.items():
        stamped = next((fl.loop[nm] for nm in names if nm in fl.loop), None) or []
        # the values sent while the mission flew. The figure covers the last wall second, and before the
        # mission the lockstep loop idles and reports 0 Hz; at 100x real time a whole mission is 2-3 wall
        # seconds, so that stale 0 can fill most of its samples: a 0 sent while ticks flow is not a rate
        flown = [v for tv, v in stamped if start - 1e-9 <= tv <= end + 1e-9]
        vals = [v for v in flown if v > 0.0] if key == "ticks_per_wall_s" else flown
        vals = vals or flown or [v for _, v in stamped]
        if not vals:
            loop[key] = None
        elif key == "ticks_per_wall_s":
            loop[key] = round(float(np.median(vals)), 1)
        else:
            loop[key] = round(float(max(vals)), 2)
    return loop


def _checks(s: dict, order: list, n: int) -> dict:
    wps = s["waypoints"]
    sk = s["station_keeping"]
    return {
        "reached_in_order": n > 0 and order[:n] == list(range(1, n + 1)),
        "within_coa": all(w["miss_distance_m"] is not None
                          and w.get("estimate_miss_distance_m", w["miss_distance_m"]) <= w["radius_m"] + _TOL
                          for w in wps),
        "within_depth_tol": all(w["depth_error_m"] is not None and w["depth_error_m"] < LIMITS["depth_tol_m"]
                                for w in wps),
        "station_keeping": sk["duration_s"] is not None and sk["duration_s"] >= sk["required_s"] - 0.1
        and sk["max_radius_m"] <= sk["neighbourhood_m"] + _TOL,
        "thrust_limits": s["max_thrust_n"] is not None and s["max_thrust_n"] <= LIMITS["thrust_max_n"] + _TOL
        and s["min_thrust_n"] >= LIMITS["thrust_min_n"] - _TOL,
        "pitch_limit": s["max_abs_pitch_deg"] is not None and s["max_abs_pitch_deg"] <= LIMITS["pitch_max_deg"],
    }


def conclusions(runs: dict) -> dict:
    """The paper's two conclusions from the runs present (keys 'pid', 'lqr', 'pid_beta0', 'lqr_beta0')."""
    out = {}
    pid, lqr = runs.get("pid"), runs.get("lqr")
    if pid and lqr:
        tp, tl = pid.get("mission_time_s"), lqr.get("mission_time_s")
        out["pid_mission_time_s"], out["lqr_mission_time_s"] = tp, tl
        out["lqr_faster_than_pid"] = tp is not None and tl is not None and tl < tp
    for ctl in ("pid", "lqr"):
        base, zero = runs.get(ctl), runs.get(f"{ctl}_beta0")
        if base and zero:
            ob, oz = base.get("overshoot_m"), zero.get("overshoot_m")
            out[f"{ctl}_overshoot_m"], out[f"{ctl}_beta0_overshoot_m"] = ob, oz
            out[f"{ctl}_beta_reduces_overshoot"] = ob is not None and oz is not None and ob < oz
    return out


def track_errors(fl: Flight) -> dict:
    """Cross-track and depth errors over the mission's legs (see module docstring), m; None without samples."""
    n = len(fl.waypoints)
    start = fl.start_s if fl.start_s == fl.start_s else (float(fl.t[0]) if len(fl.t) else math.nan)
    out = {"cross_track_rms_m": None, "cross_track_max_m": None, "depth_rms_m": None, "depth_max_m": None}
    if not n or not len(fl.t):
        return out
    reached = dict(fl.reached)
    a = _pos_at(fl, start)
    t0 = start
    xt, dz = [], []
    for k in range(1, n + 1):
        b = np.array(fl.waypoints[k - 1][:3], float)
        t1 = reached.get(k, fl.end_s)
        sel = (fl.t >= t0 - 1e-9) & (fl.t <= t1 + 1e-9)
        if sel.any():
            pts = fl.pos[sel]
            d = b[:2] - a[:2]
            norm2 = float(d @ d)
            s = np.clip(((pts[:, :2] - a[:2]) @ d) / norm2, 0.0, 1.0) if norm2 > 1e-12 else np.zeros(len(pts))
            foot = a[:2] + s[:, None] * d
            xt.append(np.hypot(*(pts[:, :2] - foot).T))
            dz.append(np.abs(pts[:, 2] - (a[2] + s * (b[2] - a[2]))))
        if k not in reached:
            break
        a, t0 = b, reached[k]
    if xt:
        e, z = np.concatenate(xt), np.concatenate(dz)
        out = {"cross_track_rms_m": round(float(np.sqrt(np.mean(e * e))), 3),
               "cross_track_max_m": round(float(e.max()), 3),
               "depth_rms_m": round(float(np.sqrt(np.mean(z * z))), 3), "depth_max_m": round(float(z.max()), 3)}
    return out


def verdict(s: dict, ended: str | None = None) -> tuple[bool, str]:
    """Success and a one-line reason for a run's ``summarize`` result: every check true (waypoints in order, within
    the circle of acceptance and depth tolerance, station keeping held, thrust and pitch limits). ``ended`` is how
    the flight stopped when it was not completed ("timeout", "non-finite state", ...): it is the reason then."""
    failed = [name for name, ok in s["checks"].items() if not ok]
    if ended and ended != "complete":
        if ended == "timeout":
            wps = s["waypoints"]
            got = sum(1 for w in wps if w["time_s"] is not None)
            if (got < len(wps) and (s.get("at_surface_end_s") or 0.0) >= SURFACED_S
                    and wps[got].get("depth_m", 0.0) > SURFACE_DEPTH_M + 0.5):
                return False, (f"surfaced: waypoint {got + 1}/{len(wps)} not reached, the last "
                               f"{s['at_surface_end_s']:.0f} s at the surface")
            return False, (f"timeout: waypoint {got + 1}/{len(wps)} not reached"
                           if got < len(wps) else "timeout during station keeping")
        return False, ended
    if failed:
        return False, ", ".join(failed)
    return True, "ok"
