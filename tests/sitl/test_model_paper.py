"""The plant's numerical linearization against every number printed in eqs. (9), (11), (12), (15), (16), (18)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import ss2tf

from sitl import paper
from sitl.linearize import compare_paper, linearize, reduced_models
from sitl.vehicle import DoubleHullAuv, load_vehicle

REF = paper.load()
U0 = REF["operating_point"]["nu0"][0]


@pytest.fixture(scope="module")
def auv():
    return load_vehicle()


@pytest.fixture(scope="module")
def lin(auv):
    return linearize(U0, auv)


def dec4(x: float) -> float:
    return float(f"{x:.4f}") + 0.0


def sig4(x: float) -> float:
    return float(f"{x:.4g}")


def tf_siso(a, b, out_idx, in_idx):
    c = np.zeros((1, a.shape[0]))
    c[0, out_idx] = 1.0
    num, den = ss2tf(a, b, c, np.zeros((1, b.shape[1])), input=in_idx)
    return np.trim_zeros(num[0], "f"), den


def assert_poly_4sig(model, printed, what):
    model = list(model)[-len(printed):]
    for k, (m, p) in enumerate(zip(model, printed)):
        if p == 0.0:
            assert abs(m) < 1e-9, f"{what} coefficient {k}: {m} should be 0"
        else:
            assert sig4(m) == p, f"{what} coefficient {k}: model {m:.7g} -> {sig4(m)}, printed {p}"


def test_surge_eq9(lin):
    A, B = lin
    s = REF["surge"]
    assert sig4(B[0, 0]) == s["tf_num"][0]
    assert sig4(-A[0, 0]) == s["tf_den"][1]
    assert dec4(A[0, 0]) == -s["tf_den"][1]


def test_heading_eq11_entries(lin):
    rm = reduced_models(*lin)["heading"]
    assert rm["states"] == REF["heading"]["states"]
    for i in range(3):
        for j in range(3):
            assert dec4(rm["A"][i, j]) == REF["heading"]["A"][i][j], (i, j, rm["A"][i, j])
        assert dec4(rm["B"][i, 0]) == REF["heading"]["B"][i][0], (i, rm["B"][i, 0])


def test_heading_tf_eq12(lin):
    rm = reduced_models(*lin)["heading"]
    num, den = tf_siso(rm["A"], rm["B"], 2, 0)
    assert_poly_4sig(num, REF["heading"]["tf_psi_tau6_num"], "eq. (12) num")
    assert_poly_4sig(den, REF["heading"]["tf_psi_tau6_den"], "eq. (12) den")


def test_depth_eq15_entries_with_physical_z_row(lin):
    rm = reduced_models(*lin)["depth"]
    assert rm["states"] == REF["depth"]["states"]
    for i in range(4):
        for j in range(4):
            if (i, j) == (3, 2):
                # eq. (15) prints 0: it omits z_dot = -u0 sin(theta) + ...; the model keeps the physics
                assert rm["A"][i, j] == pytest.approx(-U0, abs=1e-7)
            else:
                assert dec4(rm["A"][i, j]) == REF["depth"]["A"][i][j], (i, j, rm["A"][i, j])
        for j in range(2):
            assert dec4(rm["B"][i, j]) == REF["depth"]["B"][i][j], (i, j, rm["B"][i, j])


def test_depth_tf_eq16_with_paper_z_row(lin):
    rm = reduced_models(*lin, paper_z_row=True)["depth"]
    assert rm["A"][3, 2] == 0.0
    num, den = tf_siso(rm["A"], rm["B"], 3, 0)
    assert_poly_4sig(num, REF["depth"]["tf_z_tau3_num"], "eq. (16) num")
    assert_poly_4sig(den, REF["depth"]["tf_z_tau3_den"], "eq. (16) den")


def test_pitch_tf_eq18(lin):
    rm = reduced_models(*lin)["depth"]
    num, den = tf_siso(rm["A"][:3, :3], rm["B"][:3, :], 2, 1)
    assert_poly_4sig(num, REF["depth"]["tf_theta_tau5_num"], "eq. (18) num")
    assert_poly_4sig(den, REF["depth"]["tf_theta_tau5_den"], "eq. (18) den")


def test_eq16_is_eq15_with_the_kinematic_term_zeroed():
    """From the paper's own printed eq. (15): z/tau3 with A[z,theta] = 0 is eq. (16); with -u0 it is not."""
    a = np.array(REF["depth"]["A"])
    b = np.array(REF["depth"]["B"])
    num0, den0 = tf_siso(a, b, 3, 0)
    pn, pd = np.array(REF["depth"]["tf_z_tau3_num"]), np.array(REF["depth"]["tf_z_tau3_den"])
    # printed (15) is rounded (B to 1-2 digits), so agreement is to that rounding, a few per cent
    assert np.allclose(num0[-3:], pn, rtol=0.06)
    assert np.allclose(den0[-5:], pd, rtol=2e-3, atol=1e-9)
    a_phys = a.copy()
    a_phys[3, 2] = -U0
    num1, _ = tf_siso(a_phys, b, 3, 0)
    # the kinematic term adds -u0 * theta/tau3 to the numerator: s^1 changes by far more than the rounding
    assert abs(num1[-2] - pn[1]) / abs(pn[1]) > 0.5


