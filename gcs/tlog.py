"""Telemetry logging: the standard .tlog and a CSV of the main state.

- ``TlogWriter``: every MAVLink frame as MAVProxy and pymavlink write it: an 8-byte big-endian wall-clock
  timestamp in microseconds, then the raw frame (``mavlogdump.py`` and ``mavutil.mavlink_connection(path)``
  read it back). Both directions are logged, as MAVProxy does, so a log also shows the mission that was sent.
  Writes are buffered and flushed every ``flush_period_s`` and on ``close()``.
- ``StateCsv``: one row per LOCAL_POSITION_NED with the latest attitude, thrusts, waypoint and mode.
- ``Recorder``: both behind one ``on_message(msg)`` sink; ``close()`` is what SIGINT/SIGTERM handlers reach.
- ``read_tlog(path)``: the messages of a .tlog, in order, with ``msg._timestamp`` (wall clock, s).
"""
from __future__ import annotations

import csv
import math
import struct
import time
from pathlib import Path

from pymavlink import mavutil

__all__ = ["TlogWriter", "StateCsv", "Recorder", "read_tlog", "vehicle_time_ms", "CSV_COLUMNS"]

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append MAVLink frames to a .tlog; ``write(msg)`` takes a pymavlink message (or raw frame bytes)."""

    def __init__(self, path: str | Path, flush_period_s: float = 0.2):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._flush_period_s = flush_period_s
        self._next_flush = time.monotonic() + flush_period_s
        self.frames = 0

    def write(self, msg, wall_s: float | None = None) -> None:
        if self._f is None:
            return
        buf = msg if isinstance(msg, (bytes, bytearray)) else msg.get_msgbuf()
        usec = int((time.time() if wall_s is None else wall_s) * 1e6) & ~3   # as pymavlink's own logger stamps
        self._f.write(_STAMP.pack(usec) + bytes(buf))
        self.frames += 1
        now = time.monotonic()
        if now >= self._next_flush:
            self._f.flush()
            self._next_flush = now + self._flush_period_s

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None


CSV_COLUMNS = ("time_s", "x_m", "y_m", "z_m", "vn_m_s", "ve_m_s", "vd_m_s", "roll_deg", "pitch_deg", "yaw_deg",
               "thrust0_n", "thrust1_n", "thrust2_n", "thrust3_n", "wp_seq", "custom_mode", "armed")


def vehicle_time_ms(msg) -> int | None:
    """The vehicle-time stamp a message carries (time_boot_ms, or time_usec / 1000), or None."""
    t = getattr(msg, "time_boot_ms", None)
    if t is not None:
        return int(t)
    t = getattr(msg, "time_usec", None)
    if t is not None and msg.get_type() in ("ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW", "ODOMETRY"):
        return int(t) // 1000
    return None


class StateCsv:
    """The main state as CSV: a row per LOCAL_POSITION_NED, vehicle time in seconds."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = open(self.path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(CSV_COLUMNS)
        self._att = (math.nan, math.nan, math.nan)
        self._thrust = (math.nan,) * 4
        self._seq = -1
        self._mode = -1
        self._armed = 0
        self.rows = 0

    def on_message(self, msg) -> None:
        if self._f is None:
            return
        t = msg.get_type()
        if t == "ATTITUDE":
            self._att = (math.degrees(msg.roll), math.degrees(msg.pitch), math.degrees(msg.yaw))
        elif t == "ACTUATOR_OUTPUT_STATUS":
            self._thrust = tuple(msg.actuator[:4])
        elif t == "MISSION_CURRENT":
            self._seq = msg.seq
        elif t == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
            self._mode = msg.custom_mode
            self._armed = 1 if msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED else 0
        elif t == "LOCAL_POSITION_NED":
            self._w.writerow([f"{msg.time_boot_ms / 1000.0:.3f}", f"{msg.x:.4f}", f"{msg.y:.4f}", f"{msg.z:.4f}",
                              f"{msg.vx:.4f}", f"{msg.vy:.4f}", f"{msg.vz:.4f}",
                              *(f"{a:.3f}" for a in self._att), *(f"{f:.2f}" for f in self._thrust),
                              self._seq, self._mode, self._armed])
            self.rows += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None


class Recorder:
    """The tlog (every frame, both directions) and the CSV behind one sink."""

    def __init__(self, tlog_path: str | Path | None = None, csv_path: str | Path | None = None,
                 flush_period_s: float = 0.2):
        self.tlog = TlogWriter(tlog_path, flush_period_s) if tlog_path else None
        self.csv = StateCsv(csv_path) if csv_path else None

    def on_message(self, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(msg)
        if self.csv is not None:
            self.csv.on_message(msg)

    def on_sent(self, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(msg)

    def close(self) -> None:
        for part in (self.tlog, self.csv):
            if part is not None:
                part.close()


def read_tlog(path: str | Path):
    """Yield the messages of a .tlog in file order (``BAD_DATA`` skipped)."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"{path}: no such file")
    mlog = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        while True:
            m = mlog.recv_msg()
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            yield m
    finally:
        mlog.close()
