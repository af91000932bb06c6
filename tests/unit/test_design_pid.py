"""PID design (firmware_py.design.pid): point placement in closed form, margins recomputed independently,
and the paper's acceptance on eqs. (9), (12), (16), (18)."""
from __future__ import annotations

import cmath
import math

import control
import numpy as np
import pytest

from firmware_py.design.models import Tf, paper_models
from firmware_py.design.pid import (LOOPS, PAPER_PHASE_MARGIN_DEG, PID_SPECS, DesignError, LoopSpec,
                                    PidDesign, check, controller_tf, design_pid, loop_margins,
                                    max_sensitivity, place)


@pytest.fixture(scope="module")
def paper():
    return paper_models()


@pytest.fixture(scope="module")
def designs(paper):
    return design_pid(paper)


def test_pi_with_90_deg_on_a_first_order_plant_cancels_its_pole():
    # G = b/(s + a); L(j wc) = -j (PM 90) gives C = kp (s + a)/s with kp = wc/b, ki = a wc/b
    a, b, wc = 0.0544, 0.0022, 0.3
    kp, ki, kd = place(Tf((b,), (1.0, a)), LoopSpec("PI", wc, 90.0))
    assert kp == pytest.approx(wc / b, rel=1e-12)
    assert ki == pytest.approx(a * wc / b, rel=1e-12)
    assert kd == 0.0


def test_pd_on_a_double_integrator_matches_the_closed_form():
    # L = (kp + kd s)/s^2 at s = j wc equals -(kp + j kd wc)/wc^2 = -exp(j PM)
    wc, pm = 0.7, 60.0
    kp, ki, kd = place(Tf((1.0,), (1.0, 0.0, 0.0)), LoopSpec("PD", wc, pm))
    assert kp == pytest.approx(wc ** 2 * math.cos(math.radians(pm)), rel=1e-12)
    assert kd == pytest.approx(wc * math.sin(math.radians(pm)), rel=1e-12)
    assert ki == 0.0


@pytest.mark.parametrize("loop", LOOPS)
def test_the_placed_point_is_on_the_loop(paper, loop):
    spec = PID_SPECS[loop]
    kp, ki, kd = place(paper.plant(loop), spec)
    lj = complex((controller_tf(kp, ki, kd) * paper.plant(loop))(1j * spec.crossover_rad_s))
    assert abs(lj) == pytest.approx(1.0, abs=1e-9)
    assert math.degrees(cmath.phase(lj)) == pytest.approx(spec.phase_margin_deg - 180.0, abs=1e-7)
    if spec.structure == "PID":
        assert kd == spec.kd


def test_an_infeasible_spec_names_the_negative_gain(paper):
    # below the sway-yaw mode (0.46 rad/s) a PD on eq. (12) would need a negative kd
    with pytest.raises(DesignError, match=r"kd=-[0-9.]+ < 0"):
        place(paper.heading, LoopSpec("PD", 0.2, 86.0))
    with pytest.raises(DesignError, match="structure"):
        place(paper.heading, LoopSpec("PIDF", 0.5, 86.0))
    with pytest.raises(DesignError, match="positive"):
        place(paper.heading, LoopSpec("PD", -1.0, 86.0))


def test_max_sensitivity_matches_a_brute_force_grid():
    loop = Tf((2.0,), (1.0, 1.0, 0.0))              # L = 2/(s(s+1)): a resonant closed loop
    ms, w = max_sensitivity(loop)
    grid = np.linspace(1e-3, 20.0, 400001)
    brute = np.max(1.0 / np.abs(1.0 + loop(1j * grid)))
    assert ms == pytest.approx(brute, rel=1e-6)
    assert 1.0 < w < 3.0
    assert max_sensitivity(Tf((0.1,), (1.0, 0.0)))[0] == 1.0      # |1 + k/(j w)| >= 1 everywhere


@pytest.mark.parametrize("loop", LOOPS)
def test_paper_acceptance_on_the_printed_transfer_functions(designs, loop):
    d = designs[loop]
    m = d.margins
    assert check(d) == []
    assert m.stable
    assert m.phase_margin_deg >= PAPER_PHASE_MARGIN_DEG[loop]
    assert math.isinf(m.gain_margin_db)            # relative degree 1 and the phase never reaches -180
    assert 1.0 <= m.ms < 2.0
    assert min(d.kp, d.ki, d.kd) >= 0.0


@pytest.mark.parametrize("loop", LOOPS)
def test_margins_agree_with_python_control_and_a_dense_grid(designs, loop):
    d = designs[loop]
    lctl = control.tf(list(d.controller.num), list(d.controller.den)) * control.tf(list(d.plant.num),
                                                                                   list(d.plant.den))
    gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(lctl)
    assert pm == pytest.approx(d.margins.phase_margin_deg, abs=1e-6)
    assert math.isinf(gm)
    # independent: crossovers by sign changes of |L| - 1 on a dense grid, PM as the angle to -1
    w = np.logspace(-4, 3, 400000)
    lj = np.asarray(control.frequency_response(lctl, w).complex).reshape(-1)
    idx = np.nonzero(np.diff(np.sign(np.abs(lj) - 1.0)))[0]
    assert len(idx) == len(d.margins.crossovers_rad_s)
    pms = 180.0 - np.abs(np.degrees(np.angle(lj[idx])))
    assert pms.min() == pytest.approx(d.margins.phase_margin_deg, abs=0.05)
    assert np.max(1.0 / np.abs(1.0 + lj)) == pytest.approx(d.margins.ms, rel=1e-4)
    # closed-loop poles: roots of den_C den_G + num_C num_G, all in the open left half plane
    char = np.polyadd(np.polymul(d.controller.den, d.plant.den), np.polymul(d.controller.num, d.plant.num))
    assert np.roots(char).real.max() < 0.0


def test_pitch_meets_96_7_deg_only_with_kp_below_the_inverse_static_gain(paper, designs):
    # the design's cost (docs/design.md): PM >= 96.7 needs kp G(0) < 1, so the integral sets the tracking
    d = designs["pitch"]
    assert d.kp * paper.pitch.dc_gain < 1.0
    # a stiff pitch loop (kp G(0) ~ 1, as a hand tuning would pick) falls below the paper's margin
    stiff = loop_margins(paper.pitch, controller_tf(300.0, 30.0, 300.0))
    assert stiff.stable and stiff.phase_margin_deg < PAPER_PHASE_MARGIN_DEG["pitch"]


def test_check_reports_each_failed_criterion(paper):
    m = loop_margins(paper.speed, controller_tf(400.0, 200.0, 0.0))   # integral-heavy: low phase margin
    d = PidDesign("speed", "PI", 400.0, 200.0, 0.0, 0.0, PID_SPECS["speed"], paper.speed, m)
    fails = check(d)
    assert any("phase margin" in f and "84.7" in f for f in fails)
    unstable = loop_margins(Tf((1.0,), (1.0, -1.0)), controller_tf(0.5, 0.0, 0.0))   # 0.5/(s-1): RHP pole
    assert not unstable.stable
    d2 = PidDesign("speed", "PI", 0.5, 0.0, 0.0, 0.0, PID_SPECS["speed"], Tf((1.0,), (1.0, -1.0)), unstable)
    assert any("unstable" in f for f in check(d2))
