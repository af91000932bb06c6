"""``python -m gcs`` / ``auv-gcs``: a scriptable ground station.

    auv-gcs [--connect URL] [--tlog FILE] COMMAND ...
      upload FILE [--local]      download [FILE]      clear
      arm | disarm | mode NAME | start | reboot | goto NORTH EAST DEPTH [--global]
      param list | get NAME | set NAME VALUE | save FILE | load FILE | store | reset
      run FILE [--local] [--station-keep S] [--timeout S] [--disarm]
      log --out FILE.tlog [--csv FILE] [--duration S]
      signing setup [--current-key FILE | --current-passphrase TEXT] | signing disable
      plot FILE.tlog [FILE.tlog ...] --out fig.png [--labels A,B]

Exit codes: 0 success; 1 the vehicle or the link failed (no heartbeat, refused, timeout, failed run);
2 a bad argument or file, or a connection string that cannot be opened (one line naming it; nothing is sent); 130/143 interrupted by SIGINT/SIGTERM
(the log files are flushed and closed first; for ``log``, which runs until interrupted, 0).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import struct
import sys
import time
import tomllib
from pathlib import Path

import gcs  # noqa: F401  (MAVLink 2, common dialect, before pymavlink is imported)
from auv_common.geo import global_from_ned
from auv_common.urls import LinkOpenError, check_port_free, check_url
from auv_common.cli import Parser, Terminated, UsageError, add_version, non_negative, on_term
from gcs.client import DEFAULT_URL, MODES, ConnectError, LinkError, VehicleClient, mode_number
from gcs.missions import FORMATS, MissionFileError, frame_name, load_mission, save_mission
from gcs.tlog import Recorder

PROG = "auv-gcs"


def _command(sub, name: str, help: str, description: str | None = None) -> argparse.ArgumentParser:
    """A subcommand whose ``--help`` describes it (its one-line help, unless a longer description is given)."""
    return sub.add_parser(name, help=help, description=description or help[:1].upper() + help[1:])


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Scriptable MAVLink ground station for the AUV autopilot")
    p.add_argument("--connect", default=DEFAULT_URL, metavar="URL",
                   help=f"pymavlink connection string (default {DEFAULT_URL}; serial: /dev/ttyUSB0,57600)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="wait this long for the vehicle's heartbeat (default %(default)g s)")
    p.add_argument("--ready-timeout", type=float, default=10.0, metavar="S",
                   help="arming (arm, run) waits up to S s for the vehicle to report itself ready to arm, and tries "
                        "a temporarily rejected arm again until then (default %(default)g)")
    p.add_argument("--tlog", metavar="FILE", help="record every MAVLink frame of this session as a .tlog")
    p.add_argument("--sysid", type=int, default=255, help="our MAVLink system id (default 255)")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): sign everything, refuse unsigned "
                          "vehicle traffic")
    key.add_argument("--signing-passphrase", metavar="TEXT",
                     help="the signing key as SHA-256 of TEXT (as MAVProxy's and QGroundControl's passphrase)")
    add_version(p)
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser, metavar="COMMAND",
                           title="commands", description="auv-gcs COMMAND --help describes each one")
    s = _command(sub, "upload", help="upload a mission file (.plan, .waypoints, .toml, .csv)",
                       description="Upload a mission file; local tables are converted about the vehicle's home.")
    s.add_argument("file", metavar="FILE", help="mission file: .plan, .waypoints (QGC WPL 110), .toml or .csv")
    s.add_argument("--local", action="store_true", help="send local waypoints as MAV_FRAME_LOCAL_NED")
    s = _command(sub, "download", help="download the mission (to FILE, format from its extension)",
                       description="Download the vehicle's mission: printed, or written to FILE.")
    s.add_argument("file", nargs="?", metavar="FILE",
                   help="write it here (.plan, .waypoints, .toml or .csv, from the extension); default: print it")
    _command(sub, "clear", help="clear the mission")
    _command(sub, "arm", help="arm (waits up to --ready-timeout for the vehicle to be ready)")
    _command(sub, "disarm", help="disarm (thrust to zero)")
    s = _command(sub, "mode", help=f"set the flight mode ({', '.join(MODES)})")
    s.add_argument("name", metavar="NAME", help=f"flight mode: {', '.join(MODES)} (ArduSub names)")
    _command(sub, "start", help="MISSION_START")
    _command(sub, "reboot", help="reboot the autopilot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN; refused while armed)")
    s = _command(sub, "goto", help="GUIDED: go to a point and keep station there (MAV_CMD_DO_REPOSITION)")
    s.add_argument("north", metavar="NORTH", help="metres north of home (latitude, degrees, with --global)")
    s.add_argument("east", metavar="EAST", help="metres east of home (longitude, degrees, with --global)")
    s.add_argument("depth", metavar="DEPTH", help="depth, metres (positive down)")
    s.add_argument("--global", dest="global_", action="store_true", help="NORTH EAST are latitude and longitude")
    s = _command(sub, "param", help="parameters: list | get NAME | set NAME VALUE | save FILE | load FILE | "
                       "store (into the vehicle's persistent storage) | reset (all to the vehicle's defaults)")
    s.add_argument("action", choices=["list", "get", "set", "save", "load", "store", "reset"],
                   help="list [PATTERN], get NAME, set NAME VALUE, save FILE, load FILE (.toml, or NAME VALUE "
                        "lines), store, reset")
    s.add_argument("args", nargs="*", metavar="ARG", help="the action's arguments")
    s = _command(sub, "run", help="upload, arm, AUTO, start; follow to completion and station keeping")
    s.add_argument("file", metavar="FILE", help="mission file: .plan, .waypoints, .toml or .csv")
    s.add_argument("--local", action="store_true", help="send local waypoints as MAV_FRAME_LOCAL_NED")
    s.add_argument("--station-keep", type=float, default=60.0, metavar="S",
                   help="station keeping after the last waypoint, vehicle time (default 60 s)")
    s.add_argument("--timeout", dest="run_timeout", type=float, default=None, metavar="S",
                   help="give up after S s of vehicle time (default from the path length)")
    s.add_argument("--disarm", action="store_true", help="disarm at the end")
    s = _command(sub, "log", help="record telemetry until Ctrl-C / SIGTERM (or --duration)")
    s.add_argument("--out", required=True, metavar="FILE.tlog", help="the log to write (MAVLink .tlog)")
    s.add_argument("--csv", metavar="FILE", help="also write the main state as CSV")
    s.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S s (wall clock; default: at Ctrl-C or SIGTERM)")
    s.add_argument("--flush-s", type=float, default=0.2, metavar="S",
                   help="write the buffered log to disk every S s (default 0.2; always on exit and on signals)")
    s = _command(sub, "signing", help="setup: give the vehicle the key of --signing-key/--signing-passphrase "
                 "(SETUP_SIGNING; this station signs once the vehicle answers signed with it); disable: turn "
                 "signing off")
    s.add_argument("action", choices=["setup", "disable"], help="setup or disable")
    cur = s.add_mutually_exclusive_group()
    cur.add_argument("--current-key", dest="current_key_file", metavar="FILE",
                     help="setup: the key the vehicle signs with now, to change it (default: the vehicle has none, "
                          "or the link is trusted)")
    cur.add_argument("--current-passphrase", metavar="TEXT", help="setup: the vehicle's current passphrase")
    s = _command(sub, "plot", help="Fig. 7 from one or more .tlog files")
    s.add_argument("tlogs", nargs="+", metavar="FILE.tlog", help="flight logs (auv-gcs --tlog, log, run, auv-sim)")
    s.add_argument("--out", required=True, metavar="FIG.png", help="the figure to write (PNG)")
    s.add_argument("--labels", default=None, help="comma-separated run labels (default: file names)")
    s.add_argument("--mission", default=None, metavar="FILE",
                   help="draw the waypoints of this mission file (default: the mission uploaded in the log)")
    return p


def _validate(a) -> None:
    """Everything that can be checked before touching the link."""
    if a.cmd != "plot":
        try:
            check_url(a.connect, "--connect")        # nothing is written (a log) for a link that cannot open
            check_port_free(a.connect, "--connect")
        except LinkOpenError as e:
            raise UsageError(str(e)) from None
    non_negative("--timeout", a.timeout)
    non_negative("--ready-timeout", a.ready_timeout)
    from auv_common.signing import SigningError, key_from_file, key_from_passphrase
    try:
        a.key = (key_from_file(a.signing_key) if a.signing_key else
                 key_from_passphrase(a.signing_passphrase) if a.signing_passphrase is not None else None)
        a.current_key = None
        if a.cmd == "signing":
            if a.key is None:
                raise UsageError(f"signing {a.action}: give the key with --signing-key FILE or "
                                 f"--signing-passphrase TEXT")
            if a.action == "setup" and not any(a.key):
                raise UsageError("signing setup: an all-zero key turns signing off (use 'signing disable')")
            if a.current_key_file:
                a.current_key = key_from_file(a.current_key_file)
            elif a.current_passphrase is not None:
                a.current_key = key_from_passphrase(a.current_passphrase)
    except SigningError as e:
        raise UsageError(str(e)) from None
    if a.cmd in ("upload", "run"):
        a.mission = load_mission(a.file)                      # MissionFileError: one line, nothing sent
    if a.cmd == "run":
        non_negative("--station-keep", a.station_keep)
        non_negative("--timeout", a.run_timeout)
    if a.cmd == "download" and a.file:
        if Path(a.file).suffix.lower() not in FORMATS:
            raise UsageError(f"{a.file}: unknown mission format (use .plan, .waypoints, .toml or .csv)")
        _check_writable(a.file)
    if a.cmd == "param" and a.action == "save" and len(a.args) == 1:
        _check_writable(a.args[0])
    if a.cmd == "log":
        _check_writable(a.out)
        if a.csv:
            _check_writable(a.csv)
    if a.cmd == "plot":
        _check_writable(a.out)
    if a.tlog:
        _check_writable(a.tlog)
    if a.cmd == "mode":
        try:
            a.mode_number = mode_number(a.name)
        except LinkError as e:
            raise UsageError(str(e)) from None
    if a.cmd == "goto":
        try:
            a.point = tuple(float(v) for v in (a.north, a.east, a.depth))
        except ValueError:
            raise UsageError(f"goto {a.north} {a.east} {a.depth}: three numbers expected") from None
        if not all(math.isfinite(v) for v in a.point):
            raise UsageError(f"goto {a.north} {a.east} {a.depth}: not finite")
        if a.point[2] < 0:
            raise UsageError(f"goto: depth {a.depth} is above the surface (depth is positive down)")
        if a.global_ and not (-90 <= a.point[0] <= 90 and -180 <= a.point[1] <= 180):
            raise UsageError(f"goto --global {a.north} {a.east}: latitude or longitude out of range")
    if a.cmd == "param":
        need = {"list": (0, 1), "get": (1, 1), "set": (2, 2), "save": (1, 1), "load": (1, 1), "store": (0, 0),
                "reset": (0, 0)}[a.action]
        if not need[0] <= len(a.args) <= need[1]:
            raise UsageError(f"param {a.action}: expected {need[0]} argument(s), got {len(a.args)}")
        if a.action == "set":
            try:
                a.value = float(a.args[1])
            except ValueError:
                raise UsageError(f"param set: {a.args[1]!r} is not a number") from None
            if not math.isfinite(a.value):
                raise UsageError(f"param set: {a.args[1]!r} is not a finite number")
        if a.action == "load":
            a.param_values = read_param_file(a.args[0])
    if a.cmd == "log":
        non_negative("--duration", a.duration)
        non_negative("--flush-s", a.flush_s)
    if a.cmd == "plot":
        for t in a.tlogs:
            if not Path(t).is_file():
                raise UsageError(f"{t}: no such file")
        if a.labels is not None and len(a.labels.split(",")) != len(a.tlogs):
            raise UsageError(f"--labels names {len(a.labels.split(','))} runs for {len(a.tlogs)} logs")
        a.mission_obj = load_mission(a.mission) if a.mission else None


def _check_writable(path: str) -> None:
    """UsageError unless ``path`` can be written: its folder exists and is writable, and it is not a folder."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UsageError(f"{path}: is a directory, not a file")
    if not parent.is_dir():
        raise UsageError(f"{path}: cannot write: no directory {parent}")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{path}: cannot write: directory {parent} is not writable")


