"""LQR design (firmware_py.design.lqr) and the design models (firmware_py.design.models)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.design.lqr import LQR_SPECS, LqrSpec, bryson, check, design_all, design_lqr, evaluate_lqr
from firmware_py.design.models import (LONGITUDINAL_INPUTS, LONGITUDINAL_STATES, StateSpace, Tf,
                                       longitudinal_model, paper_models, ss_to_tf)
from firmware_py.design.pid import DesignError
from sitl.paper import load


@pytest.fixture(scope="module")
def paper():
    return paper_models()


@pytest.fixture(scope="module")
def lqr(paper):
    return design_all(paper)


@pytest.mark.parametrize("x_max,u_max", [(1.0, 1.0), (0.5, 40.0), (2.0, 0.1)])
def test_scalar_integrator_gives_sqrt_q_over_r(x_max, u_max):
    # x_dot = u with Q = 1/x_max^2, R = 1/u_max^2: the Riccati solution gives K = sqrt(Q/R) = u_max/x_max
    d = design_lqr("scalar", StateSpace([[0.0]], [[1.0]], ("x",), ("u",)), LqrSpec((x_max,), (u_max,)))
    assert d.K.shape == (1, 1)
    assert d.K[0, 0] == pytest.approx(u_max / x_max, rel=1e-9)
    assert d.closed_loop_eigenvalues[0].real == pytest.approx(-u_max / x_max, rel=1e-9)


def test_scalar_first_order_plant_matches_the_closed_form():
    # x_dot = a x + b u: K = (a + sqrt(a^2 + b^2 q/r)) / b
    a, b, q, r = -0.0544, 0.0022, 1.0 / 0.25 ** 2, 1.0 / 120.0 ** 2
    d = design_lqr("surge", StateSpace([[a]], [[b]], ("u",), ("tau1",)), LqrSpec((0.25,), (120.0,)))
    assert d.K[0, 0] == pytest.approx((a + math.sqrt(a * a + b * b * q / r)) / b, rel=1e-9)


def test_bryson_weights_and_unweighted_states():
    q, r = bryson((0.5, math.inf, 2.0), (10.0,))
    assert np.allclose(np.diag(q), [4.0, 0.0, 0.25]) and np.allclose(r, [[0.01]])
    with pytest.raises(DesignError):
        bryson((0.0,), (1.0,))
    with pytest.raises(DesignError):
        bryson((1.0,), (math.inf,))


def test_uncontrollable_model_is_refused():
    m = StateSpace([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], ("a", "b"), ("u",))
    with pytest.raises(DesignError, match="not controllable"):
        design_lqr("x", m, LqrSpec((1.0, 1.0), (1.0,)))


def test_longitudinal_design_model_is_eqs_9_15_24_with_the_kinematic_term(paper):
    p = load()
    m = longitudinal_model(paper)
    assert m.states == LONGITUDINAL_STATES and m.inputs == LONGITUDINAL_INPUTS
    a, b = m.A, m.B
    assert a[m.index("z"), m.index("theta")] == -0.8            # z_dot = w - u0 theta (not printed in eq. 15)
    a15 = np.array(p["depth"]["A"])
    a15[3, 2] = -0.8
    assert np.array_equal(a[1:5, 1:5], a15) and np.array_equal(b[1:5, 1:3], np.array(p["depth"]["B"]))
    assert a[0, 0] == -0.0544 and b[0, 0] == 0.0022                                          # eq. (9)
    sel = np.zeros((2, 5))
    sel[0, 0] = sel[1, 3] = 1.0                                  # eq. (24) selector, 2 x 5
    assert np.array_equal(a[5:, :5], sel) and not a[5:, 5:].any() and not b[5:].any()


def test_eq16_is_z_over_tau3_of_eq15_without_the_kinematic_term(paper):
    p = load()
    a = np.array(p["depth"]["A"])
    bz = np.array(p["depth"]["B"])[:, 0]
    c = np.array([0.0, 0.0, 0.0, 1.0])
    printed = Tf(p["depth"]["tf_z_tau3_num"], p["depth"]["tf_z_tau3_den"])
    paper_row = ss_to_tf(a, bz, c)                    # A[z, theta] = 0 as printed
    assert np.allclose(paper_row.den, printed.den, rtol=2e-3)
    assert np.allclose(paper_row.num, printed.num, rtol=0.03)      # B printed to one significant digit
    # steady descent rate per newton of tau3 (q = 0): rows w and q of eq. (15) give w and theta
    aa = np.array([[a[0, 0], a[0, 2]], [a[1, 0], a[1, 2]]])
    w_ss, th_ss = np.linalg.solve(aa, -bz[:2])
    rate = lambda tf: tf.num[-1] / tf.den[-2]          # lim s->0 of s z(s)/tau3(s)
    assert rate(printed) == pytest.approx(w_ss, rel=0.03)                    # printed: z_dot = w only
    coupled = paper.vertical.siso("z", "tau3")        # the design model's, A[z, theta] = -0.8
    assert rate(coupled) == pytest.approx(w_ss - 0.8 * th_ss, rel=1e-9)      # z_dot = w - u0 theta
    assert rate(coupled) > 1.5 * rate(printed)        # tau3 also pitches the nose down, which dives
    assert paper.vertical.siso("theta", "tau5").den == pytest.approx(list(printed.den[:-1]), rel=2e-3)


def test_lqr_acceptance_on_the_paper_models(lqr):
    lon, lat = lqr["longitudinal"], lqr["lateral"]
    assert lon.K.shape == (3, 7) and lat.K.shape == (1, 3)
    for d in (lon, lat):
        assert check(d) == []
        assert all(e.real < 0.0 for e in d.closed_loop_eigenvalues)
        # u = -K x: the eigenvalues are those of A - B K
        assert np.allclose(np.sort_complex(np.linalg.eigvals(d.model.A - d.model.B @ d.K)),
                           np.sort_complex(np.array(d.closed_loop_eigenvalues)), atol=1e-9)
    # the sign convention: more depth than desired (x_z > 0) asks for an upward heave force (tau3 < 0)
    assert lon.K[LONGITUDINAL_INPUTS.index("tau3"), LONGITUDINAL_STATES.index("z")] > 0.0
    assert lon.K[0, 0] > 0.0 and lat.K[0, 2] > 0.0


def test_lateral_weights_only_psi(lqr):
    q = lqr["lateral"].Q
    assert q[0, 0] == 0.0 and q[1, 1] == 0.0 and q[2, 2] > 0.0 and not (q - np.diag(np.diag(q))).any()
    assert LQR_SPECS["lateral"].state_max[:2] == (math.inf, math.inf)


def test_gains_stay_in_a_flyable_range(lqr):
    # a 1.5 m (clamped) depth error, 20 deg pitch error or 45 deg heading error ask for no more than a few
    # times the actuators' authority (vertical pair ~170 N, yaw ~60 N m), not orders of magnitude more
    lon, lat = lqr["longitudinal"].K, lqr["lateral"].K
    assert abs(lon[1, 4]) * 1.5 < 340.0
    assert abs(lon[2, 3]) * math.radians(20.0) < 300.0
    assert abs(lat[0, 2]) * math.radians(45.0) < 120.0


def test_the_same_gains_on_a_perturbed_model_are_evaluated_not_redesigned(paper, lqr):
    eig = evaluate_lqr(lqr, paper)
    for name, d in lqr.items():
        assert np.allclose(np.sort_complex(np.array(eig[name])), np.sort_complex(np.array(d.closed_loop_eigenvalues)))
