"""The MAVLink parameter micro-protocol, vehicle side (https://mavlink.io/en/services/parameter.html).

- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE in index (declaration) order, a bounded number per link
  update so the loop never stalls; a new request restarts the list
- PARAM_REQUEST_READ by index (param_index >= 0) or by name (param_index = -1); an unknown one gets no answer
  (as the protocol says) and is counted
- PARAM_SET: ``ParamTable.set`` (validation, bound attributes, the core's slow-path listeners: a gain or
  controller change takes effect outside the control step, bumpless), answered by PARAM_VALUE with the new value;
  a refused set (out of range, not finite, not an integer) is answered by PARAM_VALUE with the unchanged value and
  a STATUSTEXT saying why; an unknown name gets only the STATUSTEXT (there is no value or index to report)
- values travel as float (PARAM_ENCODE_C_CAST): integer parameters are announced as MAV_PARAM_TYPE_INT32 and
  their value is the integer c-cast to float, the others as MAV_PARAM_TYPE_REAL32
- every PARAM_VALUE carries param_count = len(table) and the parameter's index
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Sequence

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.config.params import ParamError

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["ParamProtocol", "PARAMS_PER_UPDATE"]

PARAMS_PER_UPDATE = 20     # PARAM_VALUEs of a list sent per link update (at 50 Hz: 1000 per second)


def _param_id(raw) -> str:
    """param_id as text: pymavlink gives str (or bytes), NUL-padded to 16 characters when shorter."""
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamProtocol:
    """Vehicle side of the parameter protocol, for every link: a request is answered on the link that asked (a
    list is sent there, a slice per update, each link its own list in progress); the new value of a PARAM_SET
    goes to every link, as ArduPilot does, so that every ground station's copy stays current.

    Usage::

        pp = ParamProtocol(params, links, statustext=...)
        pp.handle_*(ctx, msg, wall_s)   # PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET
        pp.update()                     # sends the next slice of each list in progress
    """

    def __init__(self, params, links: Sequence["LinkContext"], *, statustext: Callable[[int, str], None]):
        self.params = params
        self.links = links
        self._say = statustext
        self._list_next: dict[int, int] = {}     # channel -> next index of its list in progress
        self.sets_ok = 0
        self.sets_refused = 0

    def send_value(self, ctx: "LinkContext", index: int) -> None:
        t = self.params
        name = t.name_at(index)
        d = t.defs(name)
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if d.integer else mavlink.MAV_PARAM_TYPE_REAL32
        ctx.mav.param_value_send(name.encode("ascii"), float(t.get(name)), ptype, len(t), index)

    def handle_request_list(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if not ctx.for_us(m.target_system, m.target_component):
            return
        self._list_next[ctx.chan] = 0

    def send_all(self) -> None:
        """Start (or restart) sending every parameter on every link, a slice per ``update``: after the vehicle
        itself changed values (MAV_CMD_PREFLIGHT_STORAGE read or reset), so ground stations see the new ones."""
        for ctx in self.links:
            self._list_next[ctx.chan] = 0

    def update(self) -> None:
        if not self._list_next:
            return
        n = len(self.params)
        for ctx in self.links:
            i = self._list_next.get(ctx.chan, -1)
            if i < 0:
                continue
            end = min(n, i + PARAMS_PER_UPDATE)
            while i < end:
                ctx.guarded_send(self.send_value, ctx, i)
                i += 1
            if i < n:
                self._list_next[ctx.chan] = i
            else:
                del self._list_next[ctx.chan]

    def handle_request_read(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if not ctx.for_us(m.target_system, m.target_component):
            return
        t = self.params
        try:
            if m.param_index >= 0:
                t.name_at(m.param_index)
                index = m.param_index
            else:
                index = t.index(_param_id(m.param_id))
        except ParamError:
            ctx.stats.rx_unexpected += 1      # unknown: the protocol sends nothing back
            return
        self.send_value(ctx, index)

    def handle_set(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if not ctx.for_us(m.target_system, m.target_component):
            return
        name = _param_id(m.param_id)
        t = self.params
        if name not in t:
            self.sets_refused += 1
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET refused: unknown parameter {name!r}")
            return
        try:
            t.set(name, float(m.param_value))
            self.sets_ok += 1
        except ParamError as e:
            self.sets_refused += 1
            ctx.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET refused: {e}")   # before the PARAM_VALUE
        index = t.index(name)
        self.send_value(ctx, index)                    # the answer, on the link that asked
        for other in self.links:                       # and the value, for everyone else's copy
            if other is not ctx:
                other.guarded_send(self.send_value, other, index)
