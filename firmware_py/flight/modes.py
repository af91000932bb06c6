"""Flight modes, numbered as ArduSub numbers them (its custom_mode): the one table of the core, the ground-station
link and the command line. Plain Python (no numpy, no pymavlink), so a command line can be checked against it
before anything heavy is imported.
"""
from __future__ import annotations

__all__ = ["Mode"]


class Mode:
    """Flight modes, ArduSub custom-mode numbers."""
    STABILIZE = 0     # hold heading, pitch level; no depth loop; sticks: speed, heading rate
    ALT_HOLD = 2      # hold depth and heading where entered; sticks: speed, heading rate, depth rate
    AUTO = 3          # fly the mission; station keeping at its last waypoint
    GUIDED = 4        # station keeping about a target (set_guided_target; the entry position until then)
    SURFACE = 9       # rise to z = 0, heading held, zero surge speed
    POSHOLD = 16      # station keeping about the position where entered; heading and depth held
    MANUAL = 19       # the pilot's sticks are the wrench (MANUAL_CONTROL); no sticks, zero thrust
    NAMES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 9: "SURFACE", 16: "POSHOLD", 19: "MANUAL"}

    @classmethod
    def name(cls, mode: int) -> str:
        return cls.NAMES.get(mode, f"MODE_{mode}")

    @classmethod
    def from_name(cls, name: str) -> int:
        for k, v in cls.NAMES.items():
            if v == name.upper():
                return k
        raise ValueError(f"unknown mode {name!r} (known: {', '.join(cls.NAMES.values())})")
