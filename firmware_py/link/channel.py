"""One ground-station link = one MAVLink channel (as each of ArduPilot's serial ports is a GCS_MAVLINK channel).

A channel owns its transport (``transport.py``), its encoder (its own sequence numbers), its counters, its packet
loss figure and its context for the handlers (``context.py``); its telemetry streams and their rates are its own
too (``telemetry.py``, built by the link). ``receive`` takes messages from the transport, bounded per call, and
hands each to the link (which routes and dispatches it).

Datagram links frame per datagram: a MAVLink frame never spans datagrams, so the partial frame a truncated
datagram leaves in the parser is dropped (counted as malformed) before the next datagram is parsed; pymavlink
would otherwise glue the two together and lose the next good message too. Byte streams (TCP, serial) parse
across reads, one parser per stream.
"""
from __future__ import annotations

import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.link import fastpack as fp
from firmware_py.link.context import LinkContext, LinkStats, VehicleTime
from auv_common.signing import DISCOVERY, SIGNED
from firmware_py.link.transport import TransportError, open_transport

__all__ = ["Channel", "TransportError", "MAX_LOSS_SOURCES"]

MAX_LOSS_SOURCES = 16      # (sysid, compid) whose sequence numbers are followed for the packet-loss figure


def _make_parser():
    p = mavlink.MAVLink(None, 0, 0)
    p.robust_parsing = True
    return p


def _reset(parser) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


class Channel:
    """One link: ``receive(handle, max_msgs, end)``, ``write(buf)``, ``ctx`` for the handlers."""

    def __init__(self, index: int, url: str, sysid: int, compid: int, statustext: Callable[[int, str], None],
                 vtime: VehicleTime, bad_counter: Callable[[], None], signing=None, trusted: bool = False,
                 text_now=None, reason=None, queued=None):
        self.index = index
        self.url = url
        self.signing = signing                    # the vehicle's Signing (auv_common.signing), or None: never signs
        self.trusted = trusted                    # --gcs-trusted: unsigned frames are taken too
        self.stats = LinkStats()
        self.transport = open_transport(url, _make_parser, self.stats, sysid, compid)   # TransportError
        self.datagram = self.transport.datagram
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.fast = fp.FastSender(self)           # the periodic streams: same seq and ids as mav
        self.ctx = LinkContext(index, url, sysid, compid, self.mav, self.fast, self.stats, statustext, vtime,
                               text_now=text_now, reason=reason, queued=queued)
        self.ctx.trusted = trusted
        if signing is not None:
            signing.arm_sender(self.mav, index)
        self._bad = bad_counter                   # Health.gcs_bad, for the whole vehicle
        self._draining = None                     # the parser that may hold more messages
        self._seq: dict[tuple[int, int], int] = {}
        self.rx_seen = 0                          # messages counted for the loss figure (received + lost)
        self.rx_lost = 0

    # --- out ----------------------------------------------------------------------------------------------
    def write(self, buf) -> None:
        """Every framed message of this channel goes out here (pymavlink's ``file.write``)."""
        self.transport.write(buf)

    def write_raw(self, buf) -> None:
        """A message routed from another link, as it came."""
        self.transport.write(buf)

    def flush(self) -> None:
        if self.transport.has_pending():
            self.transport.flush()

    def packet_loss(self) -> float:
        """Per cent of the messages the peers sent that never arrived (from their sequence numbers)."""
        return 100.0 * self.rx_lost / self.rx_seen if self.rx_seen else 0.0

    # --- in -----------------------------------------------------------------------------------------------
    def pending(self) -> bool:
        return self._draining is not None or self.transport.readable()

    def _next(self):
        """The next message, or None when nothing complete is there."""
        while True:
            p = self._draining
            if p is not None:
                m = p.parse_char(b"")
                if m is not None:
                    return m
                self._draining = None
                if self.datagram and p.buf_len() > 0:     # the rest of a truncated datagram
                    self.stats.rx_bad += 1
                    self._bad()
                    _reset(p)
            chunk = self.transport.recv_chunk()
            if chunk is None:
                return None
            data, p = chunk
            self._draining = p
            m = p.parse_char(data)
            if m is not None:
                return m

    def receive(self, handle, max_msgs: int, end_s: float) -> None:
        """Hand at most ``max_msgs`` messages to ``handle(channel, msg)``, until ``time.perf_counter() > end_s``."""
        stats = self.stats
        clock = time.perf_counter
        for _ in range(max_msgs):
            if clock() > end_s:                  # a flood: the rest waits for the next update
                break
            try:
                m = self._next()
            except Exception as e:     # a socket or serial error, or a parser corner case: drop, go on
                stats.rx_bad += 1
                self._bad()
                stats.last_error = f"receive: {e}"
                self._draining = None
                break
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                stats.rx_bad += 1
                self._bad()
                continue
            signing = self.signing
            if signing is not None and signing.key is not None:
                verdict = signing.check(m.get_msgbuf(), self.index, self.trusted)
                if verdict < 0:
                    continue                     # refused: only its rejection counter changed
                self.transport.learn()
                if verdict == DISCOVERY:         # an unsigned HEARTBEAT: a peer to answer, nothing else
                    continue
                self.ctx.signed = verdict == SIGNED
            else:
                self.transport.learn()
                self.ctx.signed = False
            stats.rx_msgs += 1
            self._count_seq(m)
            handle(self, m)

    def _count_seq(self, m) -> None:
        key = (m.get_srcSystem(), m.get_srcComponent())
        seq = m.get_seq()
        last = self._seq.get(key)
        if last is None:
            if len(self._seq) >= MAX_LOSS_SOURCES:
                return
            self.rx_seen += 1
        else:
            gap = (seq - last - 1) & 0xFF
            if gap > 128:          # far behind: a restarted sender or a reordering, not 128+ losses
                gap = 0
            self.rx_lost += gap
            self.rx_seen += 1 + gap
        self._seq[key] = seq

    def close(self) -> None:
        self.transport.close()
