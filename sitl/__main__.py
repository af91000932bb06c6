"""``python -m sitl`` / ``auv-sitl``: the double-hull AUV plant served over MAVLink HIL.

- parses the options (a bad one: one line naming it, exit code 2, no traceback)
- loads the vehicle file, sets the current and the initial state, opens the link
- runs the lockstep (default) or real-time server until SIGINT/SIGTERM or ``--max-time``
- prints a one-line summary on exit: sim time, steps, retries, bad input per category

Options and protocol: ``docs/sitl.md`` ("HIL link").
"""
from __future__ import annotations

import argparse
import gc
import math
import os
import signal
import sys

import sitl  # noqa: F401  (MAVLink 2, common dialect)

from auv_common.cli import Parser, add_version, parse

__all__ = ["main", "build_parser", "initial_state"]


def _floats(text: str, n: int, name: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"{name} {text!r}: expected {n} comma-separated numbers")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} {text!r}: not a number") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{name} {text!r}: values must be finite")
    return values


def _finite(name: str, lo: float = -math.inf, lo_open: bool = False):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r}: not a number") from None
        if not math.isfinite(v) or v < lo or (lo_open and v == lo):
            bound = f"> {lo:g}" if lo_open else f">= {lo:g}"
            raise argparse.ArgumentTypeError(f"{name} {text!r}: must be a finite number {bound}"
                                             if lo > -math.inf else f"{name} {text!r}: must be finite")
        return v
    return parse


def _int_in(name: str, lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r}: not an integer") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} {v}: must be in {lo}..{hi}")
        return v
    return parse


