"""Every message that passes between firmware modules, one preallocated instance each.

- ``VehicleState``      hal -> guidance, control          (written by the plant link or a sensor driver)
- ``GuidanceSetpoint``  guidance -> control               (written by guidance)
- ``WrenchSetpoint``    control -> allocation             (written by the active controller)
- ``AllocatorStatus``   allocation -> control anti-windup (written by allocation)
- ``ThrusterSetpoint``  saturation -> hal                 (written by allocation; the only source of thrusts)
- ``PilotInput``        ground-station link -> core, guidance (MANUAL_CONTROL sticks, neutral when stale)
- ``Health``            links -> ground-station link      (plant and ground-station link state, failsafe bits)

Each topic has exactly one writer; readers never mutate it. Scalars are plain floats so that the
control step allocates nothing; the thrust vector is a preallocated numpy array written in place.
Frames: NED earth frame about home, body FRD; angles in rad, theta positive nose-up, psi from north.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["VehicleState", "GuidanceSetpoint", "WrenchSetpoint", "AllocatorStatus", "ThrusterSetpoint",
           "PilotInput", "Health", "N_THRUSTERS", "FAILSAFE_NONE", "FAILSAFE_PLANT", "FAILSAFE_GCS", "FAILSAFE_FAULT",
           "FAILSAFE_NAV"]

N_THRUSTERS = 4  # 0 port, 1 starboard (horizontal, +x); 2 fore, 3 aft (vertical, +z down)


@dataclass(slots=True)
class VehicleState:
    """Navigation state (cf. ODOMETRY, LOCAL_NED -> BODY_FRD)."""
    time_us: int = 0          # vehicle time, us (simulation time in lockstep)
    x: float = 0.0            # north, m
    y: float = 0.0            # east, m
    z: float = 0.0            # down (depth), m
    phi: float = 0.0          # roll, rad
    theta: float = 0.0        # pitch, rad, positive nose-up
    psi: float = 0.0          # yaw, rad, from north toward east, in [-pi, pi]
    u: float = 0.0            # surge, m/s, body
    v: float = 0.0            # sway, m/s, body
    w: float = 0.0            # heave, m/s, body (positive down)
    p: float = 0.0            # roll rate, rad/s
    q: float = 0.0            # pitch rate, rad/s
    r: float = 0.0            # yaw rate, rad/s
    valid: bool = False       # False until the first state arrives, and while the plant is silent


@dataclass(slots=True)
class GuidanceSetpoint:
    """What guidance asks of control (eqs. 2-7)."""
    psi_r: float = 0.0        # reference heading, rad (eq. 2)
    theta_r: float = 0.0      # reference pitch, rad, clamped to +-20 deg (eq. 5, NED sign)
    u_d: float = 0.0          # reference surge speed, m/s (eq. 4)
    z_r: float = 0.0          # reference depth, m (the active waypoint's)
    seq: int = -1             # active waypoint index in the mission (-1: none)
    dist_m: float = 0.0       # planar distance to the active waypoint, m (eq. 3)
    xtrack_m: float = 0.0     # cross-track error to the active leg, m
    station_keeping: bool = False   # at the final waypoint (eq. 7)
    speed_active: bool = False      # False: speed loop off (inside the station-keeping neighbourhood, idle)
    complete: bool = False          # last waypoint accepted


@dataclass(slots=True)
class PilotInput:
    """The pilot's sticks (MANUAL_CONTROL), normalized to [-1, 1]; all zero (neutral) when there is no pilot.

    The link writes it; the core reads it in MANUAL (the sticks are the wrench), guidance in STABILIZE and ALT_HOLD
    (the sticks move the held references at ``yaw_rate_rad_s`` and ``climb_m_s``, on a leash to the vehicle;
    surge is a speed demand). Rates are the link's parameters (PILOT_YAW_RATE, PILOT_CLIMB); the leashes are the
    core's (PILOT_Z_LEASH, PILOT_HDG_LEASH, PILOT_STOP_S).
    """
    surge: float = 0.0        # forward +
    heave: float = 0.0        # up + (ArduSub throttle above its 500 centre)
    yaw: float = 0.0          # to starboard +
    yaw_rate_rad_s: float = 0.0   # full yaw stick, rad/s
    climb_m_s: float = 0.0        # full heave stick, m/s


@dataclass(slots=True)
class WrenchSetpoint:
    """Generalized force demand in the paper's four modes, body FRD."""
    tau1: float = 0.0         # X, surge force, N (horizontal common mode)
    tau3: float = 0.0         # Z, heave force, N, positive down (vertical common mode)
    tau5: float = 0.0         # M, pitch moment, N m, positive nose-up (vertical differential mode)
    tau6: float = 0.0         # N, yaw moment, N m, positive to starboard (horizontal differential mode)


