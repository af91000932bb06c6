"""MAVLink 2 framing for the hot HIL messages, without pymavlink's per-message objects.

One framer for both ends of the HIL link: the autopilot's ``hal.sim.SimLink`` and the plant's
``sitl.hil.HilServer`` check and build their frames here.

- ``Framer``         bytes in (datagrams or a serial stream), checked frames out: start byte, length, CRC with
                     the message's CRC_EXTRA (fastcrc, the CRC pymavlink itself uses), optional signature skipped
                     over; junk, bad CRCs and unknown ids counted and dropped. The payload of the current frame
                     is copied into a preallocated, zero-padded buffer (MAVLink 2 trims trailing zero bytes).
- ``FrameWriter``    one preallocated frame per message id: fill the payload in place, ``seal(seq)`` adds the CRC.

Wire format: https://mavlink.io/en/guide/serialization.html (v2: 0xFD, len, incompat, compat, seq, sysid, compid,
msgid[3], payload, crc[2], signature[13] if incompat bit 0). Field order on the wire and CRC_EXTRA come from
pymavlink's generated common dialect, so frames are exactly what pymavlink would build.

Bad input is counted once per event, as the MAVLink reference parsers do: a run of bytes that starts no frame
(or a v2 header with undefined incompat flags) is one ``garbage`` and is skipped up to the next start byte; a
frame whose CRC does not match is one ``crc`` and is skipped whole; a frame of an unknown id is one ``unknown``
and is skipped whole (its CRC cannot be checked without its CRC_EXTRA).
"""
from __future__ import annotations


import auv_common  # noqa: F401  (MAVLINK20 / MAVLINK_DIALECT before pymavlink is imported)
from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["Framer", "FrameWriter", "CRC_EXTRA", "MAX_PAYLOAD", "PAYLOAD_OFFSET"]

STX_V2 = 0xFD
STX_V1 = 0xFE
HDR_V2 = 10
PAYLOAD_OFFSET = HDR_V2              # where a v2 payload starts in a frame
HDR_V1 = 6
SIGNATURE_LEN = 13
MAX_PAYLOAD = 255
CRC_EXTRA = {msg_id: cls.crc_extra for msg_id, cls in mavlink.mavlink_map.items()}
_EXTRA_BYTE = tuple(bytes((b,)) for b in range(256))      # one-byte CRC tails, made once
_mcrf4xx = crc16.mcrf4xx
_ZEROS = bytes(MAX_PAYLOAD)
_MIN_ROOM = 2048                 # free bytes a read straight into the buffer needs (more than any frame)


def _next_start(buf: bytearray, i: int, end: int) -> int:
    """Index of the next MAVLink start byte (0xFD or 0xFE) in ``buf[i:end]``, or ``end``."""
    j2 = buf.find(b"\xfd", i, end)
    j1 = buf.find(b"\xfe", i, end)
    if j1 < 0:
        return j2 if j2 >= 0 else end
    return j1 if j2 < 0 or j1 < j2 else j2


