"""Guidance: eqs. (2)-(7) in closed form, mission sequencing, the reached event, station keeping."""
from __future__ import annotations

import math

import pytest

from firmware_py.flight.guidance.los import (G_HOLD, Guidance, accepted, diving_los, los_heading, speed_law,
                                      wrap_pi)
from firmware_py.flight.topics import GuidanceSetpoint, VehicleState

DEG = math.pi / 180.0


@pytest.mark.parametrize("dx, dy, expected_deg", [
    (10, 0, 0), (0, 10, 90), (-10, 0, 180), (0, -10, -90),       # north, east, south, west
    (10, 10, 45), (-10, 10, 135), (-10, -10, -135), (10, -10, -45),   # the four quadrants
    (-10, 1e-9, 180), (-10, -1e-9, -180),                        # either side of +-pi
])
def test_los_heading_four_quadrants_and_across_pi(dx, dy, expected_deg):
    x, y = 3.0, -7.0
    assert los_heading(x, y, x + dx, y + dy) == pytest.approx(expected_deg * DEG, abs=1e-9)


def test_speed_law_limits_and_shape():
    k_u, k_s = 0.8, 2.0
    assert speed_law(0.0, k_u, k_s) == 0.0
    assert speed_law(k_s, k_u, k_s) == pytest.approx(k_u / 3.0)        # asin(1/2) * 2/pi = 1/3
    assert speed_law(1e9, k_u, k_s) == pytest.approx(k_u, rel=1e-4)
    values = [speed_law(d, k_u, k_s) for d in (0.1, 1, 2, 5, 10, 50, 100)]
    assert values == sorted(values) and all(0 < v < k_u for v in values)
    # larger k_s: slower at the same distance
    assert speed_law(5.0, k_u, 5.0) < speed_law(5.0, k_u, 1.0)


def test_diving_los_sign_clamp_and_planar_distance():
    tmax = 20 * DEG
    # deeper waypoint 10 m ahead and 3 m down: nose down by atan(0.3)
    assert diving_los(0.0, 3.0, 10.0, tmax) == pytest.approx(-math.atan(0.3))
    assert diving_los(3.0, 0.0, 10.0, tmax) == pytest.approx(math.atan(0.3))    # shallower: nose up
    assert diving_los(0.0, 10.0, 22.36, tmax) == pytest.approx(-tmax)           # Table 1 leg 1: 24 deg, clamped
    assert diving_los(10.0, 0.0, 1.0, tmax) == pytest.approx(tmax)
    assert diving_los(3.0, 3.0, 0.0, tmax) == 0.0                               # at depth over the waypoint
    assert diving_los(0.0, 1.0, 0.0, tmax) == pytest.approx(-tmax)              # over it, too shallow
    # an east-west leg has x_k - x = 0: the planar distance keeps the glide path defined
    g = _guidance([(0.0, 30.0, 10.0)])
    sp = _update(g, x=0.0, y=0.0, z=0.0)
    assert sp.theta_r == pytest.approx(-math.atan(10.0 / 30.0))
    assert sp.psi_r == pytest.approx(90 * DEG)


def test_acceptance_needs_circle_and_depth():
    assert accepted(4.0, 0.5, 4.8, 1.0)
    assert accepted(4.8, 0.0, 4.8, 1.0)                  # on the circle (eq. 3 is <=)
    assert not accepted(4.81, 0.0, 4.8, 1.0)
    assert not accepted(1.0, 1.0, 4.8, 1.0)              # eq. (6) depth test is strict
    assert not accepted(0.0, -3.0, 4.8, 1.0)


@pytest.mark.parametrize("a_deg, expected_deg", [
    (0, 0), (179, 179), (181, -179), (-181, 179), (340, -20), (-340, 20), (540, 180), (720 + 30, 30),
    (-720 - 30, -30),
])
def test_yaw_error_wrap(a_deg, expected_deg):
    assert wrap_pi(a_deg * DEG) == pytest.approx(expected_deg * DEG, abs=1e-12)


def test_yaw_error_wrap_takes_the_short_way_across_pi():
    # reference 170 deg, heading -170 deg: 20 deg to the left (negative), not 340 to the right
    assert wrap_pi(170 * DEG - (-170 * DEG)) == pytest.approx(-20 * DEG)


# ----- sequencing -----

def _guidance(items, **attrs) -> Guidance:
    g = Guidance()
    g.radius_default = 4.8
    for k, v in attrs.items():
        setattr(g, k, v)
    g.set_mission([tuple(it) + (0.0, 0.0) if len(it) == 3 else tuple(it) for it in items])
    g.start_mission(VehicleState())
    return g


