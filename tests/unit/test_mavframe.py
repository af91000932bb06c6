"""MAVLink framing of the HIL hot path against pymavlink's own encoder and decoder."""
from __future__ import annotations

import math
import os
import struct

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

import pytest  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from auv_common.mavframe import PAYLOAD_OFFSET, Framer, FrameWriter  # noqa: E402

NAN21 = [math.nan] * 21


class _Sink:
    def __init__(self):
        self.frames = []

    def write(self, b):
        self.frames.append(bytes(b))


def pym(sysid=1, compid=158):
    sink = _Sink()
    return mavlink.MAVLink(sink, sysid, compid), sink


def odometry_frame(mav, sink, t_us=123_456, x=1.5, **kw):
    msg = mavlink.MAVLink_odometry_message(t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                           x, -2.25, 3.0, [1.0, 0.0, 0.0, 0.0], 0.5, 0.0, 0.0, 0.0, 0.0, 0.0,
                                           NAN21, NAN21, 0, mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
    for k, v in kw.items():
        setattr(msg, k, v)
    mav.send(msg)
    return sink.frames[-1]


def test_framer_reads_pymavlink_frames_with_zero_padding():
    mav, sink = pym()
    frame = odometry_frame(mav, sink, t_us=5_000_000, x=7.0)
    fr = Framer()
    fr.feed(frame)
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    t_us, x, y, z = struct.unpack_from("<Qfff", fr.payload, 0)
    assert (t_us, x, y, z) == (5_000_000, 7.0, -2.25, 3.0)
    assert (fr.sysid, fr.compid) == (1, 158)
    assert fr.next() == -1
    # a trimmed payload (MAVLink 2 drops trailing zero bytes): the last three ODOMETRY fields zero
    trimmed = odometry_frame(mav, sink, estimator_type=0, quality=0)
    full = mavlink.MAVLink_odometry_message.unpacker.size
    assert trimmed[1] == full - 3                                      # pymavlink trimmed it
    fr.payload[:] = b"\xff" * len(fr.payload)
    fr.feed(trimmed)
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.length == full - 3
    assert bytes(fr.payload[full - 3:full]) == bytes(3)                # padded back with zeros
    assert fr.payload[full - 4] == mavlink.MAV_FRAME_BODY_FRD
    assert fr.frames == 2 and fr.bad == 0


def test_framer_counts_and_skips_junk_bad_crc_and_keeps_going():
    mav, sink = pym()
    good = odometry_frame(mav, sink)
    bad = bytearray(good)
    bad[20] ^= 0xFF                               # payload corrupted: CRC fails
    flags = bytearray(good)
    flags[2] = 0x80                               # an undefined incompat flag: no frame starts here
    fr = Framer()
    fr.feed(b"hello world" + bytes(bad) + bytes(flags) + good + b"\x00\x01")
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    # one count per event: the junk run, the bad CRC (the frame skipped whole), the bad header (skipped to
    # the next start byte, which is the good frame's)
    assert (fr.garbage, fr.crc, fr.unknown) == (2, 1, 0)
    assert fr.next() == -1
    assert fr.garbage == 3                        # the trailing junk run
    fr.discard_partial()                          # the datagram ended: nothing more is counted
    assert fr.fill == 0 and fr.bad == 4
    assert fr.frames == 1


def test_a_frame_cut_short_at_the_end_of_a_datagram_is_one_garbage():
    mav, sink = pym()
    good = odometry_frame(mav, sink)
    fr = Framer()
    fr.feed(good[:30])
    assert fr.next() == -1
    fr.discard_partial()
    assert fr.garbage == 1
    fr.feed(good)                                 # the next datagram starts clean
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.garbage == 1


def test_a_shorter_payload_after_a_longer_one_is_zero_padded():
    mav, sink = pym()
    fr = Framer()
    fr.feed(odometry_frame(mav, sink, x=1.0))     # quality 100 is the last byte: the full length
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    full = fr.length
    fr.feed(odometry_frame(mav, sink, estimator_type=0, quality=0))
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.length == full - 3
    assert bytes(fr.payload[full - 3:]) == bytes(len(fr.payload) - full + 3)
    hb = mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
    mav.send(hb)
    fr.feed(sink.frames[-1])                      # a 9-byte payload after a 230-byte one
    assert fr.next() == mavlink.MAVLINK_MSG_ID_HEARTBEAT
    assert bytes(fr.payload[fr.length:]) == bytes(len(fr.payload) - fr.length)


def test_room_and_commit_read_straight_into_the_buffer():
    mav, sink = pym()
    frames = [odometry_frame(mav, sink, t_us=i) for i in range(3)]
    fr = Framer()
    room = fr.room()
    data = b"".join(frames)
    room[:len(data)] = data
    fr.commit(len(data))
    got = []
    while fr.next() >= 0:
        got.append(struct.unpack_from("<Q", fr.payload, 0)[0])
    assert got == [0, 1, 2]
    assert len(fr.room()) == len(fr.buf)          # everything consumed: the whole buffer is free again


def test_framer_streams_frames_split_anywhere():
    mav, sink = pym()
    frames = b"".join(odometry_frame(mav, sink, t_us=i) for i in range(5))
    fr = Framer(capacity=600)
    got = []
    for i in range(0, len(frames), 7):            # a serial port delivering 7 bytes at a time
        fr.feed(frames[i:i + 7])
        while fr.next() >= 0:
            got.append(struct.unpack_from("<Q", fr.payload, 0)[0])
    assert got == [0, 1, 2, 3, 4]
    assert fr.bad == 0


def test_a_long_pending_tail_moves_to_the_front_intact():
    # one junk byte consumed, then most of a frame pending: the tail overlaps the place it moves to
    mav, sink = pym()
    frames = [odometry_frame(mav, sink, t_us=1000 + i, x=float(i)) for i in range(3)]
    stream = b"\x00" + b"".join(frames)
    fr = Framer(capacity=600)
    got = []
    pos = 0
    for cut in (200, 400, len(stream)):
        fr.feed(stream[pos:cut])
        pos = cut
        while fr.next() >= 0:
            got.append(struct.unpack_from("<Qf", fr.payload, 0))
    assert got == [(1000, 0.0), (1001, 1.0), (1002, 2.0)]
    assert (fr.garbage, fr.crc) == (1, 0)


def test_framer_unknown_id_and_signed_frames():
    mav, sink = pym()
    good = odometry_frame(mav, sink)
    unknown = bytearray(good)
    unknown[7] = 0xFF
    unknown[8] = 0xFF                             # msg id 0xFFxxxx: not in the dialect
    fr = Framer()
    fr.feed(bytes(unknown) + good)
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.unknown == 1
    # a signed frame: incompat bit 0 and 13 signature bytes after the CRC are skipped over
    signed = bytearray(good)
    signed[2] = 1
    crc = mavlink.x25crc(signed[1:-2])
    crc.accumulate(bytes([mavlink.MAVLink_odometry_message.crc_extra]))
    signed[-2:] = struct.pack("<H", crc.crc)
    fr.feed(bytes(signed) + bytes(13) + good)
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.next() == mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert fr.next() == -1


def test_frame_writer_builds_what_pymavlink_decodes():
    w = FrameWriter(mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, sysid=1, compid=1)
    struct.pack_into("<QQffff", w.frame, PAYLOAD_OFFSET, 40_000, 1, 0.5, -1.0, 0.25, 1.0)
    w.frame[PAYLOAD_OFFSET + 80] = 129
    frame = bytes(w.seal(7))
    rx = mavlink.MAVLink(None, 2, 2)
    msg = rx.decode(bytearray(frame))
    assert msg.get_type() == "HIL_ACTUATOR_CONTROLS"
    assert msg.time_usec == 40_000 and msg.flags == 1 and msg.mode == 129
    assert msg.controls[:4] == pytest.approx([0.5, -1.0, 0.25, 1.0])
    assert msg.controls[4:] == [0.0] * 12
    assert msg.get_seq() == 7 and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1
    # the writer reuses its buffer; our own framer accepts it too
    fr = Framer()
    fr.feed(frame)
    assert fr.next() == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