def test_every_printed_number_is_compared_and_reproduced(lin):
    rows = compare_paper(*lin)
    off = [r for r in rows if not r["ok"]]
    assert not off, off
    h, d = REF["heading"], REF["depth"]
    n_printed = (len(REF["surge"]["tf_num"]) + len(REF["surge"]["tf_den"]) + 1
                 + 9 + 3 + len(h["tf_psi_tau6_num"]) + len(h["tf_psi_tau6_den"])
                 + 16 + 8 + len(d["tf_z_tau3_num"]) + len(d["tf_z_tau3_den"])
                 + len(d["tf_theta_tau5_num"]) + len(d["tf_theta_tau5_den"]))
    assert len(rows) == n_printed


def test_comparison_flags_a_detuned_vehicle(auv):
    params = dict(auv.params, N_uv=auv.params["N_uv"] * 1.01)
    rows = compare_paper(*linearize(U0, DoubleHullAuv(params)))
    off = {(r["eq"], r["item"]) for r in rows if not r["ok"]}
    assert ("(11)", "A[r,v]") in off
    assert ("(15)", "A[q,w]") not in off        # the depth plane does not see N_uv


def test_b_columns_are_plus_m_inverse(lin, auv):
    """Eq. (8) prints -M^-1; the printed B entries (e.g. B[r,tau6] = +0.0037) are +M^-1."""
    _, B = lin
    assert np.allclose(B[:6, :], auv.Minv, rtol=1e-9, atol=1e-12)
    assert np.all(B[6:, :] == 0.0)
    assert B[5, 5] > 0.0


def test_trim_holds_the_operating_point(auv):
    x = np.zeros(12)
    x[0], x[8] = U0, 5.0
    out = np.empty(12)
    auv.derivatives_tau(0.0, x, auv.trim_tau(U0), out)
    assert np.all(np.abs(out[:6]) < 1e-12)
    assert out[6] == pytest.approx(U0)


def test_linearization_does_not_depend_on_submerged_depth(auv):
    a1, b1 = linearize(U0, auv, depth_m=1.0)
    a2, b2 = linearize(U0, auv, depth_m=300.0)
    assert np.allclose(a1, a2, atol=1e-8) and np.allclose(b1, b2, atol=1e-12)


def test_reduced_models_cut_the_right_blocks(lin):
    A, B = lin
    rm = reduced_models(A, B)
    assert set(rm) == {"surge", "heading", "depth", "longitudinal", "lateral"}
    lon = rm["longitudinal"]
    assert lon["states"] == ["u", "w", "q", "theta", "z"] and lon["inputs"] == ["X", "Z", "M"]
    assert lon["A"].shape == (5, 5) and lon["B"].shape == (5, 3)
    assert lon["A"][0, 3] == A[0, 10]          # u <- theta: (B - W) sin(theta) through M^-1
    assert rm["depth"]["A"][3, 2] == A[8, 10]
    rmp = reduced_models(A, B, paper_z_row=True)
    assert rmp["longitudinal"]["A"][4, 3] == 0.0
    assert np.array_equal(np.delete(rmp["depth"]["A"].ravel(), 14), np.delete(rm["depth"]["A"].ravel(), 14))


def test_linear_models_are_stable_and_added_mass_is_physical(lin, auv):
    """Plausibility: M_A positive definite, the paper's subsystems stable, the at-rest damping dissipative."""
    assert np.all(np.linalg.eigvalsh(auv.M_A) > 0.0)
    rm = reduced_models(*lin)
    assert np.all(np.linalg.eigvals(rm["heading"]["A"][:2, :2]).real < 0.0)
    assert np.all(np.linalg.eigvals(rm["depth"]["A"][:3, :3]).real < 0.0)
    a0, _ = linearize(0.0, auv)
    eig = np.linalg.eigvals(a0[:6, :6])
    assert np.all(eig.real < 0.0), eig


def _half_digit(row: dict) -> float:
    """Half a unit of the last digit the paper prints for this row (docs/model.md, section 4)."""
    if row["rule"] == "dec4":
        return 0.5e-4
    if row["printed"] == 0.0:
        return 1e-9
    return 0.5 * 10.0 ** (np.floor(np.log10(abs(row["printed"]))) - 3)


def test_identify_rederives_the_packaged_vehicle_file(auv):
    """Judged by what the paper fixes, not by the digits one optimizer version reaches (docs/model.md).

    The re-derived set must reproduce every printed number; its linearization must agree with the packaged
    file's within half a unit of the last digit each number is printed to; each parameter within 0.1 % of
    the file. The paper carries 4 digits, and the depth minimax has a flat direction: between scipy 1.16
    and 1.17 Z_uq moved by 4.6e-4 relative and A[q,theta] by 0.32 of a half-digit, every printed number
    unchanged.
    """
    from sitl import identify
    params, report = identify.derive()
    derived = identify.check(params)
    assert all(r["ok"] for r in derived), [r for r in derived if not r["ok"]]
    packaged = identify.check(auv.params)
    assert [(r["eq"], r["item"]) for r in derived] == [(r["eq"], r["item"]) for r in packaged]
    for d, p in zip(derived, packaged):
        assert abs(d["model"] - p["model"]) <= _half_digit(p), (d["eq"], d["item"], d["model"], p["model"])
    for name, v in params.items():
        assert v == pytest.approx(auv.params[name], rel=1e-3, abs=1e-9), name
    assert report["depth"]["margin"] < 0.7 and report["heading"]["margin"] < 0.5


def test_identify_tolerance_catches_a_wrong_parameter(auv):
    """The comparison above is not vacuous: a 1 % error in one derived added mass breaks a printed digit."""
    from sitl import identify
    params, _ = identify.derive()
    bad = dict(params, Z_wdot=params["Z_wdot"] * 1.01)
    assert not all(r["ok"] for r in identify.check(bad))
