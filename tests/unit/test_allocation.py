"""Allocation: eq. (27), exact mixing, asymmetric saturation with differential priority, feedback flags."""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.flight.allocation.allocator import Allocator, exp_law, mix_common, mix_diff, mix_pair
from firmware_py.flight.topics import AllocatorStatus, ThrusterSetpoint, WrenchSetpoint

A, B = 0.9, 0.5


def run(tau1=0.0, tau3=0.0, tau5=0.0, tau6=0.0, beta=0.0):
    al = Allocator(a_m=A, b_m=B, fwd_n=120.0, rev_n=85.0, beta=beta)
    st, out = AllocatorStatus(), ThrusterSetpoint()
    al.allocate(WrenchSetpoint(tau1=tau1, tau3=tau3, tau5=tau5, tau6=tau6), st, out)
    return st, out


def flags(st):
    return tuple(getattr(st, f"sat_{s}_{k}") for k in (1, 3, 5, 6) for s in ("pos", "neg"))


def test_exponential_law_values():
    assert exp_law(100.0, 50.0, 0.0) == 100.0
    assert exp_law(100.0, 50.0, 0.02) == pytest.approx(100.0 / math.e)
    assert exp_law(100.0, -50.0, 0.02) == exp_law(100.0, 50.0, 0.02)       # |tau6|
    assert exp_law(-40.0, 10.0, 0.1) == pytest.approx(-40.0 * math.exp(-1.0))
    st, out = run(tau1=100.0, tau6=25.0, beta=0.02)                          # eq. (27) inside the allocator
    assert st.tau1 == pytest.approx(100.0 * math.exp(-0.5)) and st.surge_gain == pytest.approx(math.exp(-0.5))
    assert not any(flags(st))                                               # a cut by design is not saturation


def test_mixing_is_exact_when_unsaturated():
    rng = np.random.default_rng(7)
    for _ in range(200):
        t0, t1, t2, t3 = rng.uniform(-85, 120, 4)
        tau1, tau6 = t0 + t1, B * (t0 - t1)
        tau3, tau5 = t2 + t3, A * (t3 - t2)
        st, out = run(tau1, tau3, tau5, tau6)
        assert np.allclose(out.thrust_n, [t0, t1, t2, t3], atol=1e-9)
        assert (st.tau1, st.tau3, st.tau5, st.tau6) == pytest.approx((tau1, tau3, tau5, tau6), abs=1e-9)
        assert not any(flags(st))


def test_signs_follow_the_architecture():
    st, out = run(tau6=10.0)                  # yaw to starboard: port pushes ahead, starboard astern
    assert out.thrust_n[0] == pytest.approx(10.0) and out.thrust_n[1] == pytest.approx(-10.0)
    st, out = run(tau5=18.0)                  # nose up: aft thruster pushes down, fore up
    assert out.thrust_n[3] == pytest.approx(10.0) and out.thrust_n[2] == pytest.approx(-10.0)
    st, out = run(tau3=50.0)                  # heave down: both vertical thrusters push +z
    assert list(out.thrust_n[2:]) == [25.0, 25.0]


def test_asymmetric_saturation_and_commands():
    st, out = run(tau1=400.0, tau3=-400.0)
    assert list(out.thrust_n) == [120.0, 120.0, -85.0, -85.0]
    assert list(out.command) == [1.0, 1.0, -1.0, -1.0]
    assert (st.tau1, st.tau3) == (240.0, -170.0)
    assert st.sat_pos_1 and not st.sat_neg_1 and st.sat_neg_3 and not st.sat_pos_3
    st, out = run(tau1=-60.0, tau3=120.0)
    assert list(out.command) == pytest.approx([-30 / 85, -30 / 85, 0.5, 0.5])


def test_differential_demand_is_kept_first_and_the_common_mode_shifted():
    # 200 N surge with 60 N per thruster of yaw: 100 +- 60 would put port at 160 N
    st, out = run(tau1=200.0, tau6=2 * B * 60.0)
    assert list(out.thrust_n[:2]) == pytest.approx([120.0, 0.0])
    assert st.tau6 == pytest.approx(2 * B * 60.0) and not (st.sat_pos_6 or st.sat_neg_6)
    assert st.tau1 == pytest.approx(120.0) and st.sat_pos_1
    # pure yaw beyond the reverse limit: the pair shifts forward to keep the moment
    st, out = run(tau6=2 * B * 100.0)
    assert list(out.thrust_n[:2]) == pytest.approx([115.0, -85.0])
    assert st.tau6 == pytest.approx(2 * B * 100.0) and st.tau1 == pytest.approx(30.0) and st.sat_neg_1
    # differential beyond what the pair can ever give: limited to (120 + 85) / 2 per thruster, common at 17.5
    st, out = run(tau1=-50.0, tau5=-2 * A * 150.0)
    assert list(out.thrust_n[2:]) == pytest.approx([120.0, -85.0])
    assert st.tau5 == pytest.approx(-2 * A * 102.5) and st.sat_neg_5 and st.tau3 == pytest.approx(35.0)
    assert st.sat_pos_3 is False and st.sat_neg_3 is True        # demand 0 N, got +35 N