def read_param_file(path: str) -> list[tuple[str, float]]:
    """Parameters from a TOML file ([GROUP] KEY = v) or a MAVProxy/QGC text file (NAME VALUE per line)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    out: list[tuple[str, float]] = []
    if p.suffix.lower() == ".toml":
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise UsageError(f"{path}: not valid TOML: {e}") from None
        for k, v in doc.items():
            items = [(f"{k}_{k2}", v2) for k2, v2 in v.items()] if isinstance(v, dict) else [(k, v)]
            for name, val in items:
                if isinstance(val, bool) or not isinstance(val, (int, float)):
                    raise UsageError(f"{path}: {name}: {val!r} is not a number")
                out.append((name.upper(), float(val)))
        return out
    for n, ln in enumerate(text.splitlines(), start=1):
        s = ln.split("#", 1)[0].strip()
        if not s:
            continue
        cols = s.split("\t") if "\t" in s else s.replace(",", " ").split()
        if len(cols) >= 5:              # QGC: sysid compid name value type
            cols = cols[2:4]
        if len(cols) < 2:
            raise UsageError(f"{path}:{n}: expected NAME VALUE")
        try:
            out.append((cols[0].strip().upper(), float(cols[1])))
        except ValueError:
            raise UsageError(f"{path}:{n}: {cols[0]}: {cols[1]!r} is not a number") from None
    return out


def write_param_file(path: str, params: list[tuple[str, float, int]]) -> None:
    p = Path(path)
    if p.suffix.lower() == ".toml":
        groups: dict[str, list[tuple[str, float]]] = {}
        for name, value, _t in params:
            g, _, key = name.partition("_") if "_" in name else ("", "", name)
            groups.setdefault(g, []).append((key, value))
        out = ["# parameters downloaded by auv-gcs: [GROUP] KEY = value is the parameter GROUP_KEY"]
        out += [f"{k} = {_fmt(v)}" for k, v in groups.pop("", [])]
        for g, kv in groups.items():
            out += ["", f"[{g}]"] + [f"{k} = {_fmt(v)}" for k, v in kv]
        text = "\n".join(out) + "\n"
    else:
        text = "".join(f"{name:<16} {_fmt(value)}\n" for name, value, _t in params)
    p.write_text(text, encoding="utf-8")


def _fmt(v: float) -> str:
    """The shortest text that reads back as the same float32 (PARAM_VALUE carries float32)."""
    if float(v).is_integer() and abs(v) < 1e15:
        return f"{int(v)}.0"
    f32 = struct.pack("<f", v)
    for digits in range(1, 10):
        text = f"{v:.{digits}g}"
        if struct.pack("<f", float(text)) == f32:
            break
    return text if ("." in text or "e" in text or "n" in text) else text + ".0"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        a = parser.parse_args(argv)
        _validate(a)
    except (UsageError, MissionFileError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    if a.cmd == "plot":
        return _plot(a)
    old_term = signal.signal(signal.SIGTERM, on_term)
    rec = None
    client = None
    try:
        if a.cmd == "log" or a.tlog:
            try:
                rec = Recorder(a.out if a.cmd == "log" else a.tlog, getattr(a, "csv", None),
                               flush_period_s=getattr(a, "flush_s", 0.2))
            except OSError as e:
                print(f"{PROG}: error: cannot write log: {e.strerror or e}", file=sys.stderr)
                return 2
        # signing setup starts with the vehicle's current key (or none); it switches once the vehicle answers
        first_key = a.current_key if a.cmd == "signing" and a.action == "setup" else a.key
        client = VehicleClient(a.connect, sysid=a.sysid, recorder=rec, signing_key=first_key,
                               on_statustext=lambda sev, text: print(f"vehicle: {text}", file=sys.stderr)
                               if sev <= 4 else None)
        client.wait_heartbeat(a.timeout)
        return _dispatch(a, client)
    except ConnectError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except LinkError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 0 if a.cmd == "log" else 130          # Ctrl-C is how a log is meant to end
    except Terminated as t:
        print(f"{PROG}: terminated", file=sys.stderr)
        return 0 if a.cmd == "log" else 128 + t.signum
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if rec is not None:
            rec.close()
        if client is not None:
            client.close()


def _dispatch(a, c: VehicleClient) -> int:
    if a.cmd == "upload":
        home = c.get_home()
        m = a.mission
        wire = (m.to_local(home) if not m.is_local else m) if a.local else m.to_global(home)
        n = c.upload_mission(wire, home)
        print(f"uploaded {n - 1} waypoints (+ home) from {a.file}")
        return 0
    if a.cmd == "download":
        home, m = c.download_mission()
        if a.file:
            try:
                fmt = save_mission(m, a.file, home=home)
            except OSError as e:
                print(f"{PROG}: error: {a.file}: cannot write: {e.strerror or e}", file=sys.stderr)
                return 2
            print(f"downloaded {len(m.items)} waypoints to {a.file} ({fmt})")
        else:
            if home is not None:
                print(f"0 home {home.lat_deg:.7f} {home.lon_deg:.7f} {home.alt_m:.2f}")
            for seq, it in enumerate(m.items, start=1):
                print(f"{seq} {frame_name(it.frame)} x={it.x:.7f} y={it.y:.7f} z={it.z:.3f} "
                      f"hold={it.hold_s:g}s radius={it.radius_m:g}m")
        return 0
    if a.cmd == "clear":
        c.clear_mission()
        print("mission cleared")
        return 0
    if a.cmd in ("arm", "disarm"):
        c.arm(a.cmd == "arm", wait_s=a.ready_timeout)
        print(f"{a.cmd}ed")
        return 0
    if a.cmd == "mode":
        c.set_mode(a.mode_number)
        print(f"mode {a.name.upper()}")
        return 0
    if a.cmd == "start":
        c.start_mission()
        print("mission started")
        return 0
    if a.cmd == "goto":
        n, e, d = a.point
        if a.global_:
            lat, lon = n, e
        else:
            home = c.get_home()
            lat, lon = global_from_ned(n, e, home.lat_deg, home.lon_deg)
        c.goto(lat, lon, d)
        print(f"going to {lat:.7f} {lon:.7f} at {d:g} m (GUIDED)")
        return 0
    if a.cmd == "reboot":
        said = c.reboot()
        print(said or "rebooting")
        return 0
    if a.cmd == "param":
        return _param(a, c)
    if a.cmd == "run":
        from gcs.run import Progress, fly_mission
        res = fly_mission(c, a.mission, local=a.local, station_keep_s=a.station_keep, timeout_s=a.run_timeout,
                          progress=Progress(sys.stdout), ready_timeout_s=a.ready_timeout)
        if res.ok and a.disarm:
            c.arm(False)
        print(res.reason if res.ok else f"{PROG}: run failed: {res.reason}", file=sys.stdout if res.ok else sys.stderr)
        return 0 if res.ok else 1
    if a.cmd == "log":
        return _log(a, c)
    if a.cmd == "signing":
        return _signing(a, c)
    raise AssertionError(a.cmd)


def _signing(a, c: VehicleClient) -> int:
    """SETUP_SIGNING, then wait for the vehicle to answer signed with the new key (setup) or unsigned (disable);
    only then does this station switch. A time-out leaves both sides as they were."""
    from auv_common.signing import SIGNED, Signing
    setup = a.action == "setup"
    new_key = a.key if setup else bytes(32)
    probe = Signing(a.key) if setup else None
    texts = c.statustext_count
    end = time.monotonic() + max(a.timeout, 1.0)
    next_send = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_send:              # repeated once a second: SETUP_SIGNING has no ACK
            next_send = time.monotonic() + 1.0
            ts = c.signing_clock() if setup else 0
            c.conn.mav.setup_signing_send(c.target_system, c.target_component, list(new_key), ts)
        m = c.conn.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != c.target_system:
            continue
        buf = m.get_msgbuf()
        if setup and probe.check(buf, 0) == SIGNED:   # the vehicle signs with the new key: switch
            c.enable_signing(a.key)
            print("signing on: the vehicle signs with the new key")
            return 0
        if not setup and not buf[2] & 1:               # the vehicle sends unsigned: switch off
            c.disable_signing()
            print("signing off")
            return 0
        if c.verifier is None or c.verifier.check(buf, 0) == SIGNED:
            c._on_message(m)                           # what the vehicle says (a refusal's reason) is kept
    why = c.statustext_since(texts, 0.0) if c.statustext_count > texts else ""
    raise LinkError(f"signing {a.action}: the vehicle did not answer {'signed with the new key' if setup else 'unsigned'}"
                    f" within {max(a.timeout, 1.0):g} s; nothing changed" + (f" ({why})" if why else
                    " (armed? signing with another key: give it with --current-key/--current-passphrase?)"))


def _param(a, c: VehicleClient) -> int:
    if a.action == "list":
        params = c.param_list()
        pattern = a.args[0].upper() if a.args else ""
        for name, value, _t in params:
            if pattern in name:
                print(f"{name:<16} {value:g}")
        return 0
    if a.action == "get":
        value, _t = c.param_get(a.args[0])
        print(f"{a.args[0].upper():<16} {value:g}")
        return 0
    if a.action == "set":
        value = c.param_set(a.args[0], a.value)
        print(f"{a.args[0].upper():<16} {value:g}")
        return 0
    if a.action == "save":
        params = c.param_list()
        write_param_file(a.args[0], params)
        print(f"saved {len(params)} parameters to {a.args[0]}")
        return 0
    if a.action == "load":
        failed = []
        known = {name: ptype for name, _v, ptype in c.param_list()}
        for name, value in a.param_values:
            if name not in known:
                failed.append(f"parameter {name}: unknown to the vehicle")
                continue
            try:
                c.param_set(name, value, ptype=known[name])
            except LinkError as e:
                failed.append(str(e))
        for f in failed:
            print(f"{PROG}: {f}", file=sys.stderr)
        print(f"loaded {len(a.param_values) - len(failed)}/{len(a.param_values)} parameters from {a.args[0]}")
        return 1 if failed else 0
    if a.action in ("store", "reset"):
        said = c.param_storage(1 if a.action == "store" else 2)      # MAV_CMD_PREFLIGHT_STORAGE
        print(said or f"param {a.action}: done")
        return 0
    raise AssertionError(a.action)


def _log(a, c: VehicleClient) -> int:
    """Record until --duration, SIGINT or SIGTERM; a signal only raises a flag, so the message being handled
    is written whole, and what the socket still holds when it arrives is drained into the log before closing."""
    stop = []
    handler = lambda signum, _frame: stop.append(signum)   # noqa: E731
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    end = time.monotonic() + a.duration if a.duration is not None else math.inf
    n = 0
    print(f"logging {a.connect} to {a.out}" + (f" and {a.csv}" if a.csv else ""), file=sys.stderr)
    try:
        while not stop and time.monotonic() < end:
            if c.pump(min(0.2, max(0.0, end - time.monotonic()))) is not None:
                n += 1
        for _ in range(100_000):
            if c.pump(0.0) is None:
                break
            n += 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        print(f"logged {n} messages" + (f" (stopped by {signal.Signals(stop[0]).name})" if stop else ""),
              file=sys.stderr)
    return 0


def _plot(a) -> int:
    """Fig. 7 of the logs; a log with no position sample is refused (exit 2) instead of drawn as a blank figure,
    and each gap in a log is named (it is drawn as a gap)."""
    from gcs.plot import gap_threshold_s, gaps, plot_flights
    from gcs.summary import load_flight, nav_error
    try:
        flights = [load_flight(t) for t in a.tlogs]
        for path, f in zip(a.tlogs, flights):
            if not len(f.t):
                raise ValueError(f"{path}: no position samples (LOCAL_POSITION_NED) to plot: an empty or "
                                 f"cut log, or one of another vehicle's link")
        out = plot_flights(flights, a.out, labels=a.labels.split(",") if a.labels else None, mission=a.mission_obj)
    except (OSError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    for path, f in zip(a.tlogs, flights):
        for t0, t1 in gaps(f.t):
            print(f"{path}: no samples for {t1 - t0:.1f} s (vehicle time {t0:.1f} to {t1:.1f} s; a gap is over "
                  f"{gap_threshold_s(f.t):.1f} s): drawn as a gap")
    print(f"wrote {out}")
    for f in flights:                 # flown on the filter: the plot is the truth (SIM_STATE); the estimate's error
        n = nav_error(f)
        if n and n.get("samples"):
            print(f"{f.label}: judged from the truth; navigation error horizontal RMS {n['horizontal_rms_m']:.3f} m, "
                  f"max {n['horizontal_max_m']:.3f} m; depth RMS {n['depth_rms_m']:.3f} m, max {n['depth_max_m']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
