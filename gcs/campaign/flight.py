"""One flight in one process: the autopilot core and the plant closed in a loop, without sockets.

The same objects the two processes run, in the same order, with the same numbers the HIL link carries:

- the autopilot: ``AutopilotCore`` built as ``firmware_py/runtime/main.py`` builds it (packaged gains, the default
  parameter table with the process and link parameters declared, ``--param`` values, ``LOOP_RATE``, ``CTL_TYPE``),
  the mission decoded by the autopilot's own ``MissionStore`` from the MISSION_ITEM_INT fields the ground station
  sends (``gcs.client.to_wire``: integer lat/lon, float32 z and params), armed and in AUTO before the first state;
  vehicle time from the firmware's ``LockstepClock``;
- the plant: ``sitl`` ``DoubleHullAuv`` integrated by ``Rk4`` with the HIL server's control period and sub-steps
  (``physics_substeps``), the thrust held over the period, optional perturbations (``sitl.perturb``) applied
  where the HIL server applies them;
- each tick k: the plant offers state(t_k) (ODOMETRY: the pose quaternion of ``sitl.hil.odometry_quaternion``,
  every field rounded to float32, read into ``core.state`` by the firmware's ``write_state``) -> one core step
  with the clock's dt -> the command (zero unless armed and no fault) rounded to float32 (HIL_ACTUATOR_CONTROLS)
  -> ``command_to_thrust`` -> the plant integrates to t_k+1.
- with sensors (``FlightSetup.sensors``, a ``sitl.sensors.SensorSpec``, and ``sensor_seed``): the plant's
  ``SensorSuite`` samples after every sub-step as the HIL server's does, and before state(t_k) the frames due by
  t_k (HIL_SENSOR, VISION_SPEED_ESTIMATE, HIL_GPS: the same bytes the lockstep datagram carries ahead of its
  ODOMETRY) go through the autopilot's ``Framer`` and ``nav.messages.dispatch`` to its ``Navigator``. With
  NAV_SOURCE 1 the ODOMETRY is the truth kept aside (``nav.truth``) and the core flies on the estimate
  (``Navigator.write_state``; no thrust until the filter is aligned), and the navigation-loss failsafe
  (``firmware_py.nav.failsafe``) is decided every tick (the process decides it at PLANT_CHECK_HZ of wall time).
  The flight is then judged from the truth, and ``Flight.est_pos`` holds the estimate (``gcs.summary``'s
  ``navigation`` error). The sensors' GPS origin is the flight's home.

``fly(setup)`` returns a ``FlightResult``: the plant's state at every tick (the records ``auv-sitl --log-states``
writes), and a ``gcs.summary.Flight`` built from what the autopilot saw, which ``gcs.summary.summarize`` judges
exactly as it judges a tlog. The flight ends like ``gcs.run.fly_mission`` ends one: the last waypoint accepted
by the autopilot and ``station_keep_s`` of station keeping after it, or the time-out (``default_timeout_s``),
or a non-finite plant state; or after ``max_time_s`` of simulation when that is given (a fixed-length flight).
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, field

import numpy as np

import gcs  # noqa: F401  (MAVLINK20 before pymavlink)
from firmware_py.flight.core import AutopilotCore, Waypoint
from firmware_py.runtime.clock import LockstepClock
from firmware_py.config.gains import load_gains
from firmware_py.hal.sim import write_state
from firmware_py.link.gcs import declare_link_params
from firmware_py.nav.failsafe import NavLossFailsafe
from firmware_py.nav.messages import dispatch as nav_dispatch
from firmware_py.nav.navigator import Navigator, declare_nav_params
from firmware_py.flight.topics import Health
from auv_common.mavframe import Framer
from firmware_py.mission.store import MissionStore
from firmware_py.flight.modes import Mode
from firmware_py.config.params import build_default_table
from firmware_py.config.process_params import declare_process_params
from gcs.client import to_wire
from gcs.missions.model import Home, Mission
from gcs.run import default_timeout_s
from gcs.summary import Flight
from sitl.hil import odometry_quaternion, physics_substeps
from sitl.integrate import Rk4
from sitl.vehicle import DoubleHullAuv, load_vehicle

__all__ = ["FlightSetup", "FlightResult", "fly", "build_core", "mission_waypoints", "SUMMARY_PARAMS"]

_ODO = struct.Struct("<13f")       # ODOMETRY's float32 fields: x y z, q[4], vx vy vz, rollspeed pitchspeed yawspeed
_CMD = struct.Struct("<4f")        # HIL_ACTUATOR_CONTROLS controls[0..3]
_F32 = struct.Struct("<f")
SUMMARY_PARAMS = ("CTL_TYPE", "ALLOC_BETA", "VEH_LENGTH", "WP_RADIUS", "WP_DEPTH_TOL", "WP_KU", "WP_KS",
                  "SK_RADIUS", "SK_HYST")   # the parameters auv-sim reads into its tlog (gcs.sim.PARAMS_TO_LOG)


class _Seq:
    """The sequence counter the sensor frames take (``SensorSuite.pending``'s ``mav``)."""
    seq = 0


def _f32(v: float) -> float:
    return _F32.unpack(_F32.pack(v))[0]


@dataclass
class FlightSetup:
    """What one in-process flight flies (every field has a nominal default)."""
    mission: Mission
    home: Home | None = None             # None: the mission's home, else auv-sim's default
    controller: str = "pid"
    params: dict = field(default_factory=dict)      # autopilot parameters, e.g. {"ALLOC_BETA": 0.0}
    vehicle: DoubleHullAuv | None = None            # None: the packaged vehicle file
    x0: object = None                    # 12 initial states; None: at rest at the surface at home, heading north
    perturb: object = None               # sitl.perturb.PlantPerturbation or None
    rate_hz: float = 50.0
    substeps: int = 0
    station_keep_s: float = 60.0
    timeout_s: float | None = None       # vehicle s from the start; None: gcs.run.default_timeout_s
    max_time_s: float | None = None      # fly exactly this long (ignores completion and time-out)
    local: bool = False                  # send the waypoints in MAV_FRAME_LOCAL_NED (auv-sim --local)
    wall_limit_s: float = math.inf       # give up (end "hang") after this much wall time
    label: str = "inprocess"
    sensors: object = None               # sitl.sensors.SensorSpec: the plant's sensors and the navigator (NAV_SOURCE)
    sensor_seed: int = 0                 # the SensorSuite's seed (auv-sitl --seed)


@dataclass
class FlightResult:
    t_us: np.ndarray            # (K+1,) int64: t_0 .. t_K
    states: np.ndarray          # (K+1, 12) float64: the plant's state at each t_k (sitl --log-states)
    flight: Flight              # what the autopilot saw, for gcs.summary
    end: str                    # "complete", "timeout", "max_time", "non-finite state"
    ticks: int
    wall_s: float
    saturated_ticks: int        # ticks at which any mode saturated (AllocatorStatus)
    thrust_integral_ns: float   # integral over the run of the sum of |delivered thrust|, N s
    waypoints: list             # the autopilot's waypoints (north, east, depth, radius, hold)
    params: dict                # the autopilot parameter values of SUMMARY_PARAMS
    max_abs_roll_deg: float     # largest |roll| the autopilot saw (the truth's on the filter)
    nav_failsafe: int = 0       # times the navigation-loss failsafe triggered (0 without sensors)

    @property
    def realtime_factor(self) -> float:
        return (self.t_us[-1] - self.t_us[0]) * 1e-6 / self.wall_s if self.wall_s > 0 else math.inf


def build_core(controller: str = "pid", params: dict | None = None, rate_hz: float = 50.0):
    """The autopilot core and its parameter table, as ``auv-firmware --controller C --param N=V --rate R``."""
    gains = load_gains(None)
    table = build_default_table(gains)
    declare_process_params(table)
    declare_link_params(table)
    declare_nav_params(table)
    for name, v in (params or {}).items():
        table.set(name, float(v))
    table.set("LOOP_RATE", float(rate_hz))
    if controller not in ("pid", "lqr"):
        raise ValueError(f"controller {controller!r}: expected pid or lqr")
    table.set("CTL_TYPE", 0.0 if controller == "pid" else 1.0)
    return AutopilotCore(table, gains), table


def mission_waypoints(mission: Mission, home: Home, local: bool = False) -> list[Waypoint]:
    """The waypoints the autopilot holds after ``gcs.run.fly_mission`` uploaded ``mission`` about ``home``: the
    MISSION_ITEM_INT fields of ``to_wire`` (float32 where the message is float32) decoded by ``MissionStore``."""
    wire = mission if local else mission.to_global(home)
    if local and not mission.is_local:
        wire = mission.to_local(home)
    store = MissionStore(home.lat_deg, home.lon_deg)
    out = []
    for seq, item in enumerate(wire.items, start=1):
        f = to_wire(item)
        it = store.decode(seq, f["frame"], f["command"], (_f32(f["param1"]), _f32(f["param2"]),
                          _f32(f["param3"]), _f32(f["param4"])), f["x"], f["y"], _f32(f["z"]), is_int=True)
        out.append(Waypoint(x=it.north_m, y=it.east_m, z=it.depth_m, radius_m=it.radius_m, hold_s=it.hold_s))
    return out


def fly(setup: FlightSetup) -> FlightResult:
    """Fly ``setup`` in this process (see the module docstring)."""
    home = setup.home or setup.mission.home or Home(38.40, -9.30, 0.0)
    core, table = build_core(setup.controller, setup.params, setup.rate_hz)
    wps = mission_waypoints(setup.mission, home, setup.local)
    auv = setup.vehicle if setup.vehicle is not None else load_vehicle(None)
    period_us, substeps, dt_s = physics_substeps(setup.rate_hz, setup.substeps)
    sim = Rk4(auv, dt_s=dt_s, x0=None if setup.x0 is None else np.asarray(setup.x0, dtype=float))
    perturb = setup.perturb
    nav = suite = None
    if setup.sensors is not None:          # the plant's sensors and the autopilot's navigator (sitl.hil, runtime.main)
        from sitl.sensors import SensorSuite, with_figures
        sens = with_figures(setup.sensors, {"gps.origin_lat_deg": home.lat_deg, "gps.origin_lon_deg": home.lon_deg})
        suite = SensorSuite(sens, auv, seed=int(setup.sensor_seed))
        nav = Navigator(table, home.lat_deg, home.lon_deg)
        suite.sample(0, sim.x, sim.thrust_n)

    # the ground station's order before the plant's first state: mission, arm, AUTO (fly_mission / lockstep tests)
    core.set_mission(wps)
    core.arm(True)
    if not core.set_mode(Mode.AUTO):
        raise ValueError("the mission has no waypoint")
    clock = LockstepClock(nominal_dt_s=1.0 / table.get("LOOP_RATE"))

    points = [(w.x, w.y, w.z) for w in wps]
    if setup.max_time_s is not None:
        end_k = int(round(setup.max_time_s * 1e6 / period_us))
        timeout_k = end_k
    else:
        timeout_s = setup.timeout_s if setup.timeout_s is not None else default_timeout_s(points, setup.station_keep_s)
        end_k = -1
        timeout_k = int(math.floor(timeout_s * 1e6 / period_us)) + 1     # fly_mission: now - start > timeout
    cap = timeout_k + 2
    t_us = np.zeros(cap, dtype=np.int64)
    states = np.zeros((cap, 12))
    seen = np.zeros((cap, 9))      # x y z theta (as the autopilot saw them), autopilot thrust 0..3 (N), phi
    on_filter = nav is not None and nav.source != 0
    truth = np.zeros((cap, 5)) if on_filter else None     # x y z theta phi of the ODOMETRY (the truth)
    if nav is not None:
        framer = Framer()
        seq = _Seq()
        sub_us = [round((i + 1) * period_us / substeps) for i in range(substeps)]
        nav_fs = NavLossFailsafe(nav, core, Health())
    states[0] = sim.x
    n_wp = len(wps)
    reached: list = []
    n_reached = core.reached_count
    complete_k = -1
    sk_ticks = int(round(setup.station_keep_s * 1e6 / period_us))
    state = core.state
    out = core.out
    status = core.status
    thrust = np.zeros(4)
    cmd = np.zeros(4)
    x = sim.x
    step = sim.step
    c2t = auv.command_to_thrust
    odo_pack, odo_unpack = _ODO.pack_into, _ODO.unpack_from
    cmd_pack, cmd_unpack = _CMD.pack_into, _CMD.unpack_from
    buf = bytearray(_ODO.size)
    cbuf = bytearray(_CMD.size)
    period_s = period_us * 1e-6
    sat_ticks = 0
    impulse = 0.0
    end = "timeout"
    start_k = 0 if not on_filter else -1
    k = 0
    wall_limit = setup.wall_limit_s
    wall0 = time.perf_counter()
    while True:
        tk = k * period_us
        t_us[k] = tk
        # --- the plant offers state(t_k): ODOMETRY, float32 on the wire
        qw, qx, qy, qz = odometry_quaternion(x.item(9), x.item(10), x.item(11))
        try:
            odo_pack(buf, 0, x.item(6), x.item(7), x.item(8), qw, qx, qy, qz,
                     x.item(0), x.item(1), x.item(2), x.item(3), x.item(4), x.item(5))
        except (OverflowError, struct.error):
            end = "non-finite state"
            break
        if nav is not None:               # the lockstep datagram: the sensor frames due by t_k, then ODOMETRY(t_k)
            suite.pending(tk, seq, framer.feed)
            while True:
                msg_id = framer.next()
                if msg_id < 0:
                    break
                nav_dispatch(msg_id, framer.payload, nav)
        (px, py, pz, qw, qx, qy, qz, u, v, w, p, q, r) = odo_unpack(buf, 0)
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if not math.isfinite(px + py + pz + qw + qx + qy + qz + u + v + w + p + q + r) or n2 < 0.25:
            end = "non-finite state"     # the autopilot would drop it and the lockstep would stall
            break
        # --- the autopilot: SimLink._on_odometry, then the control task (core.step, send_actuators)
        clock.observe(tk)
        if on_filter:                     # runtime.main._control: the estimate, the truth aside
            tr = nav.truth
            write_state(tr, tk, px, py, pz, qw, qx, qy, qz, u, v, w, p, q, r, n2)
            nav.write_state(state, tk)
            trow = truth[k]
            trow[0] = tr.x
            trow[1] = tr.y
            trow[2] = tr.z
            trow[3] = tr.theta
            trow[4] = tr.phi
        else:
            write_state(state, tk, px, py, pz, qw, qx, qy, qz, u, v, w, p, q, r, n2)
        core.step(clock.dt_s)
        if on_filter:
            nav_fs.update()
            if start_k < 0 and state.valid:
                start_k = k               # aligned: the mission starts (auv-sim arms once the filter is aligned)
        row = seen[k]
        row[0] = state.x
        row[1] = state.y
        row[2] = state.z
        row[3] = state.theta
        tn = out.thrust_n
        row[4] = tn.item(0)
        row[5] = tn.item(1)
        row[6] = tn.item(2)
        row[7] = tn.item(3)
        row[8] = state.phi
        if (status.sat_pos_1 or status.sat_neg_1 or status.sat_pos_3 or status.sat_neg_3 or status.sat_pos_5
                or status.sat_neg_5 or status.sat_pos_6 or status.sat_neg_6):
            sat_ticks += 1
        if core.reached_count != n_reached:
            n_reached = core.reached_count
            wp = core.last_reached_seq + 1
            reached.append((wp, tk * 1e-6))
            if wp == n_wp and complete_k < 0:
                complete_k = k
        if core.armed and not core.fault:
            c = out.command
            cmd_pack(cbuf, 0, c.item(0), c.item(1), c.item(2), c.item(3))
        else:
            cmd_pack(cbuf, 0, 0.0, 0.0, 0.0, 0.0)
        # --- the end of the flight is decided on the state just judged (fly_mission's order)
        if end_k >= 0:
            if k >= end_k:
                end = "max_time"
                break
        elif complete_k >= 0 and k - complete_k >= sk_ticks:
            end = "complete"
            break
        elif k >= timeout_k:
            end = "timeout"
            break
        # --- the plant: HIL_ACTUATOR_CONTROLS (float32) -> thrust, held over the period
        c0, c1, c2, c3 = cmd_unpack(cbuf, 0)
        cmd[0] = c0
        cmd[1] = c1
        cmd[2] = c2
        cmd[3] = c3
        if core.armed:
            c2t(cmd, thrust)
        else:
            thrust.fill(0.0)
        if perturb is not None:
            perturb.apply(tk * 1e-6, period_s, auv, thrust)
        impulse += (abs(thrust.item(0)) + abs(thrust.item(1)) + abs(thrust.item(2)) + abs(thrust.item(3))) * period_s
        if suite is None:
            i = substeps
            while i:
                step(thrust)
                i -= 1
        else:                             # sitl.hil: a sample after every physics step
            for dt_us in sub_us:
                step(thrust)
                suite.sample(tk + dt_us, x, sim.thrust_n)
        k += 1
        states[k] = x
        if not k & 1023 and time.perf_counter() - wall0 > wall_limit:
            end = "hang: wall-time limit"
            t_us[k] = k * period_us
            break
    wall = time.perf_counter() - wall0
    n = k + 1 if end in ("complete", "timeout", "max_time") else k     # ticks the autopilot judged
    t_s = t_us[:n] * 1e-6
    params = {name: table.get(name) for name in SUMMARY_PARAMS}
    fl = Flight(path=setup.label, vehicle_sysid=1)
    fl.t = t_s
    fl.t_wall = np.full(n, math.nan)
    if on_filter:                         # judged from the truth; the estimate beside it (auv-sim --nav ekf)
        fl.pos = truth[:n, :3].copy()
        fl.est_pos = seen[:n, :3].copy()
        pitch, roll = truth[:n, 3], truth[:n, 4]
    else:
        fl.pos = seen[:n, :3].copy()
        pitch, roll = seen[:n, 3], seen[:n, 8]
    fl.pitch_t = t_s
    fl.pitch_deg = np.degrees(pitch)
    fl.thrust_t = t_s
    fl.thrust_n = seen[:n, 4:8].copy()
    fl.home = (home.lat_deg, home.lon_deg, home.alt_m)
    fl.waypoints = [(w.x, w.y, w.z, w.radius_m, w.hold_s) for w in wps]
    fl.start_s = start_k * period_us * 1e-6 if start_k >= 0 else 0.0
    fl.reached = reached
    fl.params = dict(params)
    fl.end_s = float(t_s[-1]) if n else 0.0
    return FlightResult(t_us=t_us[:k + 1].copy(), states=states[:k + 1].copy(), flight=fl, end=end, ticks=n,
                        wall_s=wall, saturated_ticks=sat_ticks, thrust_integral_ns=impulse,
                        waypoints=fl.waypoints, params=params,
                        max_abs_roll_deg=float(np.degrees(np.abs(roll).max())) if n else math.nan,
                        nav_failsafe=nav_fs.triggered if on_filter else 0)
