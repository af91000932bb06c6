"""Plant perturbations (sitl.perturb): the Gauss-Markov current keeps its statistics whatever the step; thruster
efficiency and failure scale the delivered thrust; nothing changes the nominal plant unless asked."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.integrate import Rk4
from sitl.perturb import GaussMarkovCurrent, PlantPerturbation
from sitl.vehicle import load_vehicle


def _series(dt: float, duration: float, seed: int) -> np.ndarray:
    c = GaussMarkovCurrent(0.0, 0.0, sigma_m_s=0.1, tau_s=5.0, rng=np.random.default_rng(seed))
    return np.array([c.step(dt)[0] for _ in range(int(duration / dt))])


@pytest.mark.parametrize("dt", [0.02, 0.5])
def test_gauss_markov_statistics_do_not_depend_on_the_step(dt):
    x = _series(dt, 8000.0, seed=5)
    assert x.std() == pytest.approx(0.1, rel=0.1)             # the stationary sigma
    lag = int(round(5.0 / dt))                                 # correlation at one tau is exp(-1)
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert r == pytest.approx(math.exp(-1.0), abs=0.08)


def test_constant_current_direction_is_where_it_flows_to():
    c = GaussMarkovCurrent(0.3, 90.0)
    n, e = c.step(0.02)
    assert n == pytest.approx(0.0, abs=1e-12) and e == pytest.approx(0.3)


def test_efficiency_and_failure_scale_the_thrust():
    auv = load_vehicle()
    p = PlantPerturbation(efficiency=(1.0, 0.5, 1.0, 1.0), fail_thruster=2, fail_time_s=10.0)
    t = np.array([100.0, 100.0, 50.0, 50.0])
    p.apply(9.98, 0.02, auv, t)
    assert t.tolist() == [100.0, 50.0, 50.0, 50.0]
    t[:] = (100.0, 100.0, 50.0, 50.0)
    p.apply(10.0, 0.02, auv, t)
    assert t.tolist() == [100.0, 50.0, 0.0, 50.0]
    with pytest.raises(ValueError):
        PlantPerturbation(efficiency=(1.0, 2.0, 1.0, 1.0))


def _fly(perturb, steps=400):
    auv = load_vehicle()
    sim = Rk4(auv, 0.005)
    thrust = np.zeros(4)
    out = []
    for k in range(steps // 4):
        thrust[:] = (80.0, 60.0, 30.0, 20.0)
        if perturb is not None:
            perturb.apply(k * 0.02, 0.02, auv, thrust)
        for _ in range(4):
            sim.step(thrust)
        out.append(sim.x.copy())
    return np.array(out), auv


def test_a_neutral_perturbation_is_the_nominal_plant_bit_for_bit():
    ref, _ = _fly(None)
    same, _ = _fly(PlantPerturbation(current=GaussMarkovCurrent(0.0, 0.0)))
    assert same.tobytes() == ref.tobytes()
    moved, auv = _fly(PlantPerturbation(current=GaussMarkovCurrent(0.3, 90.0)))
    assert not np.array_equal(moved, ref) and auv.current_ned[1] == pytest.approx(0.3)
    # the current set in place equals a vehicle built with that constant current
    auv2 = load_vehicle()
    auv2.current_ned = (0.0, 0.3, 0.0)
    sim = Rk4(auv2, 0.005)
    for _ in range(400):
        sim.step((80.0, 60.0, 30.0, 20.0))
    assert np.allclose(sim.x, moved[-1], rtol=0, atol=1e-12)