def _update(g: Guidance, x=0.0, y=0.0, z=0.0, psi=0.0, dt=0.02, sp=None) -> GuidanceSetpoint:
    st = VehicleState(x=x, y=y, z=z, psi=psi, valid=True)
    sp = sp or GuidanceSetpoint()
    g.update(st, sp, dt)
    return sp


def test_circle_switching_in_order_with_one_event_each():
    g = _guidance([(10, 0, 0), (10, 10, 0), (0, 10, 0)])
    sp = _update(g, 0, 0)
    assert (sp.seq, g.reached_count) == (0, 0) and sp.u_d > 0 and sp.psi_r == pytest.approx(0.0)
    sp = _update(g, 5.3, 0)                       # 4.7 m away: inside
    assert (g.reached_count, g.last_reached_seq, sp.seq) == (1, 0, 1)
    assert sp.psi_r == pytest.approx(math.atan2(10, 10 - 5.3))     # already steering to the next
    _update(g, 5.3, 0)
    assert g.reached_count == 1                   # the event fires once
    sp = _update(g, 10, 6)
    assert (g.reached_count, g.last_reached_seq, sp.seq) == (2, 1, 2) and not sp.complete
    sp = _update(g, 3, 10)
    assert (g.reached_count, g.last_reached_seq, sp.seq) == (3, 2, 2)
    assert sp.complete and sp.station_keeping and g.complete


def test_acceptance_needs_depth_and_speed_law_drives_u_d():
    g = _guidance([(10, 0, 10), (30, 0, 10)], k_u=0.8, k_s=1.0)
    sp = _update(g, 8, 0, z=5)                    # inside the circle, 5 m too shallow
    assert g.reached_count == 0 and sp.seq == 0
    assert sp.theta_r == pytest.approx(-20 * DEG)  # nose down, clamped
    assert sp.u_d == pytest.approx(speed_law(2.0, 0.8, 1.0))
    sp = _update(g, 8, 0, z=9.2)
    assert g.reached_count == 1 and sp.seq == 1


def test_hold_time_keeps_station_then_advances():
    g = Guidance()
    g.radius_default = 2.0
    g.set_mission([(10, 0, 0, 1.0, 0.5), (20, 0, 0, 0.0, 0.0)])   # 1 m circle, hold 0.5 s
    g.start_mission(VehicleState())
    sp = _update(g, 9.5, 0)
    assert g.reached_count == 1 and sp.seq == 0 and not sp.complete
    for _ in range(20):
        sp = _update(g, 9.5, 0, dt=0.02)          # 0.4 s
    assert sp.seq == 0 and sp.u_d == 0.0
    for _ in range(6):
        sp = _update(g, 9.5, 0, dt=0.02)
    assert sp.seq == 1 and sp.u_d > 0


def test_station_keeping_hysteresis_and_arrival():
    g = _guidance([(0, 0, 5)], k_u=0.8, k_s=1.0, sk_hyst=1.0)
    sp = _update(g, 3.0, 0, z=5, psi=1.0)           # accepted, inside the neighbourhood (4.8 m)
    assert g.complete and g.inside and sp.station_keeping
    assert sp.u_d == 0.0 and sp.psi_r == pytest.approx(1.0) and sp.theta_r == 0.0 and sp.z_r == 5
    sp = _update(g, 5.5, 0, z=5, psi=0.3)           # past the radius but inside the hysteresis band
    assert g.inside and sp.u_d == 0.0 and sp.psi_r == pytest.approx(1.0)
    sp = _update(g, 5.9, 0, z=5)                    # beyond radius + hysteresis: outside
    assert not g.inside and sp.u_d > 0.0 and sp.psi_r == pytest.approx(math.pi)
    sp = _update(g, 5.0, 0, z=5)                    # coming back, still outside: speed > 0 at the boundary
    assert not g.inside and sp.u_d == pytest.approx(speed_law(5.0 - 4.8 + 1.0, 0.8, 1.0))
    sp = _update(g, 4.8, 0, z=5, psi=2.0)           # at the radius: inside again, heading held from here
    assert g.inside and sp.u_d == 0.0 and sp.psi_r == pytest.approx(2.0)


def test_station_keeping_brake_flag_selects_speed_loop_state():
    g = _guidance([(0, 0, 0)], sk_brake=True)
    assert _update(g, 1, 0).speed_active
    g = _guidance([(0, 0, 0)], sk_brake=False)
    assert not _update(g, 1, 0).speed_active