def test_mix_pair_function():
    assert mix_pair(10.0, 5.0, -85.0, 120.0) == (10.0, 5.0)
    assert mix_pair(200.0, -30.0, -85.0, 120.0) == (90.0, -30.0)
    assert mix_pair(0.0, 200.0, -85.0, 120.0) == (17.5, 102.5)


def test_outputs_stay_within_limits_for_any_demand():
    rng = np.random.default_rng(11)
    for _ in range(500):
        d = rng.normal(0, 300, 4)
        st, out = run(*d, beta=rng.uniform(0, 0.05))
        assert np.all(out.thrust_n <= 120.0 + 1e-9) and np.all(out.thrust_n >= -85.0 - 1e-9)
        assert np.all(np.abs(out.command) <= 1.0 + 1e-12)
        # the achieved modes are exactly what the thrusts produce
        t = out.thrust_n
        assert st.tau1 == pytest.approx(t[0] + t[1]) and st.tau6 == pytest.approx(B * (t[0] - t[1]))
        assert st.tau3 == pytest.approx(t[2] + t[3]) and st.tau5 == pytest.approx(A * (t[3] - t[2]))


def test_zero_is_exact():
    st, out = run(tau1=100.0, tau6=300.0)
    Allocator.zero(st, out)
    assert list(out.thrust_n) == [0.0] * 4 and list(out.command) == [0.0] * 4 and not any(flags(st))


def test_exp_law_boundaries():
    for tau6 in (0.0, 1e-300, 61.5, -61.5, 1e6):
        assert exp_law(87.0, tau6, 0.0) == 87.0                  # beta = 0: no cut at all
    assert exp_law(1.0, 0.0, 0.05) == 1.0                        # no yaw demand: no cut
    assert exp_law(1.0, 1e6, 0.05) == 0.0                        # a huge yaw demand: all surge yields
    assert exp_law(0.0, 40.0, 0.05) == 0.0 and exp_law(-10.0, 0.0, 0.05) == -10.0
    assert exp_law(1.0, -20.0, 0.05) == exp_law(1.0, 20.0, 0.05) == pytest.approx(math.exp(-1.0))


@pytest.mark.parametrize("common, diff, c, d", [
    (120.0, 0.0, 120.0, 0.0), (121.0, 0.0, 120.0, 0.0), (-85.0, 0.0, -85.0, 0.0), (-86.0, 0.0, -85.0, 0.0),
    (0.0, 102.5, 17.5, 102.5), (0.0, -102.5, 17.5, -102.5),      # full differential: the common mode pinned
    (0.0, 300.0, 17.5, 102.5), (-50.0, -300.0, 17.5, -102.5),
    (110.0, 10.0, 110.0, 10.0), (111.0, 10.0, 110.0, 10.0), (-75.0, 10.0, -75.0, 10.0), (-76.0, -10.0, -75.0, -10.0),
    (1e9, -1e9, 17.5, -102.5), (-1e9, 1e9, 17.5, 102.5),
])
def test_mix_pair_saturates_at_the_plus_120_and_minus_85_limits(common, diff, c, d):
    assert mix_pair(common, diff, -85.0, 120.0) == (c, d)
    assert mix_diff(diff, -85.0, 120.0) == d and mix_common(common, d, -85.0, 120.0) == c
    assert -85.0 <= c - d <= 120.0 and -85.0 <= c + d <= 120.0
    # the allocator flies the same two steps: its thrusts and flags agree
    st, out = run(tau1=2 * common, tau6=2 * B * diff)
    assert (out.thrust_n[0], out.thrust_n[1]) == (pytest.approx(c + d), pytest.approx(c - d))
    assert st.sat_pos_1 == (c < common) and st.sat_neg_1 == (c > common)
    assert st.sat_pos_6 == (d < diff) and st.sat_neg_6 == (d > diff)