def build_parser() -> argparse.ArgumentParser:
    from sitl.hil import DEFAULT_LISTEN, SYSTEM_ID, COMPONENT_ID
    p = Parser(prog="auv-sitl", description="Double-hull AUV plant (6-DOF, RK4) served over MAVLink "
                       "HIL: ODOMETRY out, HIL_ACTUATOR_CONTROLS in; lockstep by default.")
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="URL",
                   help=f"pymavlink connection string: udpin:HOST:PORT, udpout:HOST:PORT or /dev/TTY[,BAUD] "
                        f"(default {DEFAULT_LISTEN})")
    p.add_argument("--vehicle", metavar="FILE", help="vehicle file (TOML); default: the packaged double hull")
    p.add_argument("--rate", type=_finite("--rate", 0.0, True), default=50.0, metavar="HZ",
                   help="control rate: one ODOMETRY/HIL_ACTUATOR_CONTROLS exchange per period (default 50)")
    p.add_argument("--substeps", type=_int_in("--substeps", 1, 100000), default=0, metavar="N",
                   help="RK4 steps per control period (default: the fewest giving <= 5 ms; at most 10 ms)")
    p.add_argument("--speedup", type=_finite("--speedup", 0.0), default=None, metavar="X",
                   help="lockstep pace cap: 0 = as fast as the autopilot answers (default), 1 = real time")
    p.add_argument("--realtime", action="store_true",
                   help="integrate against the wall clock and apply the latest command (no lockstep)")
    p.add_argument("--retry-ms", type=_finite("--retry-ms", 0.0, True), default=20.0, metavar="MS",
                   help="lockstep: re-send the state after this long without its reply (default 20)")
    p.add_argument("--cmd-timeout-ms", type=_finite("--cmd-timeout-ms", 0.0, True), default=500.0,
                   metavar="MS", help="real time: zero thrust once the latest command is older (default 500)")
    p.add_argument("--max-time", type=_finite("--max-time", 0.0, True), default=math.inf, metavar="S",
                   help="stop after S simulated seconds")
    p.add_argument("--current", type=lambda t: _floats(t, 3, "--current"), default=None, metavar="N,E,D",
                   help="constant ocean current, m/s, NED (default none)")
    p.add_argument("--x0", type=lambda t: _floats(t, 12, "--x0"), default=None,
                   metavar="u,v,w,p,q,r,x,y,z,phi,theta,psi",
                   help="full initial state, SI units (m, m/s, rad, rad/s); excludes --north/--east/--depth/"
                        "--heading-deg")
    p.add_argument("--north", type=_finite("--north"), default=None, metavar="M", help="initial north, m")
    p.add_argument("--east", type=_finite("--east"), default=None, metavar="M", help="initial east, m")
    p.add_argument("--depth", type=_finite("--depth"), default=None, metavar="M",
                   help="initial depth, m, positive down (default 0: at the surface)")
    p.add_argument("--heading-deg", type=_finite("--heading-deg"), default=None, metavar="DEG",
                   help="initial heading, degrees from north toward east (default 0)")
    p.add_argument("--sysid", type=_int_in("--sysid", 1, 255), default=SYSTEM_ID,
                   help=f"MAVLink system id (default {SYSTEM_ID})")
    p.add_argument("--compid", type=_int_in("--compid", 1, 255), default=COMPONENT_ID,
                   help=f"MAVLink component id (default {COMPONENT_ID}, MAV_COMP_ID_PERIPHERAL)")
    p.add_argument("--cpu", type=_int_in("--cpu", 0, 4095), default=None, metavar="N",
                   help="pin the process to CPU N (skipped if not permitted)")
    p.add_argument("--check", action="store_true",
                   help="check the command line and the vehicle file, then exit: 0, or 2 with the one-line error; "
                        "nothing is opened or written")
    p.add_argument("--log-states", metavar="FILE",
                   help="write every control step's state as binary records (int64 t_us, 12 float64)")
    p.add_argument("--sensors", metavar="PRESET|FILE", default=None,
                   help="simulate the sensors too: HIL_SENSOR, HIL_GPS, VISION_SPEED_ESTIMATE beside ODOMETRY; a "
                        "preset (ideal, typical, poor) or a sensor file (TOML, docs/navigation.md); default: none")
    p.add_argument("--seed", type=_int_in("--seed", 0, 2**63 - 1), default=None, metavar="N",
                   help="seed of the sensor errors (with --sensors; default 0)")
    p.add_argument("--sensor", action="append", default=[], metavar="NAME=VALUE",
                   help="replace one figure of the sensor file by name, e.g. imu.gyro_noise=1e-4 (with --sensors; "
                        "repeatable)")
    p.add_argument("--quiet", action="store_true", help="no 'waiting for ...' lines on stderr")
    add_version(p)
    return p


def initial_state(args, auv=None) -> list[float] | None:
    """The 12-state initial vector from ``--x0`` or ``--north/--east/--depth/--heading-deg`` (None: at rest).

    The pose options start from the vehicle's floating rest state there (``auv.rest_state``), so only
    ``--depth`` moves it off its surface equilibrium.
    """
    pose = (args.north, args.east, args.depth, args.heading_deg)
    if args.x0 is not None:
        if any(v is not None for v in pose):
            raise ValueError("--x0 cannot be combined with --north/--east/--depth/--heading-deg")
        return list(args.x0)
    if all(v is None for v in pose):
        return None
    psi = math.radians(args.heading_deg or 0.0)
    psi = math.atan2(math.sin(psi), math.cos(psi))       # wrapped to [-pi, pi]
    if auv is not None and hasattr(auv, "rest_state"):
        x0 = [float(v) for v in auv.rest_state(args.north or 0.0, args.east or 0.0, psi)]
    else:
        x0 = [0.0] * 12
    x0[6] = args.north or 0.0
    x0[7] = args.east or 0.0
    x0[11] = psi
    if args.depth is not None:
        x0[8] = args.depth
    return x0


