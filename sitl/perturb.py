"""Plant perturbations for robustness campaigns: a time-varying ocean current and thruster faults.

Everything here is off by default; a plant without a ``PlantPerturbation`` (the HIL server's default) is the
nominal plant bit for bit. Thruster lag is not here: it is the vehicle file's ``time_constant_s``, its exact
solution over each step taken by ``sitl.integrate.Rk4``.

- ``GaussMarkovCurrent``: a constant horizontal current (speed, the direction it flows toward, degrees from
  north toward east) plus a first-order Gauss-Markov component on each horizontal axis,
  ``b_dot = -b / tau + w``, advanced once per control period with its exact discretization
  ``b <- a b + sigma sqrt(1 - a^2) n``, ``a = exp(-dt / tau)``, ``n ~ N(0, 1)``. For small dt this is the
  Euler-Maruyama step with the noise scaled by sqrt(dt) (``sigma sqrt(2 dt / tau) n``); unlike it, the
  stationary standard deviation (``sigma``) and the correlation time (``tau``) are exact for every step size.
  The component starts from its stationary distribution.
- ``PlantPerturbation``: the current (set into the vehicle model once per control period) and per-thruster
  efficiency (the delivered thrust is the commanded one times the efficiency), one thruster failing at a given
  time (from then on it delivers ``fail_efficiency`` of its command, 0 = dead).

Usage::

    pert = PlantPerturbation(current=GaussMarkovCurrent(0.2, 90.0, 0.05, 60.0, rng),
                             efficiency=(1.0, 0.8, 1.0, 1.0), fail_thruster=2, fail_time_s=40.0)
    # each control period, before integrating it with the thrust ``thrust`` (N, 4, written in place):
    pert.apply(t_s, period_s, auv, thrust)
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["GaussMarkovCurrent", "PlantPerturbation"]


class GaussMarkovCurrent:
    """Constant current plus a first-order Gauss-Markov component per horizontal axis (see module docstring).

    Parameters
    ----------
    speed_m_s : float
        Speed of the constant part, m/s (>= 0).
    direction_deg : float
        Direction the constant part flows toward, degrees from north toward east.
    sigma_m_s : float
        Stationary standard deviation of each horizontal Gauss-Markov component, m/s (0: constant current).
    tau_s : float
        Correlation time of the Gauss-Markov component, s (> 0).
    rng : numpy.random.Generator, optional
        The noise source (needed when ``sigma_m_s`` > 0).
    """

    def __init__(self, speed_m_s: float, direction_deg: float, sigma_m_s: float = 0.0, tau_s: float = 60.0,
                 rng: np.random.Generator | None = None):
        for name, v in (("speed_m_s", speed_m_s), ("direction_deg", direction_deg), ("sigma_m_s", sigma_m_s),
                        ("tau_s", tau_s)):
            if not math.isfinite(v):
                raise ValueError(f"current {name} must be finite, got {v!r}")
        if speed_m_s < 0.0 or sigma_m_s < 0.0 or tau_s <= 0.0:
            raise ValueError("current speed and sigma must be >= 0 and tau > 0")
        if sigma_m_s > 0.0 and rng is None:
            raise ValueError("a Gauss-Markov current needs a random generator")
        d = math.radians(direction_deg)
        self.mean_n = speed_m_s * math.cos(d)
        self.mean_e = speed_m_s * math.sin(d)
        self.sigma = float(sigma_m_s)
        self.tau = float(tau_s)
        self.rng = rng
        self._dt = -1.0
        self._a = self._b = 0.0
        if self.sigma > 0.0:
            self.gm_n, self.gm_e = (float(v) for v in rng.normal(0.0, self.sigma, 2))   # stationary start
        else:
            self.gm_n = self.gm_e = 0.0

    def step(self, dt_s: float) -> tuple[float, float]:
        """Advance the Gauss-Markov part by ``dt_s`` and return the current (north, east), m/s."""
        if self.sigma > 0.0:
            if dt_s != self._dt:
                self._dt = dt_s
                self._a = math.exp(-dt_s / self.tau)
                self._b = self.sigma * math.sqrt(1.0 - self._a * self._a)
            n0, n1 = self.rng.standard_normal(2).tolist()
            self.gm_n = self._a * self.gm_n + self._b * n0
            self.gm_e = self._a * self.gm_e + self._b * n1
        return self.mean_n + self.gm_n, self.mean_e + self.gm_e

    @property
    def now(self) -> tuple[float, float]:
        return self.mean_n + self.gm_n, self.mean_e + self.gm_e


class PlantPerturbation:
    """The perturbations applied to the plant once per control period (see module docstring).

    Parameters
    ----------
    current : GaussMarkovCurrent or None
    efficiency : 4 floats in [0, 1.5], the delivered fraction of each thruster's command
    fail_thruster : index 0..3 of the thruster that fails, or -1 for none
    fail_time_s : simulation time it fails at, s
    fail_efficiency : what the failed thruster still delivers (0 = dead)
    """

    def __init__(self, current: GaussMarkovCurrent | None = None, efficiency=(1.0, 1.0, 1.0, 1.0),
                 fail_thruster: int = -1, fail_time_s: float = math.inf, fail_efficiency: float = 0.0):
        eff = [float(e) for e in efficiency]
        if len(eff) != 4 or not all(math.isfinite(e) and 0.0 <= e <= 1.5 for e in eff):
            raise ValueError(f"thruster efficiency must be 4 values in [0, 1.5], got {efficiency!r}")
        if fail_thruster not in (-1, 0, 1, 2, 3):
            raise ValueError(f"fail_thruster must be -1 or 0..3, got {fail_thruster!r}")
        self.current = current
        self.efficiency = eff
        self.fail_thruster = int(fail_thruster)
        self.fail_time_s = float(fail_time_s)
        self.fail_efficiency = float(fail_efficiency)
        self.failed = False
        self._scaled = any(e != 1.0 for e in eff) or self.fail_thruster >= 0

    def apply(self, t_s: float, period_s: float, auv, thrust: np.ndarray) -> None:
        """Before integrating the control period [t_s, t_s + period_s]: set the current into ``auv`` and scale
        the commanded thrust ``thrust`` (N, 4 values, in place) by the thrusters' efficiency."""
        cur = self.current
        if cur is not None:
            vn, ve = cur.step(period_s)
            auv.current_ned = (vn, ve, 0.0)
        if self._scaled:
            eff = self.efficiency
            if self.fail_thruster >= 0 and not self.failed and t_s >= self.fail_time_s:
                self.failed = True
                eff[self.fail_thruster] = eff[self.fail_thruster] * self.fail_efficiency
            thrust[0] = thrust.item(0) * eff[0]
            thrust[1] = thrust.item(1) * eff[1]
            thrust[2] = thrust.item(2) * eff[2]
            thrust[3] = thrust.item(3) * eff[3]
