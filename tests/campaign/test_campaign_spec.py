"""Campaign files: the shipped ones load; a bad one is a one-line error naming the key (exit 2); run k's world is
the same whatever else is asked, and every controller and group sees it (common random numbers)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.campaign.__main__ import main
from gcs.campaign.spec import SpecError, load_spec, spec_names

BASE = """
name = "t"
runs = 4
seed = 3
[missions]
files = ["table1"]
"""


def _spec(tmp_path, extra: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(extra[4:] + BASE if extra.startswith("TOP:") else BASE + extra)
    return p


def test_shipped_campaigns_load():
    assert {"paper", "smoke"} <= set(spec_names())
    s = load_spec("paper")
    assert s.runs >= 200 and set(s.controllers) == {"pid", "lqr"}
    assert [lab for lab, _c, _p in s.labels()] == ["pid", "lqr", "pid_beta0", "lqr_beta0"]
    names = dict(s.vehicle)
    assert names["X_udot"].rel == 0.2 and names["N_rr"].rel == 0.3 and names["m"].rel == 0.05
    assert s.current["speed_m_s"].bounds() == (0.0, 0.3) and s.thrusters["lag_s"].bounds() == (0.0, 0.3)
    assert s.thrusters["degraded_efficiency"].bounds() == (0.6, 1.0)


@pytest.mark.parametrize("extra, key", [
    ("[vehicle]\nX_udt = { dist = \"uniform\", rel = 0.1 }\n", "vehicle.X_udt"),
    ("[vehicle]\nX_udot = { dist = \"uniform\", rel = -0.1 }\n", "vehicle.X_udot.rel"),
    ("[current]\nspeed_m_s = { dist = \"uniform\", low = 0.3, high = 0.1 }\n", "current.speed_m_s.low"),
    ("[current]\nspeed_m_s = { dist = \"gamma\", low = 0.3 }\n", "current.speed_m_s.dist"),
    ("[vehicle]\nY_v = { dist = \"normal\", sd = -1 }\n", "vehicle.Y_v.sd"),
    ("[thrusters]\ndegraded_efficiency = { dist = \"uniform\", low = 0.5, high = 2.0 }\n", "thrusters.degraded_efficiency"),
    ("[thrusters]\nfail_thruster = 7\n", "thrusters.fail_thruster"),
    ("[params]\nNO_SUCH = 1\n", "params.NO_SUCH"),
    ("[params]\nALLOC_BETA = -5\n", "params.ALLOC_BETA"),
    ("[missions.random]\nleg_m = [30, 10]\n", "missions.random.leg_m"),
    ("TOP:colour = 1\n", "colour"),
    ("TOP:batch_runs = 0\n", "batch_runs"),
    ("TOP:controllers = [\"pid\", \"mpc\"]\n", "controllers"),
    ("[sensors]\npreset = \"great\"\n", "sensors.preset"),
    ("[sensors.sonar]\nnoise = 1\n", "sensors.sonar"),
    ("[sensors.imu]\ngyro_nosie = 1e-4\n", "sensors.imu.gyro_nosie"),
    ("[sensors.dvl]\nnoise = { dist = \"uniform\", low = -0.01, high = 0.02 }\n", "sensors.dvl.noise"),
    ("[sensors.imu]\ngyro_noise = { dist = \"normal\", rel = 0.2 }\n", "sensors.imu.gyro_noise"),
    ("[sensors.gps]\norigin_lat_deg = 10.0\n", "sensors.gps.origin_lat_deg"),
    ("[sensors.imu]\nrate_hz = { dist = \"uniform\", low = 100, high = 400 }\n", "sensors.imu.rate_hz"),
])
def test_a_bad_spec_is_one_line_naming_the_key(tmp_path, capsys, extra, key):
    p = _spec(tmp_path, extra)
    with pytest.raises(SpecError) as e:
        load_spec(str(p))
    assert f": {key}: " in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err and "Traceback" not in err, err


def test_bad_arguments_exit_2(tmp_path, capsys):
    p = _spec(tmp_path, "")
    for argv in (["run", str(p), "--runs", "0"], ["run", str(p), "--workers", "0"], ["run", "no-such-campaign"],
                 ["run", str(p), "--dask", "nonsense"], ["fly", str(p)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err, (argv, err)


def test_run_k_is_the_same_world_whatever_the_run_count_and_seed_override(tmp_path):
    p = _spec(tmp_path, """
