"""MAVLink 2 framing for the telemetry streams without pymavlink's per-message objects.

- ``FastSender.send(cls, *fields)`` frames one message of pymavlink class ``cls`` (fields in the order of its
  ``*_send`` method, i.e. ``cls.fieldnames``) and writes it through the connection, with the link's sequence
  number, system and component ids: byte for byte what ``mav.<name>_send(...)`` writes (a test checks it)
- the per-class work (wire order, array flattening, struct, CRC extra) is done once, at first use

pymavlink builds a message object, a header object and several byte strings per message (about 30-60 us); this
path packs one struct for the payload and one for the header (about 5-10 us). When the link signs
(``mav.signing.sign_outgoing``), the frame is signed as pymavlink signs it, on the same timestamp counter.
"""
from __future__ import annotations

import struct
from hashlib import sha256 as _sha256

from pymavlink.dialects.v20 import common as mavlink

try:
    from fastcrc.crc16 import mcrf4xx as _crc
except ImportError:            # pragma: no cover - fastcrc is a dependency
    _crc = None

__all__ = ["FastSender", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "NAV_CONTROLLER_OUTPUT",
           "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "NAMED_VALUE_FLOAT", "SYS_STATUS", "SYSTEM_TIME", "HEARTBEAT",
           "ESTIMATOR_STATUS", "SIM_STATE", "SCALED_IMU", "SCALED_PRESSURE", "GPS_RAW_INT"]

_HEADER = struct.Struct("<BBBBBBBHB")
_SIGN_HEAD = struct.Struct("<BQ")          # link id, timestamp (the first 6 of its 8 bytes are sent)
_CRC = struct.Struct("<H")


def _crc_slow(data: bytes, crc: int = 0xFFFF) -> int:      # pragma: no cover - used only without fastcrc
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


class _Layout:
    __slots__ = ("struct", "order", "arrays", "crc_extra", "msg_id")

    def __init__(self, cls):
        types = dict(zip(cls.fieldnames, cls.fieldtypes))
        self.order = [cls.fieldnames.index(n) for n in cls.ordered_fieldnames]
        self.arrays = [n if types[f] != "char" else 0 for f, n in zip(cls.ordered_fieldnames, cls.array_lengths)]
        self.struct = cls.unpacker
        self.crc_extra = bytes((cls.crc_extra,))
        self.msg_id = cls.id


class FastSender:
    """Frames and writes MAVLink 2 messages for one pymavlink connection (shares its ``mav.seq``)."""

    def __init__(self, conn):
        self.conn = conn
        self.mav = conn.mav
        self._layouts: dict[type, _Layout] = {}
        self._crc = _crc or _crc_slow
        self._key = None
        self._key_hash = None

    def pack(self, cls, *fields) -> bytes:
        lay = self._layouts.get(cls)
        if lay is None:
            lay = self._layouts[cls] = _Layout(cls)
        wire = []
        for i, n in zip(lay.order, lay.arrays):
            if n:
                wire.extend(fields[i])
            else:
                wire.append(fields[i])
        payload = lay.struct.pack(*wire)
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:       # MAVLink 2 trims trailing zero bytes
            plen -= 1
        mav = self.mav
        mid = lay.msg_id
        signing = mav.signing
        signed = signing.sign_outgoing
        head = _HEADER.pack(253, plen, 1 if signed else 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            mid & 0xFFFF, mid >> 16)
        body = head + payload[:plen]
        crc = self._crc(body[1:] + lay.crc_extra, 0xFFFF)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        if not signed:
            return body + _CRC.pack(crc)
        # MAVLink 2 signing, as pymavlink's sign_packet: link id, 48-bit timestamp, 48-bit SHA-256 signature
        frame = body + _CRC.pack(crc) + _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
        signing.timestamp += 1
        key = signing.secret_key
        if key is not self._key:                 # SHA-256 of the key prefix once per key, copied per frame
            self._key = key
            self._key_hash = _sha256(key)
        h = self._key_hash.copy()
        h.update(frame)
        return frame + h.digest()[:6]

    def send(self, cls, *fields) -> None:
        buf = self.pack(cls, *fields)
        self.mav.total_bytes_sent += len(buf)
        self.conn.write(buf)


# the classes the telemetry uses, for callers that want the names
ATTITUDE = mavlink.MAVLink_attitude_message
LOCAL_POSITION_NED = mavlink.MAVLink_local_position_ned_message
GLOBAL_POSITION_INT = mavlink.MAVLink_global_position_int_message
VFR_HUD = mavlink.MAVLink_vfr_hud_message
NAV_CONTROLLER_OUTPUT = mavlink.MAVLink_nav_controller_output_message
SERVO_OUTPUT_RAW = mavlink.MAVLink_servo_output_raw_message
ACTUATOR_OUTPUT_STATUS = mavlink.MAVLink_actuator_output_status_message
NAMED_VALUE_FLOAT = mavlink.MAVLink_named_value_float_message
SYS_STATUS = mavlink.MAVLink_sys_status_message
SYSTEM_TIME = mavlink.MAVLink_system_time_message
HEARTBEAT = mavlink.MAVLink_heartbeat_message
ESTIMATOR_STATUS = mavlink.MAVLink_estimator_status_message
SIM_STATE = mavlink.MAVLink_sim_state_message
SCALED_IMU = mavlink.MAVLink_scaled_imu_message
SCALED_PRESSURE = mavlink.MAVLink_scaled_pressure_message
GPS_RAW_INT = mavlink.MAVLink_gps_raw_int_message
