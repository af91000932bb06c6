"""Parameters of the autopilot process itself (the loop and the plant link), declared in the one ParamTable.

- ``LOOP_RATE``      control loop rate in wall-clock mode, Hz (lockstep: the plant's rate drives the ticks)
- ``LOOP_SPIN_US``   how long before a deadline the loop stops sleeping and spins, at least, us
- ``LOOP_SPIN_MAX_US`` the most that lead may grow to follow the kernel's wake-up lateness, us (0: fixed lead)
- ``LINK_RATE``      rate of the ground-station link task, Hz (vehicle time; wall time when vehicle time stalls)
- ``PLANT_TIMEOUT``  plant silence (wall time) after which thrust goes to zero and FAILSAFE_PLANT is raised, s

The TOML file spells them ``[LOOP] RATE = 50``, ``[PLANT] TIMEOUT = 1.0`` and so on (``params.py``).
"""
from __future__ import annotations

from firmware_py.config.params import ParamDef, ParamTable

__all__ = ["PROCESS_PARAMS", "declare_process_params"]

PROCESS_PARAMS: tuple[ParamDef, ...] = (
    ParamDef("LOOP_RATE", 50.0, "Hz", 1.0, 1000.0,
             "Control loop rate in wall-clock mode (deadline k = t0 + k/LOOP_RATE). In lockstep each new plant "
             "state is one tick and this is only the nominal period."),
    ParamDef("LOOP_SPIN_US", 250.0, "us", 0.0, 5000.0,
             "The loop sleeps until at least this long before each deadline, then spins: wake-up lateness of a "
             "few us instead of the kernel's 60-1600 us, for this much CPU per tick.", integer=True),
    ParamDef("LOOP_SPIN_MAX_US", 2000.0, "us", 0.0, 20000.0,
             "The lead grows past LOOP_SPIN_US by the online p99 of the kernel's wake-up lateness, up to this "
             "(and at most half the period); 0 or at most LOOP_SPIN_US keeps the lead fixed.", integer=True),
    ParamDef("LINK_RATE", 50.0, "Hz", 10.0, 500.0,
             "Rate of the ground-station link task (receive, protocols, telemetry due), in vehicle time; on the "
             "wall clock as well whenever vehicle time moves slower."),
    ParamDef("PLANT_TIMEOUT", 1.0, "s", 0.05, 60.0,
             "Plant silence (wall time, also in lockstep) after which thrust goes to zero and the plant failsafe "
             "is raised; the next new state clears it."),
)


def declare_process_params(table: ParamTable) -> None:
    """Append the process parameters to ``table`` (after the core's, so their indices follow)."""
    table.declare(PROCESS_PARAMS)
