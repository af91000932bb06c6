"""The navigation-loss failsafe: what the vehicle does when its filter no longer knows where it is.

``NavLossFailsafe(nav, core, health, notify).update()``, called by the process's supervision task (and every
tick by the in-process flight of ``gcs.campaign.flight``): armed on the filter (NAV_SOURCE 1), aligned, and the
navigator reports ``nav_lost`` -> FAILSAFE_NAV, NAV_FS_ACTION (0 continue, 1 hold: POSHOLD, 2 surface: SURFACE)
and a CRITICAL STATUSTEXT naming the reason; once the loss is over (or disarmed) the flag is cleared and
"navigation restored" said, the mode left as it is (like the ground-station failsafe). docs/navigation.md.
"""
from __future__ import annotations

from firmware_py.flight.topics import FAILSAFE_NAV
from firmware_py.flight.modes import Mode

__all__ = ["NavLossFailsafe"]

_WHAT = {0: "continuing", 1: "holding position", 2: "surfacing"}


class NavLossFailsafe:
    def __init__(self, nav, core, health, notify=None):
        self.nav, self.core, self.health = nav, core, health
        self.notify = notify            # notify(severity, text) or None
        self.active = False
        self.triggered = 0              # times it has triggered

    def update(self) -> bool:
        """Decide on the navigator's current health; True while the failsafe is active."""
        nav, core, health = self.nav, self.core, self.health
        lost = bool(nav.source) and nav.aligned and nav.nav_lost and core.armed
        if lost and not self.active:
            self.active = True
            self.triggered += 1
            health.failsafe |= FAILSAFE_NAV
            action = nav.fs_action
            if action == 1:
                core.set_mode(Mode.POSHOLD)
            elif action == 2:
                core.set_mode(Mode.SURFACE)
            health.reason = f"navigation lost ({nav.lost_reason}): {_WHAT.get(action, 'continuing')}"
            if self.notify is not None:
                self.notify(2, health.reason)                   # MAV_SEVERITY_CRITICAL
        elif self.active and not (nav.nav_lost and core.armed):
            self.active = False
            health.failsafe &= ~FAILSAFE_NAV
            health.reason = "navigation restored"
            if self.notify is not None:
                self.notify(5, health.reason)                   # MAV_SEVERITY_NOTICE
        return self.active