[vehicle]
added_mass = { dist = "uniform", rel = 0.2 }
Y_v = { dist = "normal", rel = 0.1, trunc = 2.0 }
volume = { dist = "choice", values = [0.41, 0.42] }
[current]
speed_m_s = { dist = "uniform", low = 0.0, high = 0.3 }
[thrusters]
fail_probability = 0.5
fail_time_s = { dist = "uniform", low = 10, high = 50 }
""")
    a, b = load_spec(str(p)), load_spec(str(p), runs=50)
    for k in range(4):
        assert a.world(k).columns == b.world(k).columns
    assert a.world(0).columns != a.world(1).columns
    c = load_spec(str(p), seed=4)
    assert c.world(0).columns != a.world(0).columns
    # the draws respect their distributions
    cols = [b.world(k).columns for k in range(50)]
    ratio = np.array([c["vehicle.X_udot"] for c in cols]) / a.nominal["X_udot"]
    assert ratio.min() >= 0.8 and ratio.max() <= 1.2 and ratio.std() > 0.05
    yv = np.array([c["vehicle.Y_v"] for c in cols]) / a.nominal["Y_v"]
    assert np.all(np.abs(yv - 1.0) <= 0.2 + 1e-12)
    assert {c["vehicle.volume"] for c in cols} == {0.41, 0.42}
    fails = [c["thrusters.fail_thruster"] for c in cols]
    assert 10 < sum(f >= 0 for f in fails) < 40 and set(fails) <= {-1, 0, 1, 2, 3}
    assert all(10 <= c["thrusters.fail_time_s"] <= 50 for c in cols if c["thrusters.fail_thruster"] >= 0)


def test_random_missions_stay_inside_their_bounds(tmp_path):
    p = _spec(tmp_path, """
[missions.random]
waypoints = [2, 4]
leg_m = [10.0, 20.0]
depth_m = [1.0, 5.0]
turn_deg = [30.0, 60.0]
""").read_text().replace('files = ["table1"]', 'files = ["table1"]\nrandom_share = 1.0')
    (tmp_path / "r.toml").write_text(p)
    s = load_spec(str(tmp_path / "r.toml"))
    for k in range(30):
        m = s.world(k).mission
        pts = [(0.0, 0.0, 0.0)] + m.local_points()
        assert 2 <= len(m.items) <= 4 and pts[-1][2] == 0.0
        for i in range(1, len(pts)):
            leg = math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1])
            assert 10.0 - 1e-2 <= leg <= 20.0 + 1e-2
            if i < len(pts) - 1:
                assert 1.0 - 1e-3 <= pts[i][2] <= 5.0 + 1e-3
        for i in range(2, len(pts)):
            h1 = math.atan2(pts[i - 1][1] - pts[i - 2][1], pts[i - 1][0] - pts[i - 2][0])
            h2 = math.atan2(pts[i][1] - pts[i - 1][1], pts[i][0] - pts[i - 1][0])
            turn = abs(math.degrees(math.atan2(math.sin(h2 - h1), math.cos(h2 - h1))))
            assert 30.0 - 0.5 <= turn <= 60.0 + 0.5, turn


SENSORS = """
[current]
speed_m_s = { dist = "uniform", low = 0.0, high = 0.2 }
[sensors]
preset = "typical"
[sensors.imu]
gyro_noise = { dist = "uniform", rel = 0.5 }
[sensors.dvl]
seabed_depth_m = { dist = "choice", values = [30.0, 60.0] }
"""


def test_sensor_figures_are_sampled_by_name_after_the_other_draws(tmp_path):
    """[sensors]: every figure by its name, drawn after everything else, so adding sensors to a campaign leaves its
    worlds as they were; each run has its own sensor seed, the same for every controller; NAV_SOURCE 1 unless set."""
    from sitl.sensors import load
    plain = load_spec(str(_spec(tmp_path, SENSORS.split("[sensors]")[0], "plain.toml")))
    s = load_spec(str(_spec(tmp_path, SENSORS)))
    assert plain.sensors is None and plain.params.get("NAV_SOURCE") is None
    assert s.params["NAV_SOURCE"] == 1.0 and all(p["NAV_SOURCE"] == 1.0 for _l, _c, p in s.labels())
    nominal = load("typical").get("imu", "gyro_noise")
    seeds = set()
    for k in range(4):
        w, w0 = s.world(k), plain.world(k)
        assert w.current == w0.current and w.mission_name == w0.mission_name
        assert {c: v for c, v in w.columns.items() if not c.startswith("sensors.")} == w0.columns
        g = w.sensors["imu.gyro_noise"]
        assert 0.5 * nominal <= g <= 1.5 * nominal and g != nominal
        assert w.columns["sensors.imu.gyro_noise"] == g and w.sensors["dvl.seabed_depth_m"] in (30.0, 60.0)
        assert s.world(k).sensor_seed == w.sensor_seed
        seeds.add(w.sensor_seed)
    assert len(seeds) == 4
    assert "sensors.imu.gyro_noise" in s.column_names()
    on_truth = load_spec(str(_spec(tmp_path, SENSORS + "[params]\nNAV_SOURCE = 0\n", "truth.toml")))
    assert on_truth.params["NAV_SOURCE"] == 0.0


def test_a_run_with_sensors_flies_its_sampled_figures_on_the_filter(tmp_path):
    """The runner's flight of a world with sensors is the in-process flight on the preset with that run's figures
    and sensor seed, on the filter; its row holds the figures and the navigation error."""
    from gcs.campaign.flight import FlightSetup, fly
    from gcs.campaign.runner import NAV_METRICS, fly_world, run_batch
    from sitl.sensors import load, with_figures
    p = tmp_path / "s.toml"
    p.write_text("controllers = \"lqr\"\ntimeout_s = 60\n" + BASE + """