@dataclass(slots=True)
class AllocatorStatus:
    """What allocation could produce; feeds the controllers' anti-windup."""
    tau1: float = 0.0         # achieved modes after eq. (27), mixing and saturation, same units as WrenchSetpoint
    tau3: float = 0.0
    tau5: float = 0.0
    tau6: float = 0.0
    sat_pos_1: bool = False   # demand exceeds the + authority of that mode (integrators must not grow +)
    sat_neg_1: bool = False
    sat_pos_3: bool = False
    sat_neg_3: bool = False
    sat_pos_5: bool = False
    sat_neg_5: bool = False
    sat_pos_6: bool = False
    sat_neg_6: bool = False
    surge_gain: float = 1.0   # eq. (27) factor exp(-beta |tau6|) applied to tau1 (sat_*_1 refer to tau1 after it)


@dataclass(slots=True)
class ThrusterSetpoint:
    """Per-thruster thrust after saturation, and the normalized commands the HIL link sends."""
    time_us: int = 0
    thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(N_THRUSTERS))   # N, within [-85, 120]
    command: np.ndarray = field(default_factory=lambda: np.zeros(N_THRUSTERS))    # [-1, 1]: +1 = 120 N, -1 = -85 N


FAILSAFE_NONE = 0        # Health.failsafe bits: nothing wrong
FAILSAFE_PLANT = 1       # no state from the plant for longer than PLANT_TIMEOUT (wall): zero thrust
FAILSAFE_GCS = 2         # no ground-station HEARTBEAT for longer than the link's timeout (wall)
FAILSAFE_FAULT = 4       # the core's NaN guard tripped (non-finite input): zero thrust
FAILSAFE_NAV = 8         # flying on the filter and the navigation is lost (NAV_FS_*): NAV_FS_ACTION


@dataclass(slots=True)
class Health:
    """Link and failsafe state, read by the ground-station link (HEARTBEAT system_status, SYS_STATUS, STATUSTEXT).

    Each field has one writer: the plant link (``hal/sim.py``) writes the ``plant_*`` fields and the
    FAILSAFE_PLANT / FAILSAFE_FAULT bits, the ground-station link writes ``gcs_*`` and the FAILSAFE_GCS bit.
    """
    plant_ok: bool = False    # a state arrived within PLANT_TIMEOUT (wall seconds); False before the first one
    plant_seen: bool = False  # at least one state has ever arrived
    plant_rx: int = 0         # valid ODOMETRY messages taken from the plant
    plant_bad: int = 0        # malformed or unexpected datagrams from the plant, counted and dropped
    plant_timeouts: int = 0   # silences longer than PLANT_TIMEOUT so far
    plant_dup: int = 0        # duplicate stamps answered from the cache (lockstep retries)
    plant_back: int = 0       # backwards stamps (plant restarted): controllers reset
    gcs_ok: bool = False      # a ground-station HEARTBEAT arrived within the link's timeout
    gcs_bad: int = 0          # malformed or unexpected datagrams from the ground station
    failsafe: int = FAILSAFE_NONE   # FAILSAFE_* bits currently active
    reason: str = ""          # short text of the most recent failsafe change, for STATUSTEXT ("" = none yet)
