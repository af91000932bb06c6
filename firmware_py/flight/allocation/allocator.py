"""Control allocation: the exponential law (eq. 27), mixing onto the four thrusters, asymmetric saturation.

- Modes (docs/architecture.md): X = T0 + T1, N = b (T0 - T1); Z = T2 + T3, M = a (T3 - T2).
- Exponential law: tau1' = tau1 exp(-beta |tau6|) (eq. 27): surge yields to a large yaw demand.
- Each pair is mixed as common c = mode/2 and differential d = moment/(2 arm): T = c +- d.
- Saturation to [-rev, +fwd] per thruster with the differential (heading, pitch) demand kept first:
  |d| is limited to (fwd + rev)/2, then the common mode is shifted into [-rev + |d|, fwd - |d|]
  (docs/control.md). Unsaturated demands are reproduced exactly.
- ``AllocatorStatus``: the achieved modes and, per mode, whether the demand exceeded the + or - authority
  (for tau1: whether tau1' was cut), and the eq. (27) factor; the controllers use them for anti-windup. Commands: thrust/fwd when >= 0, thrust/rev when < 0.

Usage::

    alloc = Allocator(a_m=0.8, b_m=0.3, fwd_n=120.0, rev_n=85.0, beta=0.05)
    alloc.allocate(wrench, status, out)       # allocation-free
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py.flight.topics import AllocatorStatus, ThrusterSetpoint, WrenchSetpoint

__all__ = ["Allocator", "exp_law", "mix_pair"]


def exp_law(tau1: float, tau6: float, beta: float) -> float:
    """tau1' = tau1 exp(-beta |tau6|) (eq. 27); beta in 1/(N m)."""
    return tau1 * math.exp(-beta * abs(tau6))


def mix_pair(common_n: float, diff_n: float, lo_n: float, hi_n: float):
    """Saturate one thruster pair, differential first: returns (c, d) with c +- d inside [lo, hi].

    ``common_n`` is the per-thruster common thrust, ``diff_n`` the per-thruster differential (N).
    """
    dmax = 0.5 * (hi_n - lo_n)
    d = diff_n
    if d > dmax:
        d = dmax
    elif d < -dmax:
        d = -dmax
    ad = abs(d)
    c = common_n
    if c > hi_n - ad:
        c = hi_n - ad
    elif c < lo_n + ad:
        c = lo_n + ad
    return c, d


