"""``python -m firmware_py`` / ``auv-firmware``: the autopilot process.

- Loads the parameter table (built-in defaults <- gains file for the PID gains <- ``--params FILE`` <- the
  parameter store ``--param-store FILE`` <- ``--param NAME=VALUE`` <- the option shortcuts ``--rate``/
  ``--controller``) and the gains file, builds the core. Values set at run time go to the store, if any.
- Connects the plant (``--sim``, HIL over MAVLink) and the ground station (``--gcs``).
- Runs the task table: the control step on every tick, the ground-station link, plant heartbeat, failsafe
  supervision and the 1 Hz timing report at their own rates (``scheduler.py``; ``docs/firmware.md``).
  Lockstep (default): one tick per new plant stamp, no sleeping, the socket is waited on with a short timeout.
  Real time (``--realtime``): absolute deadlines on the monotonic clock, sleep then spin.
- MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the same stop, then (reboot) the process starts again in place.
- SIGINT/SIGTERM: thrust to zero (a zero HIL_ACTUATOR_CONTROLS, disarmed), a last STATUSTEXT, the timing table
  (also on other exits with ``--perf``), exit 0. A bad argument or file: one line on stderr, exit 2.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import os
import resource
import signal
import sys
import time

import firmware_py  # noqa: F401  (MAVLINK20 / MAVLINK_DIALECT before pymavlink is imported)
from firmware_py.flight.modes import Mode

from auv_common.cli import Parser, UsageError, add_version, fail

__all__ = ["main", "build_parser", "MODE_NAMES", "DEFAULT_HOME", "DEFAULT_GCS_URL"]

DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"
DEFAULT_HOME = (38.40, -9.30)      # off Cascais, Portugal: open Atlantic water near CEiiA's test area; at the surface
MODE_NAMES = {name: getattr(Mode, name)          # --mode NAME -> ArduSub number, in the order --help lists them
              for name in ("MANUAL", "STABILIZE", "ALT_HOLD", "AUTO", "GUIDED", "POSHOLD", "SURFACE")}
IDLE_WAIT_S = 0.02                 # lockstep: longest block on the plant socket before the wall-paced tasks run
PLANT_CHECK_HZ = 20.0              # failsafe supervision rate (wall)
REBOOTED_ENV = "AUV_FIRMWARE_REBOOTED"   # set across a MAVLink-commanded reboot (the process starts again)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="auv-firmware", description="Autopilot of the double-hull AUV (guidance, PID/LQR control, "
                "allocation) in a fixed-rate loop, flying a HIL plant over MAVLink and serving a ground station.")
    p.add_argument("--sim", default=None, metavar="URL",
                   help="plant link, a pymavlink connection string (default udpout:127.0.0.1:4560)")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help=f"ground-station link, repeatable (each a MAVLink channel of its own, routed to the others): "
                        f"udpout:/udpin:HOST:PORT, tcpin:HOST:PORT (TCP server), tcp:HOST:PORT (TCP client) or a "
                        f"serial device /dev/ttyX[,BAUD] (default {DEFAULT_GCS_URL})")
    p.add_argument("--gcs-trusted", action="append", default=[], metavar="URL",
                   help="a ground-station link like --gcs, started as trusted (a cable, the local machine): it also "
                        "takes unsigned frames and an unsigned SETUP_SIGNING (repeatable)")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing key: a file of 32 raw bytes or 64 hex digits; signing is on from the "
                          "start (default: the key store's, or none until a SETUP_SIGNING sets one)")
    key.add_argument("--signing-passphrase", metavar="TEXT",
                     help="the signing key as SHA-256 of TEXT (as MAVProxy's 'signing setup TEXT' makes it)")
    p.add_argument("--signing-store", metavar="FILE",
                   help="keep the signing key and clock in FILE (mode 0600) across restarts; a SETUP_SIGNING's key "
                        "is written there (default: the key lives only as long as the process)")
    p.add_argument("--params", metavar="FILE", help="parameter file (TOML: [GROUP] KEY = value)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set one parameter (repeatable; applied after --params)")
    p.add_argument("--param-store", metavar="FILE",
                   help="keep the parameters set at run time in FILE across restarts (read at start, written "
                        "within a second of a change; default: nothing is kept)")
    p.add_argument("--mission-store", metavar="FILE",
                   help="keep the mission in FILE across restarts (read at start, written within a second of an "
                        "upload or clear; default: nothing is kept)")
    p.add_argument("--gains", metavar="FILE", help="gains file (default: the packaged data/gains.toml)")
    p.add_argument("--home", default=None, metavar="LAT,LON",
                   help=f"home position at the surface, degrees (default {DEFAULT_HOME[0]},{DEFAULT_HOME[1]})")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="tick on the plant's ODOMETRY stamps: the plant owns time (default)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false",
                      help="tick on the wall clock at LOOP_RATE (absolute deadlines, sleep then spin)")
    p.add_argument("--rate", type=float, metavar="HZ", help="loop rate, Hz (sets LOOP_RATE; 1..1000)")
    p.add_argument("--controller", choices=("pid", "lqr"), help="controller (sets CTL_TYPE)")
    p.add_argument("--arm", action="store_true", help="arm at start")
    p.add_argument("--mode", metavar="MODE",
                   help="flight mode at start (entered again at the first plant state, so that a hold holds where "
                        "the vehicle is): " + ", ".join(MODE_NAMES) + " or its ArduSub number")
    p.add_argument("--perf", action="store_true",
                   help="print the timing table on any exit (a SIGINT or SIGTERM always prints it)")
    p.add_argument("--perf-json", metavar="FILE",
                   help="write every timing figure, CPU use, RSS growth and link counters as JSON on exit")
    p.add_argument("--cpu", type=int, metavar="N", help="pin the process to CPU N (skipped if not permitted)")
    p.add_argument("--fifo", action="store_true", help="SCHED_FIFO priority 50 (quietly skipped if not permitted)")
    p.add_argument("--duration", type=float, metavar="S", help="stop by itself after S seconds (wall)")
    p.add_argument("--sysid", type=int, default=1, metavar="ID", help="MAVLink system id (default 1)")
    p.add_argument("--check", action="store_true",
                   help="check the command line and the files it names (gains, parameters, stores), then exit: "
                        "0, or 2 with the one-line error; no link is opened")
    add_version(p)
    return p


def _parse_home(text: str | None) -> tuple[float, float]:
    if text is None:
        return DEFAULT_HOME
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        lat, lon = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"--home {text!r}: expected LAT,LON in degrees, e.g. 38.40,-9.30") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise UsageError(f"--home {text!r}: latitude must be in [-90, 90] and longitude in [-180, 180]")
    return lat, lon


def _parse_mode(text: str) -> int:
    key = text.strip().upper()
    if key in MODE_NAMES:
        return MODE_NAMES[key]
    try:
        n = int(key)
    except ValueError:
        n = -1
    if n not in MODE_NAMES.values():
        raise UsageError(f"--mode {text!r}: not one of {', '.join(MODE_NAMES)} or their ArduSub numbers")
    return n


def _param_assignments(items: list[str]) -> list[tuple[str, float]]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        try:
            if not sep or not name:
                raise ValueError
            v = float(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: expected NAME=VALUE with a number") from None
        out.append((name, v))
    return out


class Firmware:
    """Everything wired together; ``run()`` until stopped, then ``shutdown()``."""

    def __init__(self, args):
        # cheap checks first: a bad command line is refused before numpy and pymavlink are imported
        from auv_common.urls import DEFAULT_SIM_URL, LinkOpenError, check_url
        self.args = args
        home = _parse_home(args.home)
        if not 1 <= args.sysid <= 255:
            raise UsageError(f"--sysid {args.sysid}: must be 1..255")
        if args.cpu is not None and args.cpu < 0:
            raise UsageError(f"--cpu {args.cpu}: must be a CPU index >= 0")
        if args.duration is not None and not args.duration > 0.0:
            raise UsageError(f"--duration {args.duration}: must be > 0 s")
        mode = None if args.mode is None else _parse_mode(args.mode)
        assignments = _param_assignments(args.param)
        sim_url = DEFAULT_SIM_URL if args.sim is None else args.sim
        gcs_urls = (args.gcs or ([] if args.gcs_trusted else [DEFAULT_GCS_URL])) + list(args.gcs_trusted)
        try:
            check_url(sim_url, "--sim")
            for url in gcs_urls:
                check_url(url, "--gcs")
        except LinkOpenError as e:
            raise UsageError(str(e)) from None
        if len(set(gcs_urls)) != len(gcs_urls):
            dup = next(u for u in gcs_urls if gcs_urls.count(u) > 1)
            raise UsageError(f"--gcs {dup}: given twice")

        from auv_common.signing import KeyStore, Signing, SigningError, key_from_file, key_from_passphrase
        try:
            key = None
            if args.signing_key is not None:
                key = key_from_file(args.signing_key)
            elif args.signing_passphrase is not None:
                key = key_from_passphrase(args.signing_passphrase)
            if key is not None and not any(key):
                raise SigningError("--signing-key: an all-zero key is no key (it turns signing off)")
            if args.signing_store is not None:
                self.signing = Signing.from_store(KeyStore(args.signing_store), key)
                if key is not None and not self.signing.save():   # the key given wins, and is kept from now on
                    raise SigningError(self.signing.store.last_error)
            else:
                self.signing = Signing(key)
        except SigningError as e:
            raise UsageError(str(e)) from None

        from firmware_py.flight.core import AutopilotCore
        from firmware_py.config.gains import GainsError, load_gains
        from firmware_py.hal.sim import SimLink
        from firmware_py.link.gcs import GcsLink, declare_link_params
        from firmware_py.mission.mission_file import MissionFileError
        from firmware_py.config.param_store import ParamStore, check_store_path
        from firmware_py.config.params import ParamError, build_default_table
        from firmware_py.runtime.perf import Perf
        from firmware_py.config.process_params import declare_process_params
        from firmware_py.flight.topics import Health
        from firmware_py.nav.navigator import Navigator, declare_nav_params

        try:
            gains = load_gains(args.gains)
        except GainsError as e:
            raise UsageError(str(e)) from None
        try:
            params = build_default_table(gains)
            declare_process_params(params)
            declare_link_params(params)          # before the file: it may set FS_GCS_* and MIS_* too
            declare_nav_params(params)           # NAV_* (docs/navigation.md)
            if args.params:
                params.load_toml(args.params)
            for name, v in assignments:
                try:
                    params.set(name, v)
                except ParamError as e:
                    raise UsageError(f"--param: {e}") from None
            if args.rate is not None:
                try:
                    params.set("LOOP_RATE", args.rate)
                except ParamError as e:
                    raise UsageError(f"--rate: {e}") from None
            if args.controller is not None:
                params.set("CTL_TYPE", 0.0 if args.controller == "pid" else 1.0)
            # the store sits between the parameter file and the command line: --param and the shortcuts win
            keep = {name for name, _ in assignments}
            if args.rate is not None:
                keep.add("LOOP_RATE")
            if args.controller is not None:
                keep.add("CTL_TYPE")
            if args.param_store is not None:
                check_store_path(args.param_store)
            if args.mission_store is not None:
                check_store_path(args.mission_store, "--mission-store")
            self.param_store = ParamStore(params, args.param_store, keep=keep)
            self.param_store.load()
        except ParamError as e:
            raise UsageError(str(e)) from None

        self.params = params
        self.core = core = AutopilotCore(params, gains)
        if mode is not None and not core.set_mode(mode):
            raise UsageError(f"--mode {args.mode!r}: mode {mode} cannot be entered at start (AUTO needs a mission)")
        if args.check:
            return                       # --check: every argument was accepted; no link, no loop
        self.health = Health()
        self.lockstep = bool(args.lockstep)
        rate = params.get("LOOP_RATE")
        self.perf = Perf(rate)
        self.wall = time.monotonic
        try:
            self.plant = SimLink(sim_url, core, self.health, self.perf, lockstep=self.lockstep,
                                 timeout_s=params.get("PLANT_TIMEOUT"), rate_hz=rate, sysid=args.sysid)
        except ValueError as e:        # LinkOpenError: the device or port could not be opened
            raise UsageError(str(e)) from None
        try:
            self.gcs = GcsLink(gcs_urls, core, params, self.health, self.perf, home[0], home[1], sysid=args.sysid,
                               param_store=self.param_store, mission_file=args.mission_store, signing=self.signing,
                               trusted=args.gcs_trusted)
        except (OSError, ValueError) as e:     # LinkError names the link already
            self.plant.close()
            text = str(e)
            raise UsageError(text if text.startswith("--gcs") else f"--gcs {' '.join(gcs_urls)}: {text}") from None
        try:
            self.gcs.load_stored_mission()
        except MissionFileError as e:
            self.gcs.close()
            self.plant.close()
            raise UsageError(f"--mission-store {e}") from None
        self.nav = Navigator(params, home[0], home[1])
        self.plant.nav = self.nav
        self.gcs.nav = self.nav
        from firmware_py.nav.failsafe import NavLossFailsafe
        self.nav_failsafe = NavLossFailsafe(self.nav, core, self.health, self._notify)   # docs/navigation.md
        self.plant.notify = self._notify
        self.gcs.on_reboot = self._on_reboot
        self.reboot = False
        self._start_mode = mode
        self.plant.on_first_state = self._first_state
        if args.arm and not os.environ.get(REBOOTED_ENV):
            core.arm(True)              # not after a reboot: a vehicle never arms itself at boot
        self._build_scheduler(rate)
        params.on_change(self._on_param)
        self.stop_reason = None
        self._signing_due = 0.0
        self._t_boot = self.wall()
        self._wall0 = self._wall1 = self._t_boot
        self._usage0 = self._usage1 = 0.0
        self._rss0 = self._rss1 = 0
        self.realtime_applied = {"cpu": None, "fifo": False, "notes": []}

    # --- tasks --------------------------------------------------------------------------------------------
    def _build_scheduler(self, rate: float) -> None:
        from firmware_py.runtime.clock import MonotonicClock
        from firmware_py.runtime.perf import task_clock
        from firmware_py.runtime.scheduler import Scheduler, Task
        period_us = 1e6 / rate
        tasks = (
            Task("control", 0.0, min(2000.0, 0.25 * period_us), self._control),
            Task("gcs_link", self.params.get("LINK_RATE"), 2000.0, self._gcs_update),
            Task("plant_hb", 1.0, 500.0, self.plant.heartbeat, wall=True),
            Task("failsafe", PLANT_CHECK_HZ, 300.0, self._supervise, wall=True),
            Task("perf", 1.0, 1000.0, self._report, wall=True),
        ) + ((Task("storage", 1.0, 20000.0, self._store, wall=True),)
             if self.param_store.path is not None or self.gcs.mission_file is not None
             or self.signing.store is not None else ())
        self.clock = MonotonicClock(spin_s=self.params.get("LOOP_SPIN_US") * 1e-6,
                                    spin_max_s=self.params.get("LOOP_SPIN_MAX_US") * 1e-6, period_s=1.0 / rate)
        # task budgets are checked against the task's own CPU time: in lockstep the reply's sendto wakes the plant,
        # which preempts us inside the call when both share a CPU; its step is not the control task's work
        self.sched = Scheduler(tasks, rate, self.clock, self.perf, timer=task_clock)
        self.plant.on_tick = self.sched.tick
        self.plant.on_reset = self.sched.rebase

    def _control(self, dt_s: float) -> None:
        """Every tick: the core step on the state just received, then the command out at once (ArduSub order)."""
        try:
            if self.health.plant_ok:
                nav = self.nav
                if nav.source:                    # NAV_SOURCE 1: fly on the filter's estimate
                    nav.write_state(self.core.state, self.plant.stamp_us)
                self.core.step(dt_s)
        finally:
            self.plant.send_actuators()

    def _vehicle_time_us(self) -> int:
        if self.lockstep:
            return self.plant.stamp_us
        return int((self.wall() - self._t_boot) * 1e6)

    def _gcs_update(self, dt_s: float) -> None:
        self.gcs.update(self._vehicle_time_us(), self.wall())

    def _supervise(self, dt_s: float) -> None:
        self.plant.check(self.wall())
        self.nav_failsafe.update()

    def _report(self, dt_s: float) -> None:
        if not self.lockstep:
            self.perf.spin_lead_us = self.clock.lead.lead_s * 1e6
        if self.perf.report(self.wall()) > 0:                     # overruns in the window just closed
            self.gcs.statustext(4, self.perf.overrun_text())     # MAV_SEVERITY_WARNING, that window's worst

    def _store(self, dt_s: float) -> None:
        """1 Hz: write the parameter and mission stores if they changed (one write for a burst of changes)."""
        store = self.param_store
        if store.dirty and not store.flush() and store.write_errors == 1:   # the first failure is worth a word
            self._notify(3, store.last_error)                               # MAV_SEVERITY_ERROR
        gcs = self.gcs
        if gcs.mission_dirty:
            had = gcs.mission_error
            if not gcs.flush_mission() and not had:
                self._notify(3, gcs.mission_error)
        signing = self.signing
        if signing.store is not None and self.wall() >= self._signing_due:     # the signing clock, every 30 s
            from auv_common.signing import STORE_EVERY_S
            self._signing_due = self.wall() + STORE_EVERY_S
            had = gcs.signing_error
            if not gcs.save_signing() and not had:          # the last good store stays; signing goes on
                self._notify(3, f"{gcs.signing_error}: the last good store is kept, signing stays on")

    def _first_state(self) -> None:
        """The first plant state: vehicle-paced tasks start from its time (the plant may not start at 0), and
        ``--mode`` is entered once more with the real state (a hold holds where the vehicle is, not at home)."""
        if self.lockstep:
            self.sched.rebase(self.core.state.time_us * 1e-6)
        if self._start_mode is not None and self.core.mode == self._start_mode:
            self.core.set_mode(self._start_mode)

    def _notify(self, severity: int, text: str) -> None:
        print(f"firmware: {text}", file=sys.stderr)
        self.gcs.statustext(severity, text)

    def _on_param(self, name: str, value: float) -> None:
        """Slow path: process parameters that change the loop while it runs."""
        if name == "LOOP_RATE" and not self.lockstep:
            self.sched.set_rate(value)
            self.clock.lead.set_period(1.0 / value)
        elif name == "LOOP_SPIN_US":
            self.clock.lead.set_floor(value * 1e-6)
        elif name == "LOOP_SPIN_MAX_US":
            self.clock.lead.set_max(value * 1e-6, self.sched.period_s)
        elif name == "PLANT_TIMEOUT":
            self.plant.timeout_s = value
        elif name == "LINK_RATE":
            self.sched.set_task_rate("gcs_link", value)

    def _on_reboot(self, reboot: bool) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (after its ACK): stop like on SIGTERM; ``main`` then starts again."""
        self.reboot = reboot
        self.request_stop("reboot" if reboot else "shutdown")

    # --- run ----------------------------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason

    def run(self) -> None:
        from firmware_py.runtime.clock import realtime_setup
        args = self.args
        rt = realtime_setup(cpu=args.cpu, fifo=args.fifo)
        for note in rt["notes"]:
            if args.cpu is not None and "cpu" in note:
                print(f"firmware: {note}", file=sys.stderr)       # an explicit --cpu that failed is worth a line
        self.realtime_applied = rt
        plant, sched, wall = self.plant, self.sched, self.wall
        end = math.inf if args.duration is None else wall() + args.duration
        plant.heartbeat()                     # udpout: our first datagram tells the plant where we are
        # start-up garbage is frozen out of the collector; from here on the loop creates no cycles
        gc.collect()
        gc.freeze()
        gc.disable()
        self.perf.gc_hook_install()
        self._usage0 = _cpu_s()
        self._rss0 = _rss_kib()
        self._wall0 = wall()
        sched.start(wall_s=self._wall0)
        self.perf.report(self._wall0)
        if self.lockstep:
            while self.stop_reason is None:
                plant.poll(IDLE_WAIT_S)
                now = wall()
                sched.idle(now)
                if now >= end:
                    self.request_stop("duration")
        else:
            while self.stop_reason is None:
                sched.wait_next()
                plant.poll(0.0)               # drain: the latest state is in core.state
                t = sched.tick_t
                sched.tick(t - sched.t0, sched.tick_dt, t)
                if t >= end:
                    self.request_stop("duration")

    def shutdown(self) -> None:
        """Thrust to zero, a last STATUSTEXT, close the links."""
        self._wall1 = self.wall()
        self._usage1 = _cpu_s()
        self._rss1 = _rss_kib()
        self.perf.gc_hook_remove()
        try:
            self.core.arm(False)
            self.plant.send_zero()
        except OSError:
            pass
        if not self.param_store.flush():
            print(f"auv-firmware: error: {self.param_store.last_error}", file=sys.stderr)
        if not self.gcs.flush_mission():
            print(f"auv-firmware: error: {self.gcs.mission_error}", file=sys.stderr)
        if not self.gcs.save_signing():
            print(f"auv-firmware: error: {self.gcs.signing_error}", file=sys.stderr)
        try:
            self.gcs.statustext(5, f"firmware stopping ({self.stop_reason})")   # MAV_SEVERITY_NOTICE
        except OSError:
            pass
        self.gcs.close()
        self.plant.close()


    def _spin_report(self) -> dict:
        """The wall-clock loop's spin lead (``clock.SpinLead``): floor, cap, the lead at the end and its largest."""
        lead = self.clock.lead
        return {"adaptive": lead.adaptive, "floor_us": lead.floor_s * 1e6, "cap_us": lead.cap_s * 1e6,
                "lead_us": lead.lead_s * 1e6, "lead_max_us": lead.lead_max_s * 1e6,
                "sleep_overshoot_p99_us": lead.q_s * 1e6}

    def report(self) -> dict:
        """Every figure of the run (``--perf-json``): timing, CPU, memory, link counters."""
        d = self.perf.as_dict()
        wall_s = self._wall1 - self._wall0
        cpu_s = self._usage1 - self._usage0
        h = self.health
        d.update({
            "mode": "lockstep" if self.lockstep else "realtime",
            "wall_s": wall_s, "cpu_s": cpu_s, "cpu_percent": 100.0 * cpu_s / wall_s if wall_s > 0 else 0.0,
            "rss_start_kib": self._rss0, "rss_end_kib": self._rss1, "rss_growth_kib": self._rss1 - self._rss0,
            "t0_wall_s": self.sched.t0, "period_s": self.sched.period_s,
            "tick_log": self.perf.tick_log(),
            "realtime_setup": self.realtime_applied,
            "spin": self._spin_report(),
            "plant": {"rx": h.plant_rx, "bad": h.plant_bad, "dup": h.plant_dup, "back": h.plant_back,
                      "timeouts": h.plant_timeouts, **self.plant.counters},
            "gcs": {"tx_msgs": self.gcs.tx_msgs(), **self.gcs.stats.as_dict()},
            "gcs_links": [{"url": ch.url, "tx_msgs": ch.mav.total_packets_sent, "peers": ch.transport.peers(),
                           **ch.stats.as_dict()} for ch in self.gcs.channels],
            "signing": self.signing.counters(),
            "stop_reason": self.stop_reason,
        })
        return d


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _rss_kib() -> int:
    """Resident set size, KiB (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    except (OSError, ValueError, IndexError):
        return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        fw = Firmware(args)
    except UsageError as e:
        return fail("auv-firmware", e)
    except KeyboardInterrupt:
        return 0
    if args.check:
        return 0

    def on_signal(signum, frame):
        fw.request_stop(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        fw.run()
    finally:
        fw.shutdown()
        if args.perf or fw.stop_reason in ("SIGINT", "SIGTERM"):
            print(fw.perf.table(), flush=True)
        if args.perf_json:
            try:
                with open(args.perf_json, "w") as f:
                    json.dump(fw.report(), f, indent=1)
            except OSError as e:
                print(f"auv-firmware: error: --perf-json {args.perf_json}: {e.strerror}", file=sys.stderr)
                return 2
    print(f"firmware: stopped ({fw.stop_reason}): {fw.perf.ticks} ticks, plant rx {fw.health.plant_rx}, "
          f"dup {fw.health.plant_dup}, bad {fw.health.plant_bad}, timeouts {fw.health.plant_timeouts}",
          file=sys.stderr, flush=True)
    if fw.reboot:
        try:
            _reboot(argv)                   # does not return
        except OSError as e:
            print(f"auv-firmware: error: reboot: cannot start again: {e.strerror or e}", file=sys.stderr)
            return 1
    return 0


def _reboot(argv: list[str] | None) -> None:
    """Start again in this process (same PID, same arguments), like a board reset: the parameter and mission
    stores are read again (without them the values and the mission are gone), and ``--arm`` is not applied
    (``REBOOTED_ENV``)."""
    args = sys.argv[1:] if argv is None else list(argv)
    os.environ[REBOOTED_ENV] = "1"
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, [sys.executable, "-m", "firmware_py", *args])


if __name__ == "__main__":
    sys.exit(main())
