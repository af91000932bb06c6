"""``auv-sim``: plant + autopilot as child processes, and the mission flown through the ground station.

Like ArduPilot's ``sim_vehicle.py``: for each run it starts ``python -m sitl`` (the plant, lockstep HIL server)
and ``python -m firmware_py`` (the autopilot) on free UDP ports, waits for the vehicle's heartbeat, then flies
the mission over MAVLink with ``gcs.run.fly_mission`` while recording ``flight-<run>.tlog``. Afterwards:
``summary.json`` (judged from the logs, ``gcs.summary``), ``fig7.png`` (``gcs.plot``) and a table on the terminal.

- Runs: ``pid`` and ``lqr`` (``--controller``), each in fresh processes; with the beta comparison (default on)
  also ``pid_beta0`` / ``lqr_beta0`` with ``ALLOC_BETA=0`` (eq. 27 switched off).
- ``--no-mission``: bring the vehicle up for QGroundControl, MAVProxy or MAVSDK, and wait for Ctrl-C: its
  ground-station links are UDP 14550 (the vehicle sends there, ``--gcs-port``) and a TCP server on 5760
  (``--tcp-port``), as ``sim_vehicle.py`` gives, and each ``--out URL`` is one more link (routed to the others).
- Children are stopped by PID on completion, failure, Ctrl-C and SIGTERM (SIGINT first so the autopilot
  zeroes its thrusters and prints its timing table, then SIGTERM, then SIGKILL); each child also gets
  PR_SET_PDEATHSIG so it ends if this process is killed outright. A child that dies is reported with its
  last output lines. Initial state: at rest at the surface at home (the origin of local NED), heading north.
"""
from __future__ import annotations

import argparse
import ctypes
import datetime as _dt
import json
import math
import re
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import gcs  # noqa: F401
from auv_common.child import ChildProcess
from auv_common.cpu import allowed_cpus, idlest_cpu
from auv_common.cli import Parser, Terminated, UsageError, add_version, non_negative, on_term
from gcs.client import LinkError, VehicleClient
from gcs.missions import Home, MissionFileError, load_mission, table1_path
from gcs.run import Progress, fly_mission
from gcs.tlog import Recorder

__all__ = ["main", "Child", "Launcher", "DEFAULT_HOME", "build_parser", "vehicle_args"]

