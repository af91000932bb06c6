"""MAVLink routing between the vehicle's links (https://mavlink.io/en/guide/routing.html, ArduPilot's
MAVLink_routing).

- Every message received teaches the table where its sender (system, component) is: on the link it came on.
- A message is forwarded, as it came (the same bytes: seq, ids, signature), to the other links it is meant for:
  a broadcast (no target, or target system 0) to every other link; one addressed to another system to the
  links where that system was seen (to that component, or any component of it for target component 0); one
  addressed to another component of this vehicle to the link where that component was seen. Never back to the
  link it came on; a target never seen is not forwarded anywhere.
- The vehicle handles what is broadcast or addressed to it (component 0 or its own); what is for another system
  or component only is forwarded and not handled.
- The table is bounded (``MAX_ROUTES``); when it is full, the route learned longest ago makes room.
"""
from __future__ import annotations

__all__ = ["Routes", "target_of", "MAX_ROUTES"]

MAX_ROUTES = 32


def target_of(m) -> tuple[int, int]:
    """(target_system, target_component) of a message; (0, 0) when it has no target (a broadcast).

    MANUAL_CONTROL's ``target`` is its target system (as the MAVLink generator marks it for routing)."""
    ts = getattr(m, "target_system", None)
    if ts is None:
        ts = getattr(m, "target", 0) if m.get_type() == "MANUAL_CONTROL" else 0
    return ts, getattr(m, "target_component", 0)


class Routes:
    """(system, component, link) triples seen, oldest first (a dict keeps insertion order)."""

    def __init__(self, max_routes: int = MAX_ROUTES):
        self.max_routes = max_routes
        self._routes: dict[tuple[int, int, int], None] = {}
        self.evicted = 0

    def learn(self, sysid: int, compid: int, link: int) -> None:
        key = (sysid, compid, link)
        routes = self._routes
        if key in routes:
            return
        if len(routes) >= self.max_routes:
            del routes[next(iter(routes))]
            self.evicted += 1
        routes[key] = None

    def links_of(self, sysid: int, compid: int, exclude: int) -> tuple[int, ...]:
        """The links (other than ``exclude``) where system ``sysid`` (component ``compid``, 0: any) was seen."""
        out = []
        for s, c, link in self._routes:
            if s == sysid and (compid == 0 or c == compid) and link != exclude and link not in out:
                out.append(link)
        return tuple(out)

    def all_but(self, exclude: int, n_links: int) -> tuple[int, ...]:
        return tuple(i for i in range(n_links) if i != exclude)

    def table(self) -> list[tuple[int, int, int]]:
        return list(self._routes)
