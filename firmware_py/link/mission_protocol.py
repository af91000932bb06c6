"""The MAVLink mission micro-protocol, vehicle side (https://mavlink.io/en/services/mission.html).

- upload: MISSION_COUNT -> MISSION_REQUEST_INT per item -> MISSION_ACK; an item not answered within
  ``RETRY_S`` is requested again, the transfer is abandoned ``TIMEOUT_S`` after the last item arrived
  (MISSION_ACK OPERATION_CANCELLED); a repeat of the last item after the ACK is acknowledged again; a second
  ground station trying to upload meanwhile gets DENIED; the ground station may cancel with its own MISSION_ACK
- items are validated as they arrive (``MissionStore.decode``); a bad item ends the transfer with its
  MAV_MISSION_RESULT; the active mission is replaced only after the last item arrived (``MissionStore.replace``),
  so a failed or interrupted upload leaves the old mission untouched
- download: MISSION_REQUEST_LIST -> MISSION_COUNT; then MISSION_REQUEST_INT / MISSION_REQUEST for any item, in
  any order and any number at once (MAVProxy asks for all of them together): each is answered on its own
- MISSION_CLEAR_ALL, MISSION_SET_CURRENT, MISSION_CURRENT (the core's current waypoint) and
  MISSION_ITEM_REACHED(seq) each time the core accepts a waypoint (``core.reached_count`` increments)
- numbering on the wire follows the autopilot the HEARTBEAT announces: ArduPilot's (GCS_ARDUPILOT = 1, the
  default) has home as item 0 and the waypoints from 1 (an uploaded item 0 is taken as home and ignored); a generic
  autopilot's (GCS_ARDUPILOT = 0, the mission protocol's own convention, PX4's) has the waypoints from 0 and home
  outside the mission. The store always holds home at 0: wire seq = store seq - 1 + ``_home_on_wire()``
- only the plain mission (MAV_MISSION_TYPE_MISSION): fence and rally transfers get MAV_MISSION_UNSUPPORTED

Legacy float items: a MISSION_ITEM received during an upload is taken like a MISSION_ITEM_INT, and the
following requests of that transfer are sent as MISSION_REQUEST; a MISSION_REQUEST is answered by a MISSION_ITEM.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Sequence

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.mission import store as ms
from firmware_py.mission.store import MissionItemError, MissionLimits, MissionStore

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["MissionProtocol", "RETRY_S", "TIMEOUT_S"]

RETRY_S = 0.3        # re-request an item after this much silence (wall seconds)
TIMEOUT_S = 5.0      # abandon an upload after this long without an item
DUPLICATE_S = 5.0    # how long after the final ACK a repeated last item is acknowledged again
MAV_MODE_AUTO = 3    # ArduSub AUTO (MISSION_CURRENT.mission_mode)


class _Upload:
    """One upload in progress."""
    __slots__ = ("ctx", "sysid", "compid", "count", "items", "next_seq", "last_rx_s", "last_req_s", "legacy",
                 "retries")

    def __init__(self, ctx: "LinkContext", sysid: int, compid: int, count: int, wall_s: float):
        self.ctx = ctx                   # the link the upload runs on (requests and the final ACK go there)
        self.sysid = sysid
        self.compid = compid
        self.count = count
        self.items: list[ms.MissionItem] = []
        self.next_seq = 0
        self.last_rx_s = wall_s
        self.last_req_s = wall_s
        self.legacy = False
        self.retries = 0


class MissionProtocol:
    """Vehicle side of the mission protocol, one for the vehicle (as ArduPilot's MissionItemProtocol): one
    store, at most one upload at a time, bound to the link it runs on; every answer goes back on the link that
    asked, and the mission events (MISSION_ITEM_REACHED, MISSION_CURRENT) go to every link.

    What it acts on is given once: the store, the core, the parameters (MIS_* limits); the guided goto (an item
    with current = 2) and the autopilot flavour (GCS_ARDUPILOT) are callables; ``links`` is the list of every
    link's context.

    Usage::

        mp = MissionProtocol(store, core, params, links, ardupilot=..., goto_item=..., statustext=...)
        mp.handlers[name](ctx, msg, wall_s)   # any MISSION_* message
        mp.update(wall_s)            # re-requests and timeouts of an upload
        mp.poll_events()             # MISSION_ITEM_REACHED / MISSION_CURRENT when the core moved on
    """

    def __init__(self, store: MissionStore, core, params, links: Sequence["LinkContext"], *,
                 ardupilot: Callable[[], bool], goto_item: Callable[["LinkContext", object, float], None],
                 statustext: Callable[[int, str], None]):
        self.store = store
        self.core = core
        self.params = params
        self.links = links
        self._ardupilot = ardupilot
        self._goto_item = goto_item
        self._say = statustext
        self.upload: _Upload | None = None
        self._done: tuple[int, int, int, float] | None = None   # (sysid, compid, last seq, wall time) of the last upload
        self._reached_seen = core.reached_count
        self._current_seen = -2
        self.uploads_ok = 0
        self.uploads_failed = 0
        self.handlers = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }

    # --- helpers ------------------------------------------------------------------------------------------
    def _home_on_wire(self) -> int:
        """1 when home is mission item 0 on the wire (ArduPilot), 0 when the waypoints start at 0 (generic)."""
        return 1 if self._ardupilot() else 0

    def wire_count(self) -> int:
        """The mission's item count on the wire."""
        return self.store.count - 1 + self._home_on_wire()

    def waypoint_count(self) -> int:
        return self.store.count - 1

    def waypoint(self, seq: int):
        """The core's waypoint ``seq`` (0-based) as a store item, or None."""
        if 0 <= seq < self.store.count - 1:
            return self.store.item(seq + 1)
        return None

    def decode_point(self, frame: int, x, y, z, is_int: bool) -> tuple[float, float, float]:
        """(north, east, depth) of a point, validated like a mission waypoint (the store's decode); a GUIDED
        target is not a mission item: the refusal carries the reason alone."""
        store = self.store
        store.limits = self.limits()
        it = store.decode(1, frame, ms.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), x, y, z, is_int=is_int, label="")
        return it.north_m, it.east_m, it.depth_m

    @staticmethod
    def _ack(ctx: "LinkContext", sysid: int, compid: int, result: int,
             mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> None:
        ctx.mav.mission_ack_send(sysid, compid, result, mission_type)

    def _request(self, up: _Upload, wall_s: float) -> None:
        mav = up.ctx.mav
        if up.legacy:
            mav.mission_request_send(up.sysid, up.compid, up.next_seq, mavlink.MAV_MISSION_TYPE_MISSION)
        else:
            mav.mission_request_int_send(up.sysid, up.compid, up.next_seq, mavlink.MAV_MISSION_TYPE_MISSION)
        up.last_req_s = wall_s

    def _fail(self, up: _Upload, result: int, text: str) -> None:
        self.upload = None
        self.uploads_failed += 1
        up.ctx.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"Mission upload failed: {text}")   # before the ACK
        self._ack(up.ctx, up.sysid, up.compid, result)

    def limits(self) -> MissionLimits:
        """The waypoint limits as the parameters set them now (MIS_MAX_DEPTH, MIS_MAX_DIST)."""
        p = self.params
        return MissionLimits(max_depth_m=p.get("MIS_MAX_DEPTH"), max_dist_m=p.get("MIS_MAX_DIST"))

    @staticmethod
    def _is_plain_mission(m) -> bool:
        return getattr(m, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION

    def _refused(self, ctx, m, sysid: int, compid: int) -> bool:
        """Refuse a request that would change the mission: not the plain mission type (UNSUPPORTED), or while
        another ground station is uploading (DENIED). Returns True when refused (the ACK is sent)."""
        if not self._is_plain_mission(m):
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, m.mission_type)
            return True
        up = self.upload
        if up is not None and (up.sysid, up.compid, up.ctx) != (sysid, compid, ctx):
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_DENIED)     # someone else is uploading
            return True
        return False

    # --- upload -------------------------------------------------------------------------------------------
    def _on_count(self, ctx, m, wall_s: float) -> None:
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if self._refused(ctx, m, sysid, compid):
            return
        most = ms.MAX_WAYPOINTS + self._home_on_wire()
        if m.count > most:
            self.upload = None
            ctx.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"Mission upload refused: {m.count} items, at most {most}")
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_NO_SPACE)
            return
        if m.count == 0:                 # an empty upload clears the mission (mission protocol: count 0)
            self.upload = None
            self._replace(ctx, [self.store.home], sysid, compid)
            return
        self.store.limits = self.limits()
        self.upload = _Upload(ctx, sysid, compid, m.count, wall_s)   # a repeated COUNT from the same GCS restarts
        if not self._home_on_wire():
            self.upload.items.append(self.store.home)           # the store's item 0; wire item k is its k + 1
        self._request(self.upload, wall_s)

    def _on_item(self, ctx, m, wall_s: float) -> None:
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if m.current == 2 and m.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self._goto_item(ctx, m, wall_s)      # ArduPilot's guided goto, not part of an upload
            return
        if not self._is_plain_mission(m):
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, m.mission_type)
            return
        up = self.upload
        if up is None or (up.sysid, up.compid, up.ctx) != (sysid, compid, ctx):
            done = self._done
            if (up is None and done is not None and done[:3] == (sysid, compid, m.seq)
                    and wall_s - done[3] < DUPLICATE_S):
                self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_ACCEPTED)   # our ACK was lost: say it again
            else:
                ctx.stats.rx_unexpected += 1
            return
        is_int = m.get_type() == "MISSION_ITEM_INT"
        if not is_int:
            up.legacy = True
        if m.seq == up.next_seq - 1:          # the same item again (our re-request crossed it): already have it
            up.last_rx_s = wall_s
            return
        if m.seq != up.next_seq:
            self._fail(up, mavlink.MAV_MISSION_INVALID_SEQUENCE, f"item {m.seq} while expecting {up.next_seq}")
            return
        try:
            item = self.store.decode(m.seq + 1 - self._home_on_wire(), m.frame, m.command,
                                     (m.param1, m.param2, m.param3, m.param4), m.x, m.y, m.z, is_int=is_int,
                                     autocontinue=m.autocontinue, label=f"item {m.seq}")
        except MissionItemError as e:
            self._fail(up, e.result, str(e))
            return
        up.items.append(item)
        up.next_seq += 1
        up.last_rx_s = wall_s
        up.retries = 0
        if up.next_seq < up.count:
            self._request(up, wall_s)
            return
        self.upload = None
        self._replace(ctx, up.items, sysid, compid, last_seq=m.seq, wall_s=wall_s)

    def _replace(self, ctx, items, sysid: int, compid: int, last_seq: int = -1, wall_s: float = 0.0) -> None:
        try:
            self.store.replace(items)
        except MissionItemError as e:
            self.uploads_failed += 1
            ctx.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"Mission refused: {e}")   # the reason, then the ACK
            self._ack(ctx, sysid, compid, e.result)
            return
        except (ValueError, TypeError) as e:      # the core refused the waypoints: old mission kept
            self.uploads_failed += 1
            ctx.send_text_now(mavlink.MAV_SEVERITY_WARNING, f"Mission refused by the core: {e}")
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_ERROR)
            return
        self.uploads_ok += 1
        self._done = (sysid, compid, last_seq, wall_s) if last_seq >= 0 else None
        self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_ACCEPTED)
        n = self.store.count - 1
        ctx.statustext(mavlink.MAV_SEVERITY_INFO, f"Mission accepted: {n} waypoint{'s' if n != 1 else ''}")
        self._current_seen = -2                 # report the (restarted) current item at once
        self.poll_events()

    def update(self, wall_s: float) -> None:
        """Re-request a missing item after RETRY_S; give up after TIMEOUT_S without an item."""
        up = self.upload
        if up is None:
            return
        if wall_s - up.last_rx_s > TIMEOUT_S:
            self._fail(up, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                       f"no item {up.next_seq} for {TIMEOUT_S:g} s, old mission kept")
            return
        if wall_s - up.last_req_s > RETRY_S:
            up.retries += 1
            self._request(up, wall_s)

    def _on_ack(self, ctx, m, wall_s: float) -> None:
        up = self.upload
        if (up is not None and (up.sysid, up.compid, up.ctx) == (m.get_srcSystem(), m.get_srcComponent(), ctx)
                and m.type != mavlink.MAV_MISSION_ACCEPTED):
            self.upload = None                     # the ground station cancelled its upload: old mission kept
            self.uploads_failed += 1
            ctx.statustext(mavlink.MAV_SEVERITY_INFO, "Mission upload cancelled by the ground station")
        # an ACK that ends a download needs no answer

    # --- download -----------------------------------------------------------------------------------------
    def _on_request_list(self, ctx, m, wall_s: float) -> None:
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if not self._is_plain_mission(m):
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, m.mission_type)
            return
        ctx.mav.mission_count_send(sysid, compid, self.wire_count(), mavlink.MAV_MISSION_TYPE_MISSION)

    def _on_request(self, ctx, m, wall_s: float) -> None:
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if not self._is_plain_mission(m):
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, m.mission_type)
            return
        # downloads are stateless: any request is served from the active mission, even during an upload
        if not 0 <= m.seq < self.wire_count():
            self._ack(ctx, sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        is_int = m.get_type() == "MISSION_REQUEST_INT"
        seq = m.seq + 1 - self._home_on_wire()          # the store's
        f = self.store.item_fields(seq, is_int=is_int)
        f["seq"] = m.seq
        f["current"] = 1 if seq == self.core.current_seq + 1 else 0
        send = ctx.mav.mission_item_int_send if is_int else ctx.mav.mission_item_send
        send(sysid, compid, f["seq"], f["frame"], f["command"], f["current"], f["autocontinue"],
             f["param1"], f["param2"], f["param3"], f["param4"], f["x"], f["y"], f["z"],
             mavlink.MAV_MISSION_TYPE_MISSION)

    # --- clear and current --------------------------------------------------------------------------------
    def _on_clear_all(self, ctx, m, wall_s: float) -> None:
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if self._refused(ctx, m, sysid, compid):
            return
        self.upload = None
        self._replace(ctx, [self.store.home], sysid, compid)

    def set_current(self, seq: int) -> bool:
        """Make MAVLink item ``seq`` the active one (ArduPilot numbering: 1..N, 0 means 1, the first waypoint;
        generic: 0..N-1). False if out of range."""
        n = self.store.count - 1
        h = self._home_on_wire()
        if h and seq == 0 and n > 0:
            seq = 1
        if not h <= seq < n + h:
            return False
        self.core.set_current(seq - h)
        self._current_seen = -2
        return True

    def _on_set_current(self, ctx, m, wall_s: float) -> None:
        if not self.set_current(m.seq):
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mission set current {m.seq}: no such item")
        self.send_current(ctx, ctx.now_us)

    def send_current(self, ctx: "LinkContext", now_us: int) -> None:
        """MISSION_CURRENT on link ``ctx`` (also its telemetry stream)."""
        core, store = self.core, self.store
        n = store.count - 1
        if n == 0:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif core.mission_complete:
            state = mavlink.MISSION_STATE_COMPLETE
        elif core.mode == MAV_MODE_AUTO and core.armed:
            state = mavlink.MISSION_STATE_ACTIVE
        elif core.reached_count > 0 or core.current_seq > 0:
            state = mavlink.MISSION_STATE_PAUSED
        else:
            state = mavlink.MISSION_STATE_NOT_STARTED
        h = self._home_on_wire()
        seq = min(core.current_seq + h, n - 1 + h) if n > 0 else 0     # the last waypoint once complete
        ctx.mav.mission_current_send(seq, n + h, state, 1 if core.mode == MAV_MODE_AUTO else 0)

    def poll_events(self) -> None:
        """MISSION_ITEM_REACHED for every waypoint accepted since the last call; MISSION_CURRENT on a change."""
        core = self.core
        rc = core.reached_count
        if rc != self._reached_seen:
            new = rc - self._reached_seen
            self._reached_seen = rc
            if 0 < new <= 16:
                # waypoints are accepted in order, so the ones since the last poll end at last_reached_seq
                last = core.last_reached_seq
                h = self._home_on_wire()
                for k in range(new - 1, -1, -1):
                    if last - k >= 0:
                        for ctx in self.links:
                            ctx.guarded_send(ctx.mav.mission_item_reached_send, last - k + h)
            self._current_seen = -2
        if core.current_seq != self._current_seen:
            self._current_seen = core.current_seq
            for ctx in self.links:
                ctx.guarded_send(self.send_current, ctx, ctx.now_us)
