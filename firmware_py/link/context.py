"""What a ground-station handler may use of the link a message came in on (ArduPilot's GCS_MAVLINK channel).

Every link is a MAVLink channel of its own (``channel.py``), and each channel has one ``LinkContext``. A handler
(commands, guided, mission, params, pilot) is given, per message, the context of the channel the message
arrived on, and answers through it; what a handler acts on (the core, the mission store, the parameter table)
and what it may ask of the other handlers (callables) it gets once, when it is built. Nothing in a context
reaches into another handler.

- ``ctx.mav``: the channel's pymavlink encoder (``ctx.mav.command_ack_send(...)``): its own sequence numbers,
  this vehicle's system and component ids; ``ctx.fast``: the same framing without message objects (telemetry)
- ``ctx.guarded_send(fn, *args)``: call a message builder; a build or write error is counted on this channel
- ``ctx.statustext(severity, text)``: a STATUSTEXT, to every ground station (a vehicle's messages are for all);
  ``ctx.send_text_now(severity, text)`` / ``ctx.send_reason(mark)``: a refusal's reason sent at once, with the
  STATUSTEXT id its answer carries (``mark = ctx.texts_queued()`` before the handler runs)
- ``ctx.now_us``: vehicle time (simulation time in lockstep), us; ``ctx.sysid``, ``ctx.compid``: our ids
- ``ctx.for_us(target_system, target_component)``: addressed to this vehicle (0 = broadcast)
- ``ctx.stats``: the channel's counters (``LinkStats``); ``ctx.streams``: the channel's telemetry (its rates)
- ``ctx.signed``: the message being handled was signed with the vehicle's key; ``ctx.trusted``: a trusted link
"""
from __future__ import annotations

from typing import Callable

__all__ = ["LinkContext", "LinkStats", "VehicleTime"]


class LinkStats:
    """Counters of one link (read by the process for its exit report)."""
    __slots__ = ("rx_msgs", "rx_bad", "rx_unexpected", "rx_errors", "tx_dropped", "tx_errors", "routed",
                 "last_error")

    def __init__(self) -> None:
        self.rx_msgs = 0          # messages taken
        self.rx_bad = 0           # malformed frames (bad CRC, truncated, garbage): dropped
        self.rx_unexpected = 0    # well-formed but unknown, not for us, or out of protocol: dropped
        self.rx_errors = 0        # a handler raised on a message (counted, the message dropped)
        self.tx_dropped = 0       # messages not sent: the serial device or TCP peer was full
        self.tx_errors = 0        # a message could not be built or written
        self.routed = 0           # messages received here and forwarded to another link (MAVLink routing)
        self.last_error = ""

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}

    def add(self, other: "LinkStats") -> None:
        for k in self.__slots__[:-1]:
            setattr(self, k, getattr(self, k) + getattr(other, k))
        if other.last_error:
            self.last_error = other.last_error


class VehicleTime:
    """The clocks of the current link update, shared by every channel's context."""
    __slots__ = ("us", "wall_s")

    def __init__(self) -> None:
        self.us = 0
        self.wall_s = 0.0


class LinkContext:
    """The narrow view of one channel given to the handlers (see the module docstring)."""
    __slots__ = ("chan", "name", "sysid", "compid", "mav", "fast", "stats", "streams", "statustext", "signed",
                 "trusted", "send_text_now", "send_reason", "texts_queued", "_time")

    def __init__(self, chan: int, name: str, sysid: int, compid: int, mav, fast, stats: LinkStats,
                 statustext: Callable[[int, str], None], time: VehicleTime, text_now=None, reason=None,
                 queued=None):
        self.chan = chan                  # index of the channel (0 = the first --gcs)
        self.name = name                  # its connection string
        self.sysid = sysid
        self.compid = compid
        self.mav = mav
        self.fast = fast
        self.stats = stats
        self.streams = None               # the channel's Telemetry, set once it is built
        self.statustext = statustext
        # a refusal's reason sent ahead of the queue, with an id (its answer names the id): the text now, the
        # last text queued since a mark (``texts_queued()``)
        self.send_text_now = text_now or (lambda severity, text: statustext(severity, text) or 0)
        self.send_reason = reason or (lambda mark: 0)
        self.texts_queued = queued or (lambda: 0)
        self.signed = False               # the message being handled passed the signature check (auv_common.signing)
        self.trusted = False              # the link was started trusted (--gcs-trusted): unsigned frames taken
        self._time = time

    @property
    def now_us(self) -> int:
        return self._time.us

    def for_us(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.sysid) and target_component in (0, self.compid)

    def guarded_send(self, fn, *args) -> None:
        """Call a message builder; a build or write error is counted, never raised into the loop."""
        try:
            fn(*args)
        except Exception as e:
            self.stats.tx_errors += 1
            self.stats.last_error = f"send {getattr(fn, '__name__', fn)}: {type(e).__name__}: {e}"
