"""Lockstep exchange rate of the HIL server against a minimal pymavlink peer.

- ``lockstep_exchanges_per_s(seconds)`` starts ``python -m sitl`` as a child process at speedup 0 and
  plays the autopilot from this process: every ODOMETRY is decoded by pymavlink and answered with a
  pymavlink-encoded HIL_ACTUATOR_CONTROLS echoing its ``time_usec``. It counts the exchanges per second
  of wall time after a warm-up, then stops the child by its PID.
- Both processes are pinned to the same CPU when permitted: a lockstep pair spends most of its time
  waking the other side, and a same-CPU wake-up is far cheaper than a cross-CPU one.

``python -m sitl.hil_bench [SECONDS]`` prints ``{"lockstep_exchanges_per_s": ...}``.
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


def lockstep_exchanges_per_s(seconds: float = 2.0, warmup_s: float = 0.3, pin: bool = True) -> float:
    """Lockstep exchanges (ODOMETRY out, HIL_ACTUATOR_CONTROLS back, one control step) per wall second.

    Parameters
    ----------
    seconds : measuring time, s (after the warm-up)
    warmup_s : exchanges not counted at the start, s
    pin : pin the server and this process to one CPU when permitted

    Returns
    -------
    float, exchanges per second.
    """
    port = _free_udp_port()
    cpu = _pick_cpu() if pin else None
    args = [sys.executable, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{port}", "--speedup", "0", "--quiet"]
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
            if t_start is None and count == 0 and now > deadline:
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
    argv = sys.argv[1:] if argv is None else argv
    try:
        seconds = float(argv[0]) if argv else 2.0
    except ValueError:
        print(f"sitl.hil_bench: error: seconds {argv[0]!r} is not a number", file=sys.stderr)
        return 2
    print(json.dumps({"lockstep_exchanges_per_s": round(lockstep_exchanges_per_s(seconds), 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