class Framer:
    """Checked MAVLink frames from a byte stream.

    Usage::

        fr = Framer()
        fr.feed(datagram)                      # or: n = sock.recv_into(fr.room()); fr.commit(n)
        while (msg_id := fr.next()) >= 0:
            t_us, x, y = struct.unpack_from("<Qff", fr.payload, 0)   # zero-padded to the full length
        fr.discard_partial()                   # datagrams only: a frame never continues in the next one

    Counters: ``frames`` (good), ``crc`` (bad checksum), ``garbage`` (bytes runs that are not frames, or bad
    header flags), ``unknown`` (a message id this dialect does not know: its CRC cannot be checked).
    """
    __slots__ = ("buf", "_view", "fill", "_i", "payload", "msg_id", "sysid", "compid", "length",
                 "frames", "crc", "garbage", "unknown", "_cap", "_dirty", "_min_room")

    def __init__(self, capacity: int = 8192):
        self._cap = capacity
        self.buf = bytearray(capacity)
        self._view = memoryview(self.buf)
        self.fill = 0                  # bytes held in buf
        self._i = 0                    # parse position
        self._min_room = min(_MIN_ROOM, capacity // 2)
        self.payload = bytearray(MAX_PAYLOAD)
        self._dirty = 0                # payload bytes beyond this are zero
        self.msg_id = -1
        self.sysid = 0
        self.compid = 0
        self.length = 0                # payload length on the wire
        self.frames = 0
        self.crc = 0
        self.garbage = 0
        self.unknown = 0

    @property
    def bad(self) -> int:
        """All dropped input: bad CRC, junk, unknown ids."""
        return self.crc + self.garbage + self.unknown

    def feed(self, data) -> None:
        """Append received bytes (a whole datagram, or a piece of a serial stream)."""
        n = len(data)
        if n == 0:
            return
        self._compact()
        if self.fill + n > self._cap:
            # cannot hold it: whatever is pending cannot be a frame (max 280 bytes) and the new data is kept
            if self.fill:
                self.garbage += 1
            self.fill = 0
            self._i = 0
            if n > self._cap:
                self.garbage += 1
                data = data[n - self._cap:]
                n = self._cap
        self.buf[self.fill:self.fill + n] = data
        self.fill += n

    def room(self) -> memoryview:
        """The free end of the buffer, to read into directly (``recv_into``, ``readv``); then ``commit(n)``.

        At least 2048 bytes (half the capacity of a smaller framer): when less is left, what is pending cannot
        be a frame and is dropped as junk.
        """
        self._compact()
        if self._cap - self.fill < self._min_room:
            self.garbage += 1
            self.fill = 0
        return self._view[self.fill:]

    def commit(self, n: int) -> None:
        """``n`` bytes were read into ``room()``."""
        self.fill += n

    def recv_from(self, sock, learn: bool = False):
        """One datagram from a non-blocking socket straight into the buffer (no bytes object per datagram).

        Returns the byte count (0: nothing waiting), or with ``learn`` the pair (count, sender address).
        """
        room = self.room()
        try:
            if learn:
                n, addr = sock.recvfrom_into(room)
            else:
                n, addr = sock.recv_into(room), None
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return (0, None) if learn else 0
        self.fill += n
        return (n, addr) if learn else n

    def discard_partial(self) -> None:
        """Datagram transports: a frame cut short at the end of a datagram is junk, not the start of the next."""
        if self._i < self.fill:
            self.garbage += 1
        self.fill = 0
        self._i = 0

    def _compact(self) -> None:
        i = self._i
        if i:
            rest = self.fill - i
            if rest:
                if i >= rest:                          # disjoint: straight from the view
                    self.buf[0:rest] = self._view[i:self.fill]
                else:                                  # overlapping: through a copy (slice assignment is memcpy)
                    self.buf[0:rest] = self.buf[i:self.fill]
            self.fill = rest
            self._i = 0

    def next(self) -> int:
        """The id of the next good frame (its payload in ``payload``), or -1 when no whole frame is left."""
        buf = self.buf
        end = self.fill
        i = self._i
        while i < end:
            stx = buf[i]
            if stx == STX_V2:
                if end - i < HDR_V2:
                    break
                mlen = buf[i + 1]
                incompat = buf[i + 2]
                if incompat & ~1:                     # only the signing flag is defined: no frame starts here
                    self.garbage += 1
                    i = _next_start(buf, i + 1, end)
                    continue
                hdr = HDR_V2
                total = HDR_V2 + mlen + 2 + (SIGNATURE_LEN if incompat & 1 else 0)
                msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                sysid = buf[i + 5]
                compid = buf[i + 6]
            elif stx == STX_V1:
                if end - i < HDR_V1:
                    break
                mlen = buf[i + 1]
                hdr = HDR_V1
                total = HDR_V1 + mlen + 2
                msg_id = buf[i + 5]
                sysid = buf[i + 3]
                compid = buf[i + 4]
            else:                                     # a run of junk up to the next start byte
                self.garbage += 1
                i = _next_start(buf, i, end)
                continue
            if end - i < total:
                break
            extra = CRC_EXTRA.get(msg_id)
            if extra is None:
                self.unknown += 1
                i += total
                continue
            crc_end = i + hdr + mlen
            crc = _mcrf4xx(_EXTRA_BYTE[extra], _mcrf4xx(self._view[i + 1:crc_end], 0xFFFF))
            if crc != buf[crc_end] | (buf[crc_end + 1] << 8):
                self.crc += 1
                i += total                            # the whole frame, as pymavlink and the C library do
                continue
            pl = self.payload
            pl[0:mlen] = self._view[i + hdr:crc_end]
            if mlen < self._dirty:                    # zero what a longer earlier payload left behind
                pl[mlen:self._dirty] = _ZEROS[:self._dirty - mlen]
            self._dirty = mlen
            self.msg_id = msg_id
            self.sysid = sysid
            self.compid = compid
            self.length = mlen
            self.frames += 1
            self._i = i + total
            return msg_id
        self._i = i
        return -1


class FrameWriter:
    """One preallocated MAVLink 2 frame for one message id, filled in place and sealed with its CRC.

    Usage::

        hil = FrameWriter(mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, sysid=1, compid=1)
        HEAD.pack_into(hil.frame, PAYLOAD_OFFSET, t_us, flags, c0, c1, c2, c3)   # any part of the payload
        link.write(hil.seal(seq))                                                # the same bytearray every call

    The payload is sent at its full length (MAVLink 2 allows, but does not require, trimming trailing zeros).
    """
    __slots__ = ("frame", "length", "_view", "_crc_region", "_extra")

    def __init__(self, msg_id: int, sysid: int, compid: int):
        cls = mavlink.mavlink_map[msg_id]
        self.length = cls.unpacker.size
        self.frame = bytearray(HDR_V2 + self.length + 2)
        self._view = memoryview(self.frame)
        self._crc_region = self._view[1:HDR_V2 + self.length]
        self._extra = _EXTRA_BYTE[cls.crc_extra]
        f = self.frame
        f[0] = STX_V2
        f[1] = self.length
        f[5] = sysid
        f[6] = compid
        f[7] = msg_id & 0xFF
        f[8] = (msg_id >> 8) & 0xFF
        f[9] = msg_id >> 16

    def seal(self, seq: int) -> bytearray:
        """Write the sequence number and the CRC; returns the frame."""
        f = self.frame
        f[4] = seq & 0xFF
        end = HDR_V2 + self.length
        crc = _mcrf4xx(self._extra, _mcrf4xx(self._crc_region, 0xFFFF))
        f[end] = crc & 0xFF
        f[end + 1] = crc >> 8
        return f
