"""Lockstep exchange rate of the HIL server against a minimal pymavlink peer.

- ``lockstep_exchanges_per_s(seconds)`` starts ``python -m sitl`` as a child process at speedup 0 and
  plays the autopilot from this process: every ODOMETRY is decoded by pymavlink and answered with a
  pymavlink-encoded HIL_ACTUATOR_CONTROLS echoing its ``time_usec``. It counts the exchanges per second
  of wall time after a warm-up, then stops the child by its PID.
- Both processes are pinned to the same CPU when permitted: a lockstep pair spends most of its time
  waking the other side, and a same-CPU wake-up is far cheaper than a cross-CPU one.

``python -m sitl.hil_bench [SECONDS] [--rate HZ] [--no-pin]`` prints ``{"lockstep_exchanges_per_s": ...}``.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import sitl  # noqa: F401  (MAVLink 2, common dialect)
from pymavlink.dialects.v20 import common as mavlink

from auv_common.cli import Parser, fail, parse

__all__ = ["lockstep_exchanges_per_s"]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pick_cpu() -> int | None:
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    return cpus[-1] if cpus else None


def lockstep_exchanges_per_s(seconds: float = 2.0, warmup_s: float = 0.3, pin: bool = True,
                             rate_hz: float = 50.0) -> float:
    """Lockstep exchanges (ODOMETRY out, HIL_ACTUATOR_CONTROLS back, one control step) per wall second.

    Parameters
    ----------
    seconds : measuring time, s (after the warm-up)
    warmup_s : exchanges not counted at the start, s
    pin : pin the server and this process to one CPU when permitted
    rate_hz : the server's control rate; each exchange integrates one period (50 Hz: 4 RK4 steps of 5 ms,
        200 Hz and above: one step), so the figure includes the model's cost

    Returns
    -------
    float, exchanges per second.
    """
    port = _free_udp_port()
    cpu = _pick_cpu() if pin else None
    args = [sys.executable, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{port}", "--speedup", "0", "--quiet",
            "--rate", f"{rate_hz:g}"]
    if cpu is not None:
        args += ["--cpu", str(cpu)]
    old_affinity = None
    if cpu is not None:
        try:
            old_affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cpu})
        except OSError:
            old_affinity = None
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.settimeout(0.1)
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        rx = mavlink.MAVLink(None)
        server = ("127.0.0.1", port)
        hello = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC,
                                                  0, 0, mavlink.MAV_STATE_ACTIVE, 3)
        controls = [0.2, 0.2, 0.0, 0.0] + [0.0] * 12
        armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        deadline = time.monotonic() + 10.0
        count = 0
        t_start = t_end = None
        while True:
            now = time.monotonic()
            if count == 0 and (now > deadline or proc.poll() is not None):
                err = proc.stderr.read1(4096).decode(errors="replace") if proc.poll() is not None else ""
                raise RuntimeError(f"the HIL server did not answer on udp port {port}: {err.strip()}")
            if t_end is not None and now >= t_end:
                break
            try:
                data, addr = sock.recvfrom(4096)
            except socket.timeout:
                if count == 0:
                    sock.sendto(hello.pack(mav), server)       # the server learns us from a valid frame
                continue
            msgs = rx.parse_buffer(data)
            for msg in msgs or ():
                if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_ODOMETRY:
                    continue
                reply = mav.hil_actuator_controls_encode(msg.time_usec, controls, armed,
                                                         mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)
                sock.sendto(reply.pack(mav), addr)
                mav.seq = (mav.seq + 1) & 0xFF
                count += 1
                if t_start is None and count == 1:
                    t_warm = time.monotonic() + warmup_s
                    t_start = -1.0
                if t_start == -1.0 and time.monotonic() >= t_warm:
                    t_start, count_start = time.monotonic(), count
                    t_end = t_start + seconds
        return (count - count_start) / (time.monotonic() - t_start)
    finally:
        sock.close()
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGINT)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(5)
        proc.stderr.close()
        if old_affinity is not None:
            try:
                os.sched_setaffinity(0, old_affinity)
            except OSError:
                pass


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = Parser(prog="python -m sitl.hil_bench", description="Lockstep exchanges per second against a "
                "minimal pymavlink peer (prints JSON).")
    p.add_argument("seconds", nargs="?", type=float, default=2.0, help="measuring time, s (default 2)")
    p.add_argument("--rate", type=float, default=50.0, help="server control rate, Hz (default 50)")
    p.add_argument("--no-pin", action="store_true", help="do not pin both processes to one CPU")
    args = parse(p, argv)
    if not args.seconds > 0.0:
        raise SystemExit(fail(p.prog, f"seconds {args.seconds:g}: must be positive"))
    try:
        rate = lockstep_exchanges_per_s(args.seconds, pin=not args.no_pin, rate_hz=args.rate)
    except RuntimeError as e:
        print(f"sitl.hil_bench: error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"lockstep_exchanges_per_s": round(rate, 1), "rate_hz": args.rate,
                      "pinned": not args.no_pin}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
