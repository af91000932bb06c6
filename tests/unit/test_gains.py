"""Gains file: the packaged file, exact round trip with extra keys, and one-line errors."""
from __future__ import annotations

import numpy as np
import pytest

from firmware_py.config.gains import (LON_INPUTS, LON_STATES, PID_LOOPS, Gains, GainsError, PidGains,
                               default_gains_path, load_gains, save_gains, to_dict)


def paper_longitudinal(u0: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (9) and (15) stacked as eq. (24): states [u, w, q, theta, z, int_u, int_theta], inputs tau1, tau3, tau5.

    The z row carries the kinematic -u0 theta that eq. (15) leaves out (u0 = 0 gives the printed matrix).
    """
    a = np.zeros((7, 7))
    b = np.zeros((7, 3))
    a[0, 0], b[0, 0] = -0.0544, 0.0022
    a[1, 1:4] = [-0.2604, 0.4482, 0.0974]
    a[2, 1:4] = [-0.7934, -0.3070, -1.0902]
    b[1, 1:3] = [0.0012, -0.0003]
    b[2, 1:3] = [-0.0003, 0.0034]
    a[3, 2] = 1.0
    a[4, 1], a[4, 3] = 1.0, -u0
    a[5, 0] = 1.0          # eq. (24) selector, 2 x 5: [1 0 0 0 0; 0 0 0 1 0]
    a[6, 3] = 1.0
    return a, b


def paper_lateral() -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[-0.3108, -0.4037, 0.0], [0.4979, -0.0441, 0.0], [0.0, 1.0, 0.0]])     # eq. (11)
    b = np.array([[-0.0003], [0.0037], [0.0]])
    return a, b


def test_packaged_gains_load_with_the_documented_shapes():
    g = load_gains()
    assert default_gains_path().name == "gains.toml"
    assert set(g.pid) == set(PID_LOOPS) and g.source in ("paper", "sitl", "hand")
    assert g.lqr_lon.shape == (3, 7) and g.lqr_lat.shape == (1, 3)
    assert all(v.kp > 0 for v in g.pid.values())


def test_packaged_lqr_gains_stabilise_the_paper_linear_models():
    g = load_gains()
    for u0 in (0.0, 0.8):
        a, b = paper_longitudinal(u0)
        assert np.linalg.eigvals(a - b @ g.lqr_lon).real.max() < 0.0
    a, b = paper_lateral()
    eig = np.linalg.eigvals(a - b @ g.lqr_lat)
    assert eig.real.max() < 0.0


def test_round_trip_is_exact_and_keeps_extra_keys(tmp_path):
    rng = np.random.default_rng(3)
    g = Gains(pid={k: PidGains(*(float(v) for v in rng.uniform(0, 500, 4))) for k in PID_LOOPS},
              lqr_lon=rng.normal(size=(3, 7)) * 100, lqr_lat=rng.normal(size=(1, 3)), source="paper",
              extra={"design": {"note": "bryson \"rule\"", "margins": [84.7, 1e-12]}})
    g.pid["pitch"].extra["filter_hz"] = 5.0
    g.lqr_extra["longitudinal"] = {"Q": [[1.0, 0.0], [0.0, 2.0]]}
    p = tmp_path / "g.toml"
    save_gains(g, p)
    h = load_gains(p)
    assert to_dict(h) == to_dict(g)
    assert np.array_equal(h.lqr_lon, g.lqr_lon) and h.pid["pitch"]["filter_hz"] == 5.0
    assert h.extra["design"]["note"] == "bryson \"rule\""


def test_missing_kb_takes_the_default(tmp_path):
    d = to_dict(load_gains())
    del d["pid"]["speed"]["kb"]
    p = tmp_path / "g.toml"
    save_gains(d, p)
    assert load_gains(p).pid["speed"].kb == 1.0


def _broken(mutate):
    d = to_dict(load_gains())
    mutate(d)
    return d


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.pop("format_version"), "format_version: missing"),
    (lambda d: d.update(format_version=2), "format_version: 2 is not supported"),
    (lambda d: d.update(source="magic"), "source: 'magic' is not one of"),
    (lambda d: d["pid"].pop("depth"), "pid.depth: missing table"),
    (lambda d: d["pid"]["speed"].pop("ki"), "pid.speed.ki: missing"),
    (lambda d: d["pid"]["heading"].update(kp=-1.0), "pid.heading.kp: -1.0 is negative"),
    (lambda d: d["pid"]["pitch"].update(kd="x"), "pid.pitch.kd: 'x' is not a finite number"),
    (lambda d: d["pid"].update(roll={"kp": 1.0, "ki": 0.0, "kd": 0.0}), "pid.roll: unknown loop"),
    (lambda d: d["lqr"]["longitudinal"].update(states=list(reversed(LON_STATES))), "lqr.longitudinal.states"),
    (lambda d: d["lqr"]["longitudinal"].update(inputs=list(LON_INPUTS[:2])), "lqr.longitudinal.inputs"),
    (lambda d: d["lqr"]["longitudinal"]["K"].pop(), "lqr.longitudinal.K: must be 3 rows of 7 numbers"),
    (lambda d: d["lqr"]["lateral"].update(K=[[1.0, 2.0]]), "lqr.lateral.K: must be 1 rows of 3 numbers"),
    (lambda d: d["lqr"]["lateral"].update(K=[[1.0, 2.0, float("nan")]]), "lqr.lateral.K: nan is not a finite"),
    (lambda d: d["lqr"].pop("lateral"), "lqr.lateral: missing table"),
])
def test_invalid_files_give_one_line_errors_naming_file_and_key(tmp_path, mutate, words):
    d = _broken(mutate)
    p = tmp_path / "bad.toml"
    # write without validation, as another tool might
    from firmware_py.config.gains import _dumps
    p.write_text(_dumps(d))
    with pytest.raises(GainsError) as e:
        load_gains(p)
    msg = str(e.value)
    assert str(p) in msg and words in msg and "\n" not in msg
    with pytest.raises(GainsError):
        save_gains(d, tmp_path / "never.toml")
    assert not (tmp_path / "never.toml").exists()


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(GainsError, match="cannot read"):
        load_gains(tmp_path / "none.toml")
    p = tmp_path / "x.toml"
    p.write_text("format_version = 1\n[pid\n")
    with pytest.raises(GainsError, match="not valid TOML"):
        load_gains(p)

