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

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.config.params import ParamError

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.gcs import GcsLink

__all__ = ["ParamProtocol", "PARAMS_PER_UPDATE"]

PARAMS_PER_UPDATE = 20     # PARAM_VALUEs of a list sent per link update (at 50 Hz: 1000 per second)


def _param_id(raw) -> str:
    """param_id as text: pymavlink gives str (or bytes), NUL-padded to 16 characters when shorter."""
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamProtocol:
    """Vehicle side of the parameter protocol for one link.

    Usage::

        pp = ParamProtocol(link)
        pp.handle_*(msg, wall_s)        # PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET
        pp.update()                     # sends the next slice of a list in progress
    """

    def __init__(self, link: "GcsLink"):
        self.link = link
        self.params = link.params
        self._list_next = -1          # next index of a list in progress, -1 = none
        self.sets_ok = 0
        self.sets_refused = 0

    def send_value(self, index: int) -> None:
        t = self.params
        name = t.name_at(index)
        d = t.defs(name)
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if d.integer else mavlink.MAV_PARAM_TYPE_REAL32
        self.link.mav.param_value_send(name.encode("ascii"), float(t.get(name)), ptype, len(t), index)

    def handle_request_list(self, m, wall_s: float) -> None:
        if not self.link.commands.for_us(m.target_system, m.target_component):
            return
        self.send_all()

    def send_all(self) -> None:
        """Start (or restart) sending every parameter, a slice per ``update``; also after the vehicle itself
        changed values (MAV_CMD_PREFLIGHT_STORAGE read or reset), so ground stations see the new ones."""
        self._list_next = 0

    def update(self) -> None:
        i = self._list_next
        if i < 0:
            return
        n = len(self.params)
        end = min(n, i + PARAMS_PER_UPDATE)
        while i < end:
            self.link.guarded_send(self.send_value, i)
            i += 1
        self._list_next = i if i < n else -1

    def handle_request_read(self, m, wall_s: float) -> None:
        if not self.link.commands.for_us(m.target_system, m.target_component):
            return
        t = self.params
        try:
            if m.param_index >= 0:
                t.name_at(m.param_index)
                index = m.param_index
            else:
                index = t.index(_param_id(m.param_id))
        except ParamError:
            self.link.stats.rx_unexpected += 1      # unknown: the protocol sends nothing back
            return
        self.send_value(index)

    def handle_set(self, m, wall_s: float) -> None:
        if not self.link.commands.for_us(m.target_system, m.target_component):
            return
        name = _param_id(m.param_id)
        t = self.params
        if name not in t:
            self.sets_refused += 1
            self.link.statustext(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET refused: unknown parameter {name!r}")
            return
        try:
            t.set(name, float(m.param_value))
            self.sets_ok += 1
        except ParamError as e:
            self.sets_refused += 1
            self.link.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET refused: {e}")   # before the PARAM_VALUE
        self.send_value(t.index(name))
