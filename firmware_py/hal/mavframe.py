"""MAVLink 2 framing for the hot HIL messages, without pymavlink's per-message objects.

- ``Framer``         bytes in (datagrams or a serial stream), checked frames out: start byte, length, CRC with
                     the message's CRC_EXTRA (fastcrc, the CRC pymavlink itself uses), optional signature skipped
                     over; junk, bad CRCs and unknown ids counted and dropped. The payload of the current frame
                     is copied into a preallocated, zero-padded buffer (MAVLink 2 trims trailing zero bytes).
- ``FrameWriter``    one preallocated frame per message id: fill the payload in place, ``seal(seq)`` adds the CRC.

Wire format: https://mavlink.io/en/guide/serialization.html (v2: 0xFD, len, incompat, compat, seq, sysid, compid,
msgid[3], payload, crc[2], signature[13] if incompat bit 0). Field order on the wire and CRC_EXTRA come from
pymavlink's generated common dialect, so frames are exactly what pymavlink would build.
"""
from __future__ import annotations


import firmware_py  # noqa: F401  (MAVLINK20 / MAVLINK_DIALECT before pymavlink is imported)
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


class Framer:
    """Checked MAVLink frames from a byte stream.

    Usage::

        fr = Framer()
        fr.feed(datagram)
        while (msg_id := fr.next()) >= 0:
            t_us, x, y = struct.unpack_from("<Qff", fr.payload, 0)   # zero-padded to the full length

    Counters: ``frames`` (good), ``crc`` (bad checksum), ``garbage`` (bytes runs that are not frames, or bad
    header flags), ``unknown`` (a message id this dialect does not know: its CRC cannot be checked).
    """
    __slots__ = ("buf", "_view", "fill", "_i", "payload", "msg_id", "sysid", "compid", "length",
                 "frames", "crc", "garbage", "unknown", "_cap")

    def __init__(self, capacity: int = 8192):
        self._cap = capacity
        self.buf = bytearray(capacity)
        self._view = memoryview(self.buf)
        self.fill = 0                  # bytes held in buf
        self._i = 0                    # parse position
        self.payload = bytearray(MAX_PAYLOAD)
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

    def recv_from(self, sock, learn: bool = False):
        """One datagram from a non-blocking socket straight into the buffer (no bytes object per datagram).

        Returns the byte count (0: nothing waiting), or with ``learn`` the pair (count, sender address).
        """
        self._compact()
        if self._cap - self.fill < 2048:          # no room for a datagram of frames: what is pending is junk
            self.garbage += 1
            self.fill = 0
        try:
            if learn:
                n, addr = sock.recvfrom_into(self._view[self.fill:])
            else:
                n, addr = sock.recv_into(self._view[self.fill:]), None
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
                self.buf[0:rest] = self._view[i:self.fill]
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
                if incompat & ~1:                     # only the signing flag is defined
                    self.garbage += 1
                    i += 1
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
            else:                                     # junk up to the next start byte
                j2 = buf.find(b"\xfd", i, end)
                j1 = buf.find(b"\xfe", i, end)
                j = end
                if 0 <= j2 < j:
                    j = j2
                if 0 <= j1 < j:
                    j = j1
                self.garbage += 1
                i = j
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
                i += 1                                # resynchronise on the next start byte
                continue
            pl = self.payload
            pl[0:mlen] = self._view[i + hdr:crc_end]
            pl[mlen:MAX_PAYLOAD] = _ZEROS[mlen:]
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
    __slots__ = ("frame", "length", "_view", "_extra")

    def __init__(self, msg_id: int, sysid: int, compid: int):
        cls = mavlink.mavlink_map[msg_id]
        self.length = cls.unpacker.size
        self.frame = bytearray(HDR_V2 + self.length + 2)
        self._view = memoryview(self.frame)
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
        crc = _mcrf4xx(self._extra, _mcrf4xx(self._view[1:end], 0xFFFF))
        f[end] = crc & 0xFF
        f[end + 1] = crc >> 8
        return f