PROG = "auv-sim"
DEFAULT_HOME = Home(38.40, -9.30, 0.0)    # off Cascais, Portugal: open water, documented in docs/simulation.md
LINK_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
PARAMS_TO_LOG = ("CTL_TYPE", "ALLOC_BETA", "VEH_LENGTH", "WP_RADIUS", "WP_DEPTH_TOL", "WP_KU", "WP_KS",
                 "SK_RADIUS", "SK_HYST")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pdeathsig():
    """In the child, before exec: get SIGTERM when the launcher dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)
    except OSError:
        pass


class Child(ChildProcess):
    """One child process of the launcher; output goes to a log file, of which ``tail()`` gives the last lines."""

    def __init__(self, name: str, args: list[str], log_path: Path):
        self.name = name
        super().__init__(args, log_path, stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig)

    def stop(self, timeout_s: float = 5.0) -> int:
        return super().stop(signal.SIGINT, timeout_s, grace_s=2.0)


class Launcher:
    """The children of one run, stopped in reverse order of start (autopilot first, then plant)."""

    def __init__(self):
        self.children: list[Child] = []
        self.expect_exit = False
        self.reported: set[int] = set()

    def start(self, name: str, args: list[str], log_path: Path) -> Child:
        c = Child(name, args, log_path)
        self.children.append(c)
        return c

    def check(self) -> str | None:
        """A one-line reason if a child has died, with its last output lines printed to stderr."""
        for c in self.children:
            rc = c.poll()
            if rc is not None and not self.expect_exit:
                tail = c.tail()
                if c.pid not in self.reported:      # the output once; the reason on every call
                    self.reported.add(c.pid)
                    print(f"{PROG}: {c.name} (pid {c.pid}) exited with code {rc}; last output:", file=sys.stderr)
                    for ln in tail:
                        print(f"  {c.name}| {ln}", file=sys.stderr)
                return f"{c.name} exited with code {rc}" + (f": {tail[-1].strip()}" if tail else "")
        return None

    def stop_all(self) -> None:
        self.expect_exit = True
        for c in reversed(self.children):
            c.stop()
        self.children.clear()


@dataclass
class RunSpec:
    name: str
    controller: str
    params: list[str]


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Simulate the AUV (plant + autopilot) and fly a mission through the ground station")
    p.add_argument("--mission", metavar="FILE", help="mission file (.plan, .waypoints, .toml, .csv); default Table 1")
    p.add_argument("--controller", choices=["pid", "lqr", "both"], default="both",
                   help="the controller flown: pid, lqr, or both (default: an LQR run and a PID run, each in fresh "
                        "processes)")
    p.add_argument("--out", action="append", default=[], metavar="DIR|URL",
                   help="output directory (default ./runs/<timestamp>); with --no-mission, a MAVLink connection "
                        "string (udpout:/udpin:/tcpin:/tcp:HOST:PORT or a serial device) is one more ground-station "
                        "link instead, as sim_vehicle.py's --out (repeatable)")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="plant and autopilot on the wall clock")
    pace.add_argument("--speedup", type=float, default=None, metavar="N",
                      help="lockstep pace cap: 0 = as fast as possible (default), 1 = real time "
                           "(default with --no-mission)")
    p.add_argument("--home", metavar="LAT,LON", help="vehicle home (default: the mission's, else 38.40,-9.30)")
    p.add_argument("--station-keep", type=float, default=60.0, metavar="S",
                   help="station keeping after the last waypoint, vehicle s (default %(default)g, the paper's); the "
                        "summary's station-keeping check asks for this long")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up a run after S vehicle seconds (default: the path length at 0.2 m/s, at least "
                        "120 s, plus the station keeping)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="autopilot parameter (repeatable)")
    p.add_argument("--no-beta-compare", dest="beta_compare", action="store_false",
                   help="skip the extra runs with ALLOC_BETA=0")
    p.add_argument("--local", action="store_true", help="send the waypoints as MAV_FRAME_LOCAL_NED")
    p.add_argument("--heading-deg", type=float, default=0.0, metavar="DEG",
                   help="initial heading, degrees (default 0: north)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="control rate (default: the autopilot's, 50)")
    p.add_argument("--no-mission", action="store_true", help="bring the vehicle up for an external ground station")
    p.add_argument("--gcs-port", type=int, default=14550, metavar="P",
                   help="with --no-mission: the UDP port the vehicle's ground-station link sends to (default "
                        "%(default)d, QGroundControl's)")
    p.add_argument("--tcp-port", type=int, default=5760, metavar="P",
                   help="with --no-mission: the TCP port the vehicle listens on at 127.0.0.1 (default %(default)d, "
                        "as sim_vehicle.py's; 0: none)")
    p.add_argument("--param-store", metavar="FILE",
                   help="with --no-mission: the autopilot keeps the parameters set over MAVLink in FILE")
    p.add_argument("--mission-store", metavar="FILE",
                   help="with --no-mission: the autopilot keeps the uploaded mission in FILE")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-key", metavar="FILE",
                     help="with --no-mission: the autopilot signs with this key (32 raw bytes or 64 hex digits)")
    key.add_argument("--signing-passphrase", metavar="TEXT",
                     help="with --no-mission: the autopilot's signing key is SHA-256 of TEXT (MAVProxy's passphrase)")
    p.add_argument("--cpu", type=int, default=None, metavar="N",
                   help="pin plant and autopilot to CPU N (default: the idlest CPU at launch, when there are 2 or more)")
    p.add_argument("--no-pin", action="store_true", help="do not pin the children to a CPU")
    p.add_argument("--heartbeat-timeout", type=float, default=30.0, metavar="S",
                   help="wait this long for the vehicle's first heartbeat, and as long for it to be ready to "
                        "arm (default %(default)g s)")
    p.add_argument("--nav", choices=["truth", "ekf"], default="truth",
                   help="navigation source: truth (the plant's state, the paper's assumption; default %(default)s) or ekf (the "
                        "autopilot's filter on simulated sensors, NAV_SOURCE=1)")
    p.add_argument("--sensors", metavar="PRESET|FILE", default=None,
                   help="the plant's sensors (ideal, typical, poor or a sensor file); default none, typical with --nav ekf")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the sensor errors (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no live progress")
    add_version(p)
    return p


SENSOR_PRESETS = ("ideal", "typical", "poor")   # auv-sitl --sensors; a file's entries are checked by auv-sitl


def _parse_home(text: str) -> Home:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--home: expected LAT,LON in degrees, not {text!r}") from None
    if not Home.valid(lat, lon):
        raise UsageError(f"--home: {text!r} is out of range")
    return Home(lat, lon, 0.0)


def _validate(a) -> None:
    """Every argument, before any process starts: what the plant or the autopilot would refuse is refused here,
    in one line (exit 2), instead of by children that exit or flights that fail."""
    for name in ("station_keep", "speedup"):
        non_negative(f"--{name.replace('_', '-')}", getattr(a, name))
    for name in ("timeout", "heartbeat_timeout"):
        v = getattr(a, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number of seconds, not {v}")
    if not math.isfinite(a.heading_deg):
        raise UsageError(f"--heading-deg must be finite, not {a.heading_deg}")
    if a.cpu is not None and a.cpu < 0:
        raise UsageError(f"--cpu {a.cpu}: must be a CPU index >= 0")
    for p in a.param:
        name, eq, val = p.partition("=")
        if not eq or not name.strip():
            raise UsageError(f"--param: expected NAME=VALUE, not {p!r}")
        try:
            float(val)
        except ValueError:
            raise UsageError(f"--param {name}: {val!r} is not a number") from None
    if a.speedup is None:       # a vehicle left to an external ground station runs at real-time pace
        a.speedup = 1.0 if a.no_mission else 0.0
    if a.nav == "ekf" and a.sensors is None:
        a.sensors = "typical"
    if a.sensors is not None and a.sensors not in SENSOR_PRESETS and not Path(a.sensors).is_file():
        raise UsageError(f"--sensors {a.sensors}: neither a preset ({', '.join(SENSOR_PRESETS)}) nor a file")
    if a.seed < 0:
        raise UsageError(f"--seed {a.seed}: must be >= 0")
    if not 1 <= a.gcs_port <= 65535:
        raise UsageError(f"--gcs-port: {a.gcs_port} is not a UDP port")
    if not 0 <= a.tcp_port <= 65535:
        raise UsageError(f"--tcp-port: {a.tcp_port} is not a TCP port (0: none)")
    _split_out(a)
    for opt in ("param_store", "mission_store", "signing_key", "signing_passphrase"):
        if getattr(a, opt) is not None and not a.no_mission:
            raise UsageError(f"--{opt.replace('_', '-')}: only with --no-mission (flown missions start from the "
                             f"configuration, so their results are reproducible)")
    a.mission_obj = None if a.no_mission else load_mission(a.mission or table1_path())
    if a.home:
        a.home_obj = _parse_home(a.home)
    elif a.mission_obj is not None and a.mission_obj.home is not None:
        a.home_obj = a.mission_obj.home
    else:
        a.home_obj = DEFAULT_HOME
    _check_children(a)


def _check_children(a) -> None:
    """The plant's and the autopilot's own checks of the command lines a run gives them (``--check``: the
    parameter table's names and ranges, the loop and plant rates, the gains and vehicle files), both at once,
    before anything is flown: what they would refuse is a usage error here, not four failed flights."""
    sitl, fw = vehicle_args(a, None if a.no_mission else RunSpec("check", "pid", []), 1, "udpout:127.0.0.1:1", None)
    procs = []
    try:
        for cmd in (fw, sitl):
            procs.append(subprocess.Popen(cmd + ["--check"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE, text=True))
        errors = [p.communicate(timeout=120)[1] for p in procs]
    finally:
        for p in procs:                 # interrupted or timed out: none is left behind
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, err in zip(procs, errors):
        if p.returncode != 0:
            lines = [ln for ln in err.splitlines() if ln.strip()]
            text = lines[-1] if lines else f"exit code {p.returncode}"
            raise UsageError(re.sub(r"^[\w.-]+: error: ", "", text))


def _is_link(text: str) -> bool:
    """``--out`` names a MAVLink link (a connection string or a serial device), not an output directory."""
    import os
    import stat
    if text.startswith(LINK_PREFIXES):
        return True
    try:
        return stat.S_ISCHR(os.stat(text.partition(",")[0]).st_mode)
    except OSError:
        return False


def _split_out(a) -> None:
    """``--out``: at most one output directory (``a.out``) and any number of links (``a.out_links``)."""
    from auv_common.urls import LinkOpenError, check_url
    outs = a.out if isinstance(a.out, list) else ([] if a.out is None else [a.out])
    links = [o for o in outs if _is_link(o)]
    dirs = [o for o in outs if not _is_link(o)]
    if len(dirs) > 1:
        raise UsageError(f"--out: two output directories ({dirs[0]!r}, {dirs[1]!r})")
    if links and not a.no_mission:
        raise UsageError(f"--out {links[0]}: a link is only for --no-mission (a flown mission has its own "
                         f"ground station)")
    for url in links:
        try:
            check_url(url, "--out")
        except LinkOpenError as e:
            raise UsageError(str(e)) from None
    a.out = dirs[0] if dirs else None
    a.out_links = links


def gcs_urls(a) -> list[str]:
    """The autopilot's ground-station links for ``--no-mission``: UDP to --gcs-port, the TCP server, --out URLs."""
    urls = [f"udpout:127.0.0.1:{a.gcs_port}"]
    if a.tcp_port:
        urls.append(f"tcpin:127.0.0.1:{a.tcp_port}")
    for url in a.out_links:
        if url not in urls:
            urls.append(url)
    return urls


def _cpu(a) -> int | None:
    """The CPU for plant and autopilot: ``--cpu``, else the idlest allowed one right now (None: unpinned)."""
    if a.no_pin:
        return None
    if a.cpu is not None:
        return a.cpu
    return idlest_cpu(0.1) if len(allowed_cpus()) >= 2 else None


def vehicle_args(a, run: RunSpec | None, sim_port: int, gcs_url: str | list[str], cpu: int | None) -> tuple[list, list]:
    """The plant's and the autopilot's command lines for one run (``run`` None: ``--no-mission``); ``gcs_url``
    one ground-station link or several."""
    py = sys.executable
    sitl = [py, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--heading-deg", repr(a.heading_deg)]
    fw = [py, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}"]
    for url in ([gcs_url] if isinstance(gcs_url, str) else gcs_url):
        fw += ["--gcs", url]
    fw += ["--home", f"{a.home_obj.lat_deg!r},{a.home_obj.lon_deg!r}"]
    if a.realtime:
        sitl.append("--realtime")
        fw.append("--realtime")
    else:
        sitl += ["--speedup", repr(a.speedup)]
    if getattr(a, "sensors", None) is not None:
        sitl += ["--sensors", a.sensors, "--seed", str(a.seed)]
    if getattr(a, "nav", "truth") == "ekf":
        fw += ["--param", "NAV_SOURCE=1"]
    if a.rate is not None:
        sitl += ["--rate", repr(a.rate)]
        fw += ["--rate", repr(a.rate)]
    if cpu is not None:
        sitl += ["--cpu", str(cpu)]
        fw += ["--cpu", str(cpu)]
    if run is not None:
        fw += ["--controller", run.controller]
    for p in (run.params if run else []) + a.param:
        fw += ["--param", p]
    if run is None:
        if a.param_store is not None:
            fw += ["--param-store", a.param_store]
        if a.mission_store is not None:
            fw += ["--mission-store", a.mission_store]
        if a.signing_key is not None:
            fw += ["--signing-key", a.signing_key]
        if a.signing_passphrase is not None:
            fw += ["--signing-passphrase", a.signing_passphrase]
    return sitl, fw


def _start_vehicle(launcher: Launcher, a, run: RunSpec | None, out: Path, gcs_url: str | list[str]) -> None:
    tag = run.name if run else "vehicle"
    cpu = _cpu(a)
    sitl, fw = vehicle_args(a, run, free_udp_port(), gcs_url, cpu)
    ps = launcher.start("sitl", sitl, out / f"sitl-{tag}.log")
    pf = launcher.start("firmware", fw, out / f"firmware-{tag}.log")
    where = "unpinned" if cpu is None else f"on CPU {cpu}"
    print(f"[{tag}] started sitl pid {ps.pid}, firmware pid {pf.pid} {where} (logs {ps.log_path}, {pf.log_path})",
          flush=True)


def _wait_vehicle(client: VehicleClient, launcher: Launcher, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while True:
        why = launcher.check()
        if why:
            raise LinkError(why)
        try:
            client.wait_heartbeat(0.5)
            return
        except LinkError:
            if time.monotonic() > end:
                raise LinkError(f"no vehicle heartbeat within {timeout_s:g} s") from None


def fly_run(a, run: RunSpec, out: Path) -> tuple[bool, str]:
    """One run in fresh processes; the tlog is written even when the run fails."""
    launcher = Launcher()
    gcs_port = free_udp_port()
    tlog = out / f"flight-{run.name}.tlog"
    rec = Recorder(tlog)
    client = VehicleClient(f"udpin:127.0.0.1:{gcs_port}", recorder=rec)
    progress = Progress(sys.stdout, quiet=a.quiet)
    try:
        _start_vehicle(launcher, a, run, out, f"udpout:127.0.0.1:{gcs_port}")
        _wait_vehicle(client, launcher, a.heartbeat_timeout)
        progress.event(f"[{run.name}] vehicle up (sysid {client.target_system}); "
                       f"controller {run.controller}{' ' + ' '.join(run.params) if run.params else ''}")
        for name in PARAMS_TO_LOG:                 # into the tlog: the summary reads radius, beta, ...
            try:
                client.param_get(name, timeout_s=1.5)
            except LinkError:
                pass
        res = fly_mission(client, a.mission_obj, local=a.local, station_keep_s=a.station_keep, timeout_s=a.timeout,
                          progress=progress, check=launcher.check, home=a.home_obj,
                          ready_timeout_s=a.heartbeat_timeout)
        if res.ok:
            return True, res.reason
        return False, _child_reason(launcher) or res.reason
    except LinkError as e:
        return False, _child_reason(launcher) or str(e)
    finally:
        client.close()
        launcher.stop_all()
        rec.close()


def _child_reason(launcher: Launcher, grace_s: float = 0.5) -> str | None:
    """A failed run's reason when a child has exited (its own last line and exit code), waiting ``grace_s`` for
    an exit under way: what the vehicle said (a refused arm, silence) follows from it and would mislead."""
    end = time.monotonic() + grace_s
    while True:
        why = launcher.check()
        if why or time.monotonic() >= end:
            return why
        time.sleep(0.05)


def _unmet(s: dict) -> str:
    """The checks a run's summary does not meet, with the figures that fail them ("" when all are met)."""
    if "error" in s:
        return s["error"]
    out = []
    for name, passed in s.get("checks", {}).items():
        if passed:
            continue
        if name == "station_keeping":
            sk = s["station_keeping"]
            out.append(f"station_keeping ({_f(sk['duration_s'], 1)} s of {sk['required_s']:g} s, within "
                       f"{_f(sk['max_radius_m'], 2)} m of {_f(sk['neighbourhood_m'], 2)} m)")
        elif name == "thrust_limits":
            out.append(f"thrust_limits ({_f(s['min_thrust_n'], 1)}..{_f(s['max_thrust_n'], 1)} N)")
        elif name == "pitch_limit":
            out.append(f"pitch_limit ({_f(s['max_abs_pitch_deg'], 1)} deg)")
        else:
            out.append(name)
    return ("checks not met: " + ", ".join(out)) if out else ""


def _table(summary: dict) -> str:
    hdr = f"{'run':<10} {'result':<6} {'mission s':>9} {'wps':>4} {'miss max m':>10} {'depth err m':>11} " \
          f"{'SK s':>6} {'SK r m':>6} {'thrust N':>14} {'|pitch| deg':>11} {'overshoot m':>11} {'loop Hz':>7} " \
          f"{'x real':>6} {'ticks/wall s':>12}"
    rows = [hdr, "-" * len(hdr)]
    for name, s in summary.items():
        if name == "conclusions" or not isinstance(s, dict) or "waypoints" not in s:
            continue
        wps = s["waypoints"]
        got = [w for w in wps if w["time_s"] is not None]
        miss = max((w["miss_distance_m"] for w in got), default=None)
        dep = max((w["depth_error_m"] for w in got), default=None)
        sk = s["station_keeping"]
        thr = f"{_f(s['min_thrust_n'], 1)}..{_f(s['max_thrust_n'], 1)}"
        ok = "ok" if s.get("ok") and all(s["checks"].values()) else "FAIL"
        rows.append(f"{name:<10} {ok:<6} {_f(s['mission_time_s'], 1):>9} {len(got):>2}/{len(wps):<1} "
                    f"{_f(miss, 2):>10} {_f(dep, 2):>11} {_f(sk['duration_s'], 1):>6} {_f(sk['max_radius_m'], 2):>6} "
                    f"{thr:>14} {_f(s['max_abs_pitch_deg'], 1):>11} {_f(s['overshoot_m'], 2):>11} "
                    f"{_f(s['loop']['rate_hz'], 1):>7} {_f(s['loop'].get('realtime_factor'), 1):>6} "
                    f"{_f(s['loop'].get('ticks_per_wall_s'), 0):>12}")
    nav = [(name, s["navigation"]) for name, s in summary.items()
           if isinstance(s, dict) and isinstance(s.get("navigation"), dict) and s["navigation"].get("samples")]
    if nav:
        rows += ["", "navigation error (estimate - truth, MISSION_START to the end; the figures above are the truth's)",
                 f"{'run':<10} {'horiz RMS m':>11} {'horiz max m':>11} {'depth RMS m':>11} {'depth max m':>11}"]
        for name, n in nav:
            rows.append(f"{name:<10} {_f(n['horizontal_rms_m'], 3):>11} {_f(n['horizontal_max_m'], 3):>11} "
                        f"{_f(n['depth_rms_m'], 3):>11} {_f(n['depth_max_m'], 3):>11}")
    return "\n".join(rows)


def _f(v, nd: int) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _conclusion_lines(c: dict) -> list[str]:
    out = []
    if "lqr_faster_than_pid" in c:
        out.append(f"LQR faster than PID: {'yes' if c['lqr_faster_than_pid'] else 'NO'} "
                   f"(LQR {_f(c['lqr_mission_time_s'], 1)} s, PID {_f(c['pid_mission_time_s'], 1)} s)")
    for ctl in ("pid", "lqr"):
        if f"{ctl}_beta_reduces_overshoot" in c:
            out.append(f"{ctl.upper()}: beta > 0 reduces the waypoint overshoot: "
                       f"{'yes' if c[f'{ctl}_beta_reduces_overshoot'] else 'NO'} "
                       f"({_f(c[f'{ctl}_overshoot_m'], 2)} m vs {_f(c[f'{ctl}_beta0_overshoot_m'], 2)} m with beta = 0)")
    return out


def _claim_gcs_port(port: int) -> socket.socket:
    """Hold the ground-station port of a ``--no-mission`` vehicle for this process: an abstract Unix socket named
    after it (Linux; released when the process ends, however it ends). The vehicle's link only sends to the port,
    so no bind would fail for a second vehicle; without this claim two vehicles would answer one ground station.
    UsageError when another ``auv-sim --no-mission`` holds it."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        sock.bind(f"\0auv-sim-gcs-udp-127.0.0.1:{port}")
    except OSError:
        sock.close()
        raise UsageError(f"--gcs-port {port}: UDP port {port} is already in use by another auv-sim --no-mission "
                         f"vehicle (stop it, or choose another --gcs-port)") from None
    return sock


def _no_mission(a) -> int:
    launcher = Launcher()
    out = a.out_dir
    urls = gcs_urls(a)
    try:
        _start_vehicle(launcher, a, None, out, urls)
        pace = "on the wall clock" if a.realtime else \
            ("lockstep as fast as possible" if a.speedup == 0 else f"lockstep at {a.speedup:g}x real time")
        print(f"{PROG}: vehicle started ({pace}): home {a.home_obj.lat_deg:.6f},{a.home_obj.lon_deg:.6f}; its ground-station links: "
              f"{', '.join(urls)}")
        tcp = f" or --master=tcp:127.0.0.1:{a.tcp_port}" if a.tcp_port else ""
        print(f"  connect QGroundControl (UDP, port {a.gcs_port}) or: mavproxy.py --master=udpin:127.0.0.1:{a.gcs_port}{tcp}")
        print(f"  logs in {out}; Ctrl-C to stop")
        while True:
            why = launcher.check()
            if why:
                print(f"{PROG}: {why}", file=sys.stderr)
                return 1
            time.sleep(0.2)
    except (KeyboardInterrupt, Terminated) as e:   # how a vehicle left to a ground station is meant to end: 0
        launcher.stop_all()
        name = "SIGINT" if isinstance(e, KeyboardInterrupt) else signal.Signals(e.signum).name
        print(f"{PROG}: stopped by {name}; children stopped", file=sys.stderr)
        return 0
    finally:
        launcher.stop_all()


def _out_dir(arg: str | None) -> Path:
    """``--out``, or ``./runs/<timestamp>``, created."""
    out = Path(arg) if arg else Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create {out}: {e.strerror or e}") from None
    return out


def main(argv: list[str] | None = None) -> int:
    try:
        a = build_parser().parse_args(argv)
        _validate(a)
        a.gcs_claim = _claim_gcs_port(a.gcs_port) if a.no_mission else None   # held until this process ends
        a.out_dir = _out_dir(a.out)
    except (UsageError, MissionFileError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    old_term = signal.signal(signal.SIGTERM, on_term)
    try:
        if a.no_mission:
            return _no_mission(a)
        return _simulate(a)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; children stopped", file=sys.stderr)
        return 130
    except Terminated as t:
        print(f"{PROG}: terminated; children stopped", file=sys.stderr)
        return 128 + t.signum
    finally:
        signal.signal(signal.SIGTERM, old_term)


def _simulate(a) -> int:
    out = a.out_dir
    from gcs.plot import plot_flights
    from gcs.summary import conclusions, load_flight, summarize

    ctls = ["lqr", "pid"] if a.controller == "both" else [a.controller]
    runs = [RunSpec(c, c, []) for c in ctls]
    if a.beta_compare:
        runs += [RunSpec(f"{c}_beta0", c, ["ALLOC_BETA=0"]) for c in ctls]
    print(f"{PROG}: mission {a.mission_obj.source} ({len(a.mission_obj.items)} waypoints), home "
          f"{a.home_obj.lat_deg:.6f},{a.home_obj.lon_deg:.6f}, runs {', '.join(r.name for r in runs)}; output {out}")
    summary: dict = {}
    flights = {}
    failures = []
    for run in runs:
        t0 = time.monotonic()
        ok, reason = fly_run(a, run, out)
        wall = time.monotonic() - t0
        tlog = out / f"flight-{run.name}.tlog"
        try:
            flights[run.name] = load_flight(tlog)
            s = summarize(flights[run.name], station_keep_s=a.station_keep)
        except Exception as e:       # a log cut short by a crash: report, keep the other runs
            s = {"error": f"cannot read {tlog}: {e}"}
        s["ok"], s["reason"], s["wall_s"] = ok, reason, round(wall, 2)
        summary[run.name] = s
        main_run = not run.name.endswith("_beta0")
        unmet = _unmet(s)             # flown to the end, but the log may not show what the paper requires
        print(f"[{run.name}] {'ok' if ok and not unmet else 'FAILED'}: {reason} ({wall:.1f} s wall)"
              + (f"; {unmet}" if ok and unmet else ""), flush=True)
        if main_run and (not ok or unmet):
            failures.append(run.name)
    summary["conclusions"] = conclusions(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    shown = [r.name for r in runs if not r.name.endswith("_beta0") and r.name in flights and len(flights[r.name].t)]
    if shown:
        try:
            plot_flights([flights[k] for k in shown], out / "fig7.png", labels=[k.upper() for k in shown])
        except Exception as e:
            print(f"{PROG}: no figure: {e}", file=sys.stderr)
    print()
    print(_table(summary))
    for ln in _conclusion_lines(summary["conclusions"]):
        print(ln)
    print(f"\n{out / 'summary.json'}  {out / 'fig7.png'}  " + "  ".join(str(out / f"flight-{r.name}.tlog") for r in runs))
    if failures:
        print(f"{PROG}: failed: {', '.join(failures)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