class Allocator:
    """Wrench demand (four modes) -> per-thruster thrust and normalized command, with saturation feedback."""

    def __init__(self, a_m: float = 0.8, b_m: float = 0.3, fwd_n: float = 120.0, rev_n: float = 85.0,
                 beta: float = 0.0) -> None:
        self.a = float(a_m)       # vertical thrusters' arm, m
        self.b = float(b_m)       # horizontal thrusters' arm, m
        self.fwd = float(fwd_n)   # forward limit per thruster, N (positive)
        self.rev = float(rev_n)   # reverse limit per thruster, N (positive magnitude)
        self.beta = float(beta)   # eq. (27), 1/(N m)
        self._th_arr = None       # the output arrays last written, and memoryviews on them: writing a float
        self._cmd_arr = None      # through a memoryview costs half a numpy item assignment, allocation-free
        self._th = None
        self._cmd = None

    def _bind(self, out: ThrusterSetpoint) -> None:
        """Slow path (first call, or new arrays): views on the output arrays."""
        for arr in (out.thrust_n, out.command):
            if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.shape == (4,)
                    and arr.flags.c_contiguous and arr.flags.writeable):
                raise ValueError("ThrusterSetpoint arrays must be writeable float64 arrays of 4")
        self._th_arr, self._cmd_arr = out.thrust_n, out.command
        self._th, self._cmd = memoryview(out.thrust_n), memoryview(out.command)

    def authority(self) -> tuple[float, float, float, float]:
        """Largest achievable |tau6| and |tau5| and the tau1/tau3 range ends (min, max) with no moment."""
        dmax = 0.5 * (self.fwd + self.rev)
        return 2.0 * self.b * dmax, 2.0 * self.a * dmax, -2.0 * self.rev, 2.0 * self.fwd

    def allocate(self, w: WrenchSetpoint, status: AllocatorStatus, out: ThrusterSetpoint) -> None:
        """Thrusts for the demand ``w`` into ``out``, achieved modes and saturation flags into ``status``."""
        hi = self.fwd
        lo = -self.rev
        dmax = 0.5 * (hi - lo)
        b = self.b
        a = self.a
        tau1 = w.tau1
        tau3 = w.tau3
        tau5 = w.tau5
        tau6 = w.tau6
        gain = math.exp(-self.beta * abs(tau6))
        tau1p = tau1 * gain                                      # eq. (27)
        # horizontal pair: X = T0 + T1, N = b (T0 - T1); the flags record which limit cut which mode
        sp1 = sn1 = sp6 = sn6 = False
        d = tau6 / (2.0 * b)
        if d > dmax:
            d = dmax
            sp6 = True
        elif d < -dmax:
            d = -dmax
            sn6 = True
        ad = abs(d)
        c = 0.5 * tau1p
        if c > hi - ad:
            c = hi - ad
            sp1 = True
        elif c < lo + ad:
            c = lo + ad
            sn1 = True
        t0 = c + d
        t1 = c - d
        status.tau1 = 2.0 * c
        status.tau6 = 2.0 * b * d
        # vertical pair: Z = T2 + T3, M = a (T3 - T2)
        sp3 = sn3 = sp5 = sn5 = False
        d = tau5 / (2.0 * a)
        if d > dmax:
            d = dmax
            sp5 = True
        elif d < -dmax:
            d = -dmax
            sn5 = True
        ad = abs(d)
        c = 0.5 * tau3
        if c > hi - ad:
            c = hi - ad
            sp3 = True
        elif c < lo + ad:
            c = lo + ad
            sn3 = True
        t2 = c - d
        t3 = c + d
        status.tau3 = 2.0 * c
        status.tau5 = 2.0 * a * d
        # feedback for anti-windup: the side on which each demand was cut (for tau1: tau1' of eq. 27)
        status.surge_gain = gain
        status.sat_pos_1 = sp1
        status.sat_neg_1 = sn1
        status.sat_pos_3 = sp3
        status.sat_neg_3 = sn3
        status.sat_pos_5 = sp5
        status.sat_neg_5 = sn5
        status.sat_pos_6 = sp6
        status.sat_neg_6 = sn6
        if out.thrust_n is not self._th_arr or out.command is not self._cmd_arr:
            self._bind(out)
        th = self._th
        cmd = self._cmd
        th[0] = t0
        th[1] = t1
        th[2] = t2
        th[3] = t3
        rev = self.rev
        cmd[0] = t0 / hi if t0 >= 0.0 else t0 / rev
        cmd[1] = t1 / hi if t1 >= 0.0 else t1 / rev
        cmd[2] = t2 / hi if t2 >= 0.0 else t2 / rev
        cmd[3] = t3 / hi if t3 >= 0.0 else t3 / rev

    @staticmethod
    def zero(status: AllocatorStatus, out: ThrusterSetpoint) -> None:
        """Exactly zero thrust and command; achieved modes zero; no saturation."""
        status.tau1 = status.tau3 = status.tau5 = status.tau6 = 0.0
        status.surge_gain = 1.0
        status.sat_pos_1 = status.sat_neg_1 = status.sat_pos_3 = status.sat_neg_3 = False
        status.sat_pos_5 = status.sat_neg_5 = status.sat_pos_6 = status.sat_neg_6 = False
        th = out.thrust_n
        cmd = out.command
        th[0] = th[1] = th[2] = th[3] = 0.0
        cmd[0] = cmd[1] = cmd[2] = cmd[3] = 0.0
