"""The navigation filter flown offline against the plant and its sensor model (tests/nav/offline.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from firmware_py.bench.nav import _filter, _inputs, _sequence, _traced
from firmware_py.nav.ekf import ErrorStateEkf, chi2_gate
from sitl.sensors import load
from sitl.vehicle import load_vehicle
from tests.nav.offline import Flight, consistent_params, consistent_spec, nav_params, spec_of


def _cruise(t, x):
    """Still for the alignment, then ahead with a slow turn and a little down thrust against the buoyancy."""
    return (0.0, 0.0, 10.0, 10.0) if t < 1.5 else (40.0, 38.0, 12.0, 12.0)


def _submerged(depth=10.0):
    x0 = load_vehicle().rest_state()
    x0[8] = depth
    return x0


def test_ideal_sensors_converge_to_the_truth():
    f = Flight(load("ideal"), seed=0)
    f.run(40.0, lambda t, x: (0.0, 0.0, 0.0, 0.0) if t < 1.5 else (50.0, 40.0, 20.0, 20.0))
    assert f.nav.aligned and f.sim.x[8] > 0.5 and np.hypot(f.sim.x[6], f.sim.x[7]) > 30.0   # it went somewhere
    d, _ = f.error()
    assert np.linalg.norm(d[:3]) < 0.01                          # position under 1 cm
    assert np.degrees(np.linalg.norm(d[6:9])) < 0.01             # attitude under 0.01 deg
    assert np.linalg.norm(d[3:6]) < 0.002


def test_nees_over_50_seeded_runs_lies_in_the_95_percent_band():
    spec = consistent_spec()
    nees = []
    for seed in range(50):
        f = Flight(spec, seed=seed, params=consistent_params(spec))
        f.run(8.0, lambda t, x: (0.0, 0.0, 0.0, 0.0) if t < 1.5 else (40.0, 30.0, 15.0, 15.0))
        d, P = f.error()
        nees.append(float(d @ np.linalg.solve(P, d)))
    lo, hi = chi2.ppf([0.025, 0.975], 9 * 50) / 50               # the average of 50 chi-square(9) draws
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


def test_dvl_dropout_error_grows_within_the_uncertainty_and_stops_growing_with_lock_back():
    spec = consistent_spec([("dropouts = []", "dropouts = [[20.0, 50.0]]")])
    f = Flight(spec, seed=3, x0=_submerged(), params=consistent_params(spec, NAV_POS_INIT=0.01))
    log = {}

    def every(fl):
        if fl.t_us % 5_000_000 == 0:
            d, P = fl.error()
            log[fl.t_us // 1_000_000] = (math.hypot(d[0], d[1]), math.sqrt(P[0, 0] + P[1, 1]))
    f.run(80.0, _cruise, every)
    assert f.suite.counts["dvl_no_lock"] == 240                  # 30 s at 8 Hz
    grow_during = log[45][0] - log[20][0]                        # 25 s without lock
    grow_after = log[80][0] - log[55][0]                         # 25 s with lock back
    assert log[45][1] > 3.0 * log[20][1]                         # the filter knows it is dead reckoning
    assert grow_during > 0.5 and log[45][0] < 3.0 * log[45][1]   # the error grew, inside 3 sigma
    assert grow_after < 0.5 * grow_during                        # lock back: the error (nearly) stops growing
    assert log[80][1] < 0.5 * log[45][1]
    assert f.nav.accepted["dvl"] > 0 and f.nav.last_dvl_ok_us > 50_000_000


def test_surfacing_with_gps_pulls_the_position_back():
    spec = consistent_spec([("dropouts = []", "dropouts = [[5.0, 60.0]]")])
    f = Flight(spec, seed=5, x0=_submerged(5.0), params=consistent_params(spec, NAV_POS_INIT=0.01))
    err = {}

    def every(fl):
        if fl.t_us % 1_000_000 == 0:
            d, _ = fl.error()
            err[fl.t_us // 1_000_000] = math.hypot(d[0], d[1])
    f.run(60.0, _cruise, every)                                  # 55 s without DVL: dead reckoning
    drift = err[60]
    f.run(40.0, lambda t, x: (20.0, 20.0, -60.0, -60.0), every)  # up to the surface, and stay there
    assert f.nav.accepted["gps"] > 20
    assert drift > 0.5 and err[100] < 0.3 * drift and err[100] < 0.5


def test_covariance_stays_symmetric_positive_definite_over_a_long_run():
    spec = load("poor")                                          # dropouts, hard iron, a biased DVL
    f = Flight(spec, seed=11, x0=_submerged())
    worst = [0.0, math.inf]

    def every(fl):
        if fl.t_us % 2_000_000 == 0:
            P = fl.nav.ekf.P
            worst[0] = max(worst[0], float(np.max(np.abs(P - P.T))))
            worst[1] = min(worst[1], float(np.min(np.linalg.eigvalsh(P))))
    f.run(150.0, _cruise, every)
    assert worst[0] < 1e-12                                      # symmetrized after every update (rounding left)
    assert worst[1] > 0.0


def test_a_dvl_outlier_is_rejected_by_its_gate_and_changes_nothing():
    e = ErrorStateEkf()
    e.reset(0.0, 0.0, 5.0, 1.0, 0.0, 0.0)
    before = (e.vx, e.vy, e.vz, e.P.copy())
    r = e.update_velocity_body(3.0, 0.0, 0.0, 1e-4, chi2_gate(5.0, 3))
    assert r > 1.0
    assert (e.vx, e.vy, e.vz) == before[:3] and np.array_equal(e.P, before[3])
    r = e.update_velocity_body(1.01, 0.0, 0.0, 1e-4, chi2_gate(5.0, 3))
    assert r < 1.0 and abs(e.vx - 1.01) < 0.002                  # a plausible one is taken


def test_the_filter_step_allocates_nothing():
    g1, g2, g3 = chi2_gate(5.0, 1), chi2_gate(10.0, 2), chi2_gate(5.0, 3)
    imu = _inputs(8000)
    rows = [(k, *(float(v) for v in imu[k])) for k in range(8000)]
    peaks = []
    for rs in (rows[:2000], rows):
        extra, _ = _traced(_sequence(_filter(), g1, g2, g3), rs)
        harness, _ = _traced(lambda k, ax, ay, az, gx, gy, gz: None, rs)
        peaks.append(extra - harness)
    assert peaks[1] - peaks[0] <= 0                              # nothing kept per step
    assert peaks[1] <= 64                                        # no temporary array: at most one small object


def test_gates_match_the_chi_square_quantiles():
    from scipy.stats import chi2 as c2, norm
    for sigma in (3.0, 5.0, 10.0):
        for dof in (1, 2, 3):
            assert chi2_gate(sigma, dof) == pytest.approx(c2.isf(2.0 * norm.sf(sigma), dof), rel=1e-9)


def test_gps_refused_too_long_resets_the_position_to_the_fix():
    spec = consistent_spec()
    f = Flight(spec, seed=1, params=consistent_params(spec, NAV_GPS_RESET=2.0))
    f.run(3.0)                                                   # aligned at the surface on GPS
    e = f.nav.ekf
    e.px += 50.0                                                 # a position jump the filter is sure of
    e.P[0, 0] = e.P[1, 1] = 0.01
    f.run(1.0)
    assert f.nav.rejected["gps"] >= 3 and f.nav.gps_resets == 0
    f.run(2.5)
    assert f.nav.gps_resets == 1 and abs(f.error()[0][0]) < 2.0


def test_dvl_refused_too_long_resets_the_velocity_to_the_dvl():
    spec = consistent_spec()
    f = Flight(spec, seed=2, x0=_submerged(), params=consistent_params(spec, NAV_DVL_RESET=1.0))
    f.run(3.0, _cruise)
    e = f.nav.ekf
    e.vx += 1.0                                                  # a velocity error the filter is sure of
    e.P[3, 3] = e.P[4, 4] = e.P[5, 5] = 1e-6
    f.run(0.5, _cruise)
    assert f.nav.rejected["dvl"] >= 3 and f.nav.dvl_resets == 0
    f.run(1.5, _cruise)
    assert f.nav.dvl_resets == 1 and np.linalg.norm(f.error()[0][3:6]) < 0.1


def test_the_gravity_update_jacobian_matches_a_numerical_derivative():
    """h = -R^T g + b_a: the H of ``update_gravity`` against finite differences of the error state."""
    e = ErrorStateEkf()
    e.reset(1.0, 2.0, 5.0, 0.5, 0.1, 0.0, math.radians(7.0), math.radians(-12.0), math.radians(130.0))
    e.bax, e.bay, e.baz = 0.02, -0.03, 0.01

    def h(ekf):
        return np.array([ekf.bax - ekf.g * ekf.r20, ekf.bay - ekf.g * ekf.r21, ekf.baz - ekf.g * ekf.r22])
    h0 = h(e)
    probe = ErrorStateEkf()
    probe.reset(1.0, 2.0, 5.0, 0.5, 0.1, 0.0, math.radians(7.0), math.radians(-12.0), math.radians(130.0))
    probe.bax, probe.bay, probe.baz = e.bax, e.bay, e.baz
    probe._rot()
    probe.update_gravity(*h0, 1e12, 1e30)                          # fills H; the update itself is nil
    H = probe._w[3].H
    eps = 1e-7
    for j in list(range(6, 9)) + list(range(12, 15)):
        f = ErrorStateEkf()
        f.reset(1.0, 2.0, 5.0, 0.5, 0.1, 0.0, math.radians(7.0), math.radians(-12.0), math.radians(130.0))
        f.bax, f.bay, f.baz = e.bax, e.bay, e.baz
        dx = np.zeros(15)
        dx[j] = eps
        f._inject(dx)
        np.testing.assert_allclose((h(f) - h0) / eps, H[:, j], atol=2e-5)
    assert np.all(H[:, :6] == 0.0) and np.all(H[:, 9:12] == 0.0)


def _unaided(grav_nse):
    """120 s under way at 10 m with no bottom lock (the seabed out of reach) and no GPS, a gyro bias twice the
    filter's prior: only the gravity reference (or nothing) observes roll and pitch."""
    spec = spec_of("typical", [("gyro_bias = 8.7e-4", "gyro_bias = 4.0e-3"),
                               ("seabed_depth_m = 40.0", "seabed_depth_m = 400.0")])
    f = Flight(spec, seed=7, x0=_submerged(), params=nav_params(NAV_SOURCE=1, NAV_GRAV_NSE=grav_nse))
    f.run(120.0, _cruise)
    d, P = f.error()
    return f, d, P


