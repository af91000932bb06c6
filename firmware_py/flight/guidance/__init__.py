"""Guidance: LOS heading, reference speed, diving LOS, acceptance and station keeping (eqs. 2-7)."""
from firmware_py.flight.guidance.los import (MAX_WAYPOINTS, Guidance, accepted, diving_los, los_heading, speed_law,
                                      wrap_pi)

__all__ = ["Guidance", "los_heading", "speed_law", "diving_los", "accepted", "wrap_pi", "MAX_WAYPOINTS"]