def _fail(message: str, code: int = 2) -> int:
    print(f"sitl: error: {message}", file=sys.stderr, flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    args = parse(build_parser(), argv, name="sitl")

    from sitl.hil import HilConfig, HilServer, LinkError, open_link, physics_substeps
    if args.realtime and args.speedup is not None:
        return _fail("--speedup applies to lockstep only; --realtime runs at the wall clock")
    try:
        physics_substeps(args.rate, args.substeps)
        initial_state(args)                        # option conflicts, before anything is loaded
    except ValueError as e:
        return _fail(str(e))

    from sitl.vehicle import VehicleFileError, load_vehicle
    try:
        auv = load_vehicle(args.vehicle)
    except VehicleFileError as e:
        return _fail(str(e))
    except OSError as e:
        return _fail(f"--vehicle {args.vehicle}: {e.strerror or e}")
    if args.current is not None:
        auv.current_ned = tuple(args.current)
    x0 = initial_state(args, auv)
    suite = None
    if args.seed is not None and args.sensors is None:
        return _fail("--seed applies with --sensors only")
    if args.sensor and args.sensors is None:
        return _fail("--sensor applies with --sensors only")
    if args.sensors is not None:
        from sitl.sensors import SensorFileError, SensorSuite, load as load_sensors, with_figures
        figures = {}
        for item in args.sensor:
            name, sep, value = item.partition("=")
            try:
                if not sep:
                    raise ValueError
                figures[name.strip()] = float(value)
            except ValueError:
                return _fail(f"--sensor {item!r}: expected NAME=VALUE with a number, e.g. imu.gyro_noise=1e-4")
        try:
            spec = with_figures(load_sensors(args.sensors), figures)
        except SensorFileError as e:
            return _fail(str(e))
        period_us, substeps, _dt = physics_substeps(args.rate, args.substeps)
        phys_hz = 1e6 * substeps / period_us
        if spec.get("imu", "rate_hz") > phys_hz + 1e-9:
            return _fail(f"--sensors {args.sensors}: IMU rate {spec.get('imu', 'rate_hz'):g} Hz exceeds the "
                         f"physics rate {phys_hz:g} Hz (raise --substeps)")
        suite = SensorSuite(spec, auv, seed=args.seed or 0, sysid=args.sysid, compid=args.compid)
    if args.check:
        return 0

    if args.log_states:
        try:
            open(args.log_states, "wb").close()
        except OSError as e:
            return _fail(f"--log-states {args.log_states}: {e.strerror or e}")
    try:
        link = open_link(args.listen)
    except LinkError as e:
        return _fail(str(e))

    if args.cpu is not None:
        try:
            os.sched_setaffinity(0, {args.cpu})
        except (OSError, AttributeError, ValueError):
            pass                                   # not permitted or no such CPU: run unpinned

    cfg = HilConfig(rate_hz=args.rate, substeps=args.substeps, speedup=args.speedup or 0.0,
                    realtime=args.realtime, retry_s=args.retry_ms / 1e3, cmd_timeout_s=args.cmd_timeout_ms / 1e3,
                    max_time_s=args.max_time, sysid=args.sysid, compid=args.compid, log_states=args.log_states,
                    quiet=args.quiet)
    server = HilServer(auv, link, cfg, x0=x0, sensors=suite)

    def on_signal(signum, _frame):
        server.stop(f"stopped by {signal.Signals(signum).name}")
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    mode = "real time" if cfg.realtime else (
        "lockstep, as fast as the autopilot answers" if cfg.speedup == 0.0 else f"lockstep, speedup {cfg.speedup:g}")
    print(f"sitl: {mode}, {cfg.rate_hz:g} Hz control, {server.substeps} x {server.dt_s * 1e3:g} ms RK4, "
          f"listening on {args.listen}" + (f", sensors {args.sensors} seed {args.seed or 0}" if suite else ""),
          flush=True)
    gc.collect()
    gc.freeze()                                    # the exchange loop allocates nothing: keep the heap still
    code = 0
    try:
        server.run()
    except RuntimeError as e:
        print(f"sitl: error: {e}", file=sys.stderr, flush=True)
        code = 1
    finally:
        link.close()
    print(server.summary(), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