def test_unaided_the_gravity_reference_keeps_roll_and_pitch_and_the_dead_reckoning_bounded():
    off, d_off, _ = _unaided(0.0)
    on, d_on, P_on = _unaided(0.05)
    assert off.suite.counts["dvl_no_lock"] > 900 and off.nav.accepted["dvl"] == 0 and off.nav.accepted["gps"] == 0
    assert off.nav.accepted["gravity"] == 0 and on.nav.accepted["gravity"] > 100
    tilt_off = math.degrees(math.hypot(d_off[6], d_off[7]))
    tilt_on = math.degrees(math.hypot(d_on[6], d_on[7]))
    h_off, h_on = math.hypot(d_off[0], d_off[1]), math.hypot(d_on[0], d_on[1])
    assert tilt_off > 4.0 and h_off > 1000.0, (tilt_off, h_off)       # without it: the estimate runs away
    # with it the tilt stays near what the accelerometer bias allows (the levelling cannot tell them apart) and
    # the dead reckoning drifts at a fifth of the pace; it still drifts: unaided inertial navigation does
    assert tilt_on < 0.5 * tilt_off and h_on < 0.25 * h_off, (tilt_on, h_on)
    # with a gyro bias twice its prior the filter is over-confident (sigma well under the error) but knows it is
    # lost: its uncertainty is past NAV_FS_POS, so the navigation failsafe triggers
    assert math.sqrt(P_on[0, 0] + P_on[1, 1]) > 10.0 and on.nav.nav_lost and off.nav.nav_lost
    assert abs(d_on[2]) < 0.5                                        # the pressure keeps the depth


