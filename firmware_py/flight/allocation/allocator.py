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

__all__ = ["Allocator", "exp_law", "mix_diff", "mix_common", "mix_pair"]


def exp_law(tau1: float, tau6: float, beta: float) -> float:
    """tau1' = tau1 exp(-beta |tau6|) (eq. 27); beta in 1/(N m). ``exp_law(1.0, tau6, beta)`` is the factor."""
    return tau1 * math.exp(-beta * (tau6 if tau6 >= 0.0 else -tau6))


def mix_diff(diff_n: float, lo_n: float, hi_n: float) -> float:
    """The differential thrust of a pair, limited to +-(hi - lo)/2 so that c +- d can fit (moment first), N."""
    dmax = 0.5 * (hi_n - lo_n)
    if diff_n > dmax:
        return dmax
    if diff_n < -dmax:
        return -dmax
    return diff_n


def mix_common(common_n: float, d_n: float, lo_n: float, hi_n: float) -> float:
    """The common thrust of a pair shifted into [lo + |d|, hi - |d|] (``d_n`` from ``mix_diff``), N."""
    ad = d_n if d_n >= 0.0 else -d_n
    if common_n > hi_n - ad:
        return hi_n - ad
    if common_n < lo_n + ad:
        return lo_n + ad
    return common_n


def mix_pair(common_n: float, diff_n: float, lo_n: float, hi_n: float) -> tuple[float, float]:
    """Saturate one thruster pair, differential first: returns (c, d) with c +- d inside [lo, hi].

    ``common_n`` is the per-thruster common thrust, ``diff_n`` the per-thruster differential (N). The same
    two steps ``Allocator.allocate`` flies, ``mix_diff`` then ``mix_common`` (it calls them one by one: a
    tuple per call would allocate in the step).
    """
    d = mix_diff(diff_n, lo_n, hi_n)
    return mix_common(common_n, d, lo_n, hi_n), d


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
        rev = self.rev
        lo = -rev
        b2 = 2.0 * self.b                 # the arms doubled, once: N = b (T0 - T1) = 2 b d, M = 2 a d
        a2 = 2.0 * self.a
        tau6 = w.tau6
        gain = exp_law(1.0, tau6, self.beta)                   # eq. (27): tau1' = gain tau1
        c_in = 0.5 * (w.tau1 * gain)
        # horizontal pair: X = T0 + T1, N = b (T0 - T1); a limit that cut a mode shows as output != input
        d_in = tau6 / b2
        d = mix_diff(d_in, lo, hi)
        c = mix_common(c_in, d, lo, hi)
        t0 = c + d
        t1 = c - d
        status.tau1 = 2.0 * c
        status.tau6 = b2 * d
        # the flags: nothing cut (the usual case) is one float == test; a comparison stored as a bool, as in
        # the else branches, takes CPython 3.11's generic path (20 ns more per pair). A NaN fails ==: both False.
        if d == d_in:
            status.sat_pos_6 = status.sat_neg_6 = False
        else:
            status.sat_pos_6 = d < d_in
            status.sat_neg_6 = d > d_in
        if c == c_in:
            status.sat_pos_1 = status.sat_neg_1 = False
        else:
            status.sat_pos_1 = c < c_in
            status.sat_neg_1 = c > c_in
        # vertical pair: Z = T2 + T3, M = a (T3 - T2)
        c_in = 0.5 * w.tau3
        d_in = w.tau5 / a2
        d = mix_diff(d_in, lo, hi)
        c = mix_common(c_in, d, lo, hi)
        t2 = c - d
        t3 = c + d
        status.tau3 = 2.0 * c
        status.tau5 = a2 * d
        if d == d_in:
            status.sat_pos_5 = status.sat_neg_5 = False
        else:
            status.sat_pos_5 = d < d_in
            status.sat_neg_5 = d > d_in
        if c == c_in:
            status.sat_pos_3 = status.sat_neg_3 = False
        else:
            status.sat_pos_3 = c < c_in
            status.sat_neg_3 = c > c_in
        status.surge_gain = gain          # for anti-windup: sat_*_1 refer to tau1' of eq. (27)
        if out.thrust_n is not self._th_arr or out.command is not self._cmd_arr:
            self._bind(out)
        th = self._th
        cmd = self._cmd
        th[0] = t0
        th[1] = t1
        th[2] = t2
        th[3] = t3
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