def test_hold_mode_keeps_about_a_point():
    g = Guidance()
    g.radius_default = 4.8
    g.start_hold(VehicleState(x=1, y=1, z=3, psi=0.5), 1, 1, 3)
    assert g.mode == G_HOLD and g.inside
    sp = _update(g, 2, 1, z=3)
    assert sp.u_d == 0.0 and sp.psi_r == pytest.approx(0.5) and sp.z_r == 3 and sp.seq == -1
    sp = _update(g, 10, 1, z=3)
    assert sp.u_d > 0 and sp.psi_r == pytest.approx(math.pi)


def test_cross_track_error_sign():
    g = _guidance([(10, 0, 0)])
    assert _update(g, 2, 1.5).xtrack_m == pytest.approx(1.5)     # east of a northbound leg: right
    assert _update(g, 2, -0.5).xtrack_m == pytest.approx(-0.5)


def test_set_mission_refuses_bad_items_and_too_many():
    g = Guidance()
    with pytest.raises(ValueError):
        g.set_mission([(0, 0, math.nan, 0, 0)])
    with pytest.raises(ValueError):
        g.set_mission([(0, 0, 0, -1, 0)])
    with pytest.raises(ValueError):
        g.set_mission([(0, 0, 0, 0, 0)] * 257)
    g.set_mission([(float(i), 0, 0, 0, 0) for i in range(256)])
    assert g.n == 256 and g.item(255)[0] == 255.0


# ----- boundary cases, on the functions the step calls (tests/unit/test_core.py checks that it calls them) -----

def test_boundaries_exactly_at_the_radius_and_the_depth_tolerance():
    r, tol = 4.8, 1.0
    assert accepted(r, 0.0, r, tol) and not accepted(math.nextafter(r, math.inf), 0.0, r, tol)
    assert accepted(r, math.nextafter(tol, 0.0), r, tol) and not accepted(r, tol, r, tol)
    assert not accepted(r, -tol, r, tol) and accepted(0.0, 0.0, r, tol)
    # in the mission: a 5 m circle (exact in binary) and the 1 m tolerance, from the origin
    g = _guidance([(5.0, 0.0, 1.0), (20.0, 0.0, 1.0)], radius_default=5.0)
    _update(g, x=0.0, z=2.0 ** -52)                              # d = 5 exactly, |dz| = 1 - 2^-52
    assert g.reached_count == 1
    g = _guidance([(5.0, 0.0, 1.0), (20.0, 0.0, 1.0)], radius_default=5.0)
    _update(g, x=0.0, z=0.0)                                     # d = 5, |dz| = 1 exactly: eq. (6) is strict
    assert g.reached_count == 0
    _update(g, x=-1e-9, z=0.5)                                   # just outside the circle, at depth
    assert g.reached_count == 0


def test_zero_distance_gives_finite_references():
    assert los_heading(3.0, 4.0, 3.0, 4.0) == 0.0                # atan2(0, 0): defined, north
    assert speed_law(0.0, 0.8, 1.0) == 0.0
    g = _guidance([(5.0, 5.0, 8.0)])
    sp = _update(g, x=5.0, y=5.0, z=2.0)                         # right over the waypoint, 6 m too shallow
    assert g.reached_count == 0
    assert (sp.dist_m, sp.u_d, sp.psi_r) == (0.0, 0.0, 0.0) and sp.theta_r == pytest.approx(-g.theta_max)


def test_speed_law_at_and_inside_the_radius():
    k_u, k_s, r = 0.8, 1.0, 4.8
    assert speed_law(r, k_u, k_s) == pytest.approx(k_u * math.asin(r / (r + k_s)) * 2 / math.pi)
    assert speed_law(r, k_u, k_s) == pytest.approx(0.62 * k_u, abs=0.005)     # docs/guidance.md
    assert speed_law(-r, k_u, k_s) == -speed_law(r, k_u, k_s)   # odd: eq. (7)'s d - R inside would reverse
    # station keeping feeds max(d - R + SK_HYST, 0) to eq. (4): positive outside, never reverse
    g = _guidance([(10.0, 0.0, 0.0)], k_u=k_u, k_s=k_s, sk_hyst=1.0)
    _update(g, x=10.0 - 4.0)                                     # accepted inside the circle: inside
    sp = _update(g, x=10.0 - (r + 1.0))                          # on the outer edge: still inside
    assert sp.u_d == 0.0
    sp = _update(g, x=10.0 - (r + 1.0) - 1e-9)                   # just beyond: out, eq. (4) of 2 x SK_HYST
    assert sp.u_d == pytest.approx(speed_law(2.0, k_u, k_s))
    sp = _update(g, x=10.0 - r)                                  # back at the circle: inside again
    assert sp.u_d == 0.0