def test_depth_refused_too_long_resets_to_the_pressure():
    spec = consistent_spec()
    f = Flight(spec, seed=4, x0=_submerged(), params=consistent_params(spec, NAV_DEPTH_RESET=1.0))
    f.run(3.0, _cruise)
    e = f.nav.ekf
    e.pz += 20.0                                                  # a depth jump the filter is sure of
    e.P[2, 2] = 1e-6
    f.run(0.5, _cruise)
    assert f.nav.rejected["depth"] >= 3 and f.nav.depth_resets == 0
    f.run(1.5, _cruise)
    assert f.nav.depth_resets == 1 and abs(f.error()[0][2]) < 0.2


def test_gravity_refused_too_long_levels_roll_and_pitch_again():
    """Without the DVL, an attitude the filter is sure of but 20 deg off: gravity is refused by its gate, and after
    NAV_GRAV_RESET s the filter levels again from it (as at alignment), the heading kept."""
    spec = spec_of("typical", [("seabed_depth_m = 40.0", "seabed_depth_m = 400.0")])
    f = Flight(spec, seed=6, x0=_submerged(), params=nav_params(NAV_SOURCE=1, NAV_GRAV_RESET=3.0))
    f.run(6.0)                                                    # aligned, then still (rising slowly)
    e = f.nav.ekf
    psi = math.atan2(e.r10, e.r00)
    e.reset_tilt(0.0, -9.81 * math.sin(math.radians(20.0)), -9.81 * math.cos(math.radians(20.0)), 1e-8, 1e-8)
    assert abs(math.degrees(f.error()[0][6]) + 20.0) < 1.0        # 20 deg of roll error, sure of it
    f.run(3.5)
    assert f.nav.rejected["gravity"] >= 2 and f.nav.tilt_resets == 0
    f.run(3.0)
    d, _ = f.error()
    assert f.nav.tilt_resets == 1 and math.degrees(math.hypot(d[6], d[7])) < 1.0
    assert abs(math.atan2(e.r10, e.r00) - psi) < math.radians(2.0)