[sensors]
preset = "typical"
[sensors.imu]
accel_bias = { dist = "uniform", low = 0.05, high = 0.2 }
""")
    s = load_spec(str(p), runs=1)
    w = s.world(0)
    r, summ = fly_world(s, w, "lqr", s.labels()[0][2])
    same = fly(FlightSetup(w.mission, controller="lqr", params={"NAV_SOURCE": 1}, vehicle=None, timeout_s=60.0,
                           sensors=with_figures(load("typical"), w.sensors), sensor_seed=w.sensor_seed))
    assert np.array_equal(r.states, same.states)
    nominal = fly(FlightSetup(w.mission, controller="lqr", params={"NAV_SOURCE": 1}, timeout_s=60.0,
                              sensors=load("typical"), sensor_seed=w.sensor_seed))
    assert not np.array_equal(r.states, nominal.states)        # the sampled bias did reach the plant
    assert r.flight.est_pos is not None and summ["navigation"]["samples"] > 0
    row = run_batch(s, 0, [(0, 0)])["rows"][0]
    assert row["sensors.imu.accel_bias"] == w.sensors["imu.accel_bias"]
    assert set(NAV_METRICS) <= set(row) and row["nav_horizontal_rms_m"] > 0.0 and row["nav_failsafe"] == 0


def test_a_run_that_ends_at_the_surface_short_of_a_deeper_waypoint_is_surfaced(tmp_path):
    """A vertical thruster lost at 5 s: the positively buoyant vehicle comes up and floats short of Table 1's first
    waypoint (at depth), so the run is not a plain time-out but ``surfaced``; the same world without the failure
    times out under way, not surfaced."""
    from gcs.campaign.runner import run_batch
    top = "controllers = \"pid\"\ntimeout_s = 90\n" + BASE
    p = tmp_path / "s.toml"
    p.write_text(top + "[thrusters]\nfail_probability = 1.0\nfail_thruster = 2\nfail_time_s = 5.0\n")
    s = load_spec(str(p), runs=1)
    row = run_batch(s, 0, [(0, 0)])["rows"][0]
    assert row["success"] == 0 and row["reason"].startswith("surfaced: waypoint 1/4 not reached"), row["reason"]
    (tmp_path / "ok.toml").write_text(top)
    ok = load_spec(str(tmp_path / "ok.toml"), runs=1)
    row = run_batch(ok, 0, [(0, 0)])["rows"][0]
    assert not row["reason"].startswith("surfaced"), row["reason"]
