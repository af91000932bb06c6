"""The sensor messages the navigator takes, decoded from checked MAVLink payloads (``hal.mavframe.Framer``).

- HIL_SENSOR (107): IMU every message; the magnetometer when ``fields_updated`` bits 6-8 are set, the absolute
  pressure with bit 9 (PX4's simulator convention)
- HIL_GPS (113): fix type, lat/lon (degE7), alt (mm), eph, speed, course
- VISION_SPEED_ESTIMATE (103): the DVL's body-frame velocity over ground, ``covariance[0]`` its variance
  (NaN: unknown), as the BlueOS Water Linked driver sends it

``dispatch(msg_id, payload, nav)`` returns True when the message was one of these. Non-finite values are
counted in ``BAD`` and dropped. Payloads are the framer's zero-padded buffer, so trimmed MAVLink 2 payloads
decode.
"""
from __future__ import annotations

import struct

import firmware_py  # noqa: F401  (MAVLINK20 before pymavlink)
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["dispatch", "HIL_SENSOR", "HIL_GPS", "VISION_SPEED", "SENSOR_IDS", "BAD"]

HIL_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
HIL_GPS = mavlink.MAVLINK_MSG_ID_HIL_GPS
VISION_SPEED = mavlink.MAVLINK_MSG_ID_VISION_SPEED_ESTIMATE
SENSOR_IDS = (HIL_SENSOR, HIL_GPS, VISION_SPEED)
_SENSOR = struct.Struct("<Q13fI")
_GPS = struct.Struct("<QiiiHHHhhhHB")
_VSE = struct.Struct("<Qffff")
_MAG = 0x1C0
_PRESS = 0x200
BAD = [0]            # non-finite sensor messages dropped (a one-element list: a counter without a global)


def dispatch(msg_id: int, pl, nav) -> bool:
    if msg_id == HIL_SENSOR:
        (t, ax, ay, az, gx, gy, gz, mx, my, mz, p, _dp, _alt, _temp, fields) = _SENSOR.unpack_from(pl, 0)
        s = ax + ay + az + gx + gy + gz
        if s - s != 0.0:
            BAD[0] += 1
            return True
        if not nav.on_imu(t, ax, ay, az, gx, gy, gz):      # predicted to t first, then the updates at t
            return True
        if fields & _MAG:
            s = mx + my + mz
            if s - s == 0.0:
                nav.on_mag(t, mx, my, mz)
        if fields & _PRESS and p - p == 0.0:
            nav.on_pressure(t, p)
        return True
    if msg_id == HIL_GPS:
        (t, lat, lon, alt, eph, _epv, vel, _vn, _ve, _vd, cog, fix) = _GPS.unpack_from(pl, 0)
        nav.on_gps(t, fix, lat, lon, alt, eph, vel, cog)
        return True
    if msg_id == VISION_SPEED:
        t, u, v, w, var = _VSE.unpack_from(pl, 0)
        s = u + v + w
        if s - s != 0.0:
            BAD[0] += 1
            return True
        nav.on_dvl(t, u, v, w, var)
        return True
    return False
