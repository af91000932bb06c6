"""The plant's sensor model (sitl/sensors.py): the files, the error model, the MAVLink frames, auv-sitl --sensors."""
from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

from auv_common.geo import ned_from_global
from sitl.integrate import Rk4
from sitl.sensors import PRESETS, SensorFileError, SensorSuite, load, parse, preset_path
from sitl.vehicle import load_vehicle
from tests.conftest import PYTHON
from tests.sitl.test_hil_support import Autopilot, sitl_args, stop_and_summary

from pymavlink.dialects.v20 import common as mavlink

DT_US = 5000


def _run(preset="typical", seed=0, n=2000, thrust=(0.0, 0.0, 0.0, 0.0), x0=None, spec=None, hook=None):
    """Fly the plant n physics steps with constant thrust; returns (messages, sim, suite)."""
    auv = load_vehicle()
    sim = Rk4(auv, DT_US / 1e6, x0=x0)
    suite = SensorSuite(spec if spec is not None else load(preset), auv, seed=seed)
    mav, rx = mavlink.MAVLink(None), mavlink.MAVLink(None)
    out = []
    suite.sample(0, sim.x, sim.thrust_n)
    for i in range(1, n + 1):
        if hook is not None:
            hook(i, suite)
        sim.step(thrust)
        suite.sample(i * DT_US, sim.x, sim.thrust_n)
        suite.pending(i * DT_US, mav, lambda f: out.extend(rx.parse_buffer(bytes(f)) or ()))
    assert all(m.get_type() != "BAD_DATA" for m in out)
    return out, sim, suite


def _of(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def test_presets_load_and_every_figure_has_a_name():
    for name in PRESETS:
        spec = load(name)
        flat = spec.flat()
        assert flat["imu.rate_hz"] >= 100.0 and flat["imu.rate_hz"] <= 400.0
        assert "dvl.seabed_depth_m" in flat and "gps.fix_delay_s" in flat
    assert load("poor").dropouts and load("poor").get("mag", "hard_iron_x") != 0.0
    assert all(v == 0.0 for k, v in load("ideal").flat().items() if k.split(".")[1] in
               ("noise", "bias", "bias_walk", "quant", "accel_noise", "gyro_noise", "accel_bias", "gyro_bias"))


@pytest.mark.parametrize("edit, words", [
    (("noise = 0.2 ", "noise = -1 "), "[pressure] noise = -1 must be >= 0"),
    (("rate_hz = 200.0", "rate_hz = 'fast'"), "[imu] rate_hz must be a number"),
    (("[gps]", "[gps]\nspeed = 3"), "unknown entry [gps] speed"),
    (("dropouts = []", "dropouts = [[5, 2]]"), "dropouts must be a list of [start_s, end_s]"),
    (("fix_delay_s = 5.0", ""), "missing entry [gps] fix_delay_s"),
    (("[dvl]", "[sonar]\nx = 1\n[dvl]"), "unknown section 'sonar'"),
    (("rate_hz = 50.0 ", "rate_hz = 500.0 "), "[mag] rate_hz = 500 exceeds the IMU rate"),
])
def test_bad_sensor_files_name_the_entry(edit, words):
    text = preset_path("typical").read_text()
    assert edit[0] in text
    with pytest.raises(SensorFileError) as e:
        parse(text.replace(edit[0], edit[1], 1), "bad.toml")
    assert words in str(e.value) and "\n" not in str(e.value)


def test_at_rest_the_imu_reads_minus_g_and_its_noise_matches_the_density():
    msgs, sim, _ = _run("typical", seed=1, n=2000)
    imu = _of(msgs, "HIL_SENSOR")
    assert len(imu) == 2001                                   # 200 Hz, t = 0 .. 10 s
    z = np.array([m.zacc for m in imu[200:]])
    gx = np.array([m.xgyro for m in imu[200:]])
    assert abs(z.mean() + 9.81) < 0.1                         # specific force at rest: -g along body z (FRD)
    # per-sample std = density * sqrt(rate), quantized: 70 ug/sqrt(Hz) at 200 Hz -> 9.7 mm/s^2
    assert 0.007 < z.std() < 0.013
    assert 0.5e-3 < gx.std() < 1.5e-3                         # 3.8 mdps/sqrt(Hz) at 200 Hz -> 0.94 mrad/s
    assert np.allclose(np.round(z / 1.2e-3) * 1.2e-3, z, atol=1e-6)   # quantized to the accelerometer's LSB


def test_specific_force_follows_the_plant_acceleration():
    msgs, sim, _ = _run("ideal", n=400, thrust=(100.0, 100.0, 0.0, 0.0))
    imu = _of(msgs, "HIL_SENSOR")
    u = np.array([m.xacc for m in imu])
    # surge: u_dot = (X + X_u u + X_uu |u| u) / (m - X_udot) > 0 and falling as the drag grows
    assert u[0] == 0.0                                        # t = 0: no thrust yet, at rest
    assert 0.40 < u[1] < 0.46 and u[-1] < u[1] and u[-1] > 0.0
    assert all(abs(m.zacc + 9.81) < 0.05 for m in imu)


def test_same_seed_same_measurements_other_seed_other_noise():
    a, _, _ = _run("typical", seed=7, n=400)
    b, _, _ = _run("typical", seed=7, n=400)
    c, _, _ = _run("typical", seed=8, n=400)
    key = lambda ms: [(m.get_type(), tuple(m.to_dict().values())) for m in ms]   # noqa: E731
    assert key(a) == key(b)
    assert key(a) != key(c)


def test_pressure_gives_depth_through_the_water_density():
    x0 = load_vehicle().rest_state()
    x0[8] = 12.0
    msgs, sim, _ = _run("ideal", n=200, x0=x0)
    p = [m.abs_pressure for m in _of(msgs, "HIL_SENSOR") if m.fields_updated & 0x200]
    assert len(p) == 21                                       # 20 Hz, t = 0 .. 1 s
    depth = (p[-1] - 1013.25) * 100.0 / (1025.0 * 9.81)
    assert abs(depth - sim.x[8]) < 1e-3


def test_dvl_bottom_lock_lost_above_its_altitude_and_in_scheduled_dropouts():
    text = preset_path("ideal").read_text().replace("dropouts = []", "dropouts = [[2.0, 3.0]]")
    x0 = load_vehicle().rest_state()
    x0[8] = 10.0
    msgs, _, suite = _run(spec=parse(text, "t.toml"), n=1000, x0=x0)      # 5 s at 10 m over a 40 m seabed
    t = [m.usec for m in _of(msgs, "VISION_SPEED_ESTIMATE")]
    assert len(t) == 41 - 8                                   # 8 Hz, t = 0 .. 5 s, none in [2, 3) s
    assert not any(2_000_000 <= s < 3_000_000 for s in t)
    assert suite.counts["dvl_no_lock"] == 8
    high = preset_path("ideal").read_text().replace("seabed_depth_m = 40.0", "seabed_depth_m = 70.0")
    msgs, _, suite = _run(spec=parse(high, "t.toml"), n=200, x0=x0)        # 60 m altitude > 50 m
    assert not _of(msgs, "VISION_SPEED_ESTIMATE") and suite.counts["dvl_no_lock"] > 0


def test_gps_fix_only_near_the_surface_after_the_fix_delay():
    msgs, sim, _ = _run("typical", seed=2, n=2000)            # floating at rest: antenna 8 cm out
    gps = _of(msgs, "HIL_GPS")
    fixed = [m for m in gps if m.fix_type == 3]
    assert fixed and min(m.time_usec for m in fixed) >= 5_000_000             # fix_delay_s = 5
    n, e = ned_from_global(fixed[-1].lat * 1e-7, fixed[-1].lon * 1e-7, 38.40, -9.30)
    assert math.hypot(n, e) < 10.0
    x0 = load_vehicle().rest_state()
    x0[8] = 3.0
    msgs, _, _ = _run("typical", seed=2, n=2000, x0=x0)
    assert all(m.fix_type < 2 for m in _of(msgs, "HIL_GPS"))


def test_magnetometer_hard_iron_biases_the_heading():
    def heading(msgs):
        m = _of(msgs, "HIL_SENSOR")[-1]
        return math.degrees(math.atan2(-m.ymag, m.xmag))
    ideal, _, _ = _run("ideal", n=100)
    poor, _, _ = _run("poor", n=100)
    assert abs(heading(ideal) - 1.5) < 0.01                   # heading 0 is 1.5 deg east of magnetic north
    assert abs(heading(poor) - heading(ideal)) > 2.0                # hard iron: degrees, varying with heading


def test_auv_sitl_sends_the_sensor_messages_in_lockstep(spawn, udp_port):
    proc = spawn(sitl_args(udp_port, "--sensors", "typical", "--seed", "4"), name="sitl")
    ap = Autopilot(udp_port)
    try:
        ap.fly(50, [0.0, 0.0, 0.0, 0.0])
    finally:
        ap.close()
    kinds = [m.get_type() for m in ap.received]
    assert kinds.count("ODOMETRY") >= 51
    assert kinds.count("HIL_SENSOR") >= 200                   # 4 per 20 ms period
    assert "VISION_SPEED_ESTIMATE" in kinds and "HIL_GPS" in kinds
    # every IMU sample of a period arrives before the state that ends it
    odo = [i for i, k in enumerate(kinds) if k == "ODOMETRY"]
    last = [m for m in ap.received if m.get_type() == "HIL_SENSOR"][-1]
    assert last.time_usec <= ap.received[odo[-1]].time_usec
    assert "sensors:" in stop_and_summary(proc)


@pytest.mark.parametrize("args, words", [
    (["--sensors", "nope"], "--sensors nope: neither a preset"),
    (["--seed", "3"], "--seed applies with --sensors only"),
    (["--sensor", "imu.gyro_noise=1"], "--sensor applies with --sensors only"),
    (["--sensors", "typical", "--sensor", "imu.gyro_noise"], "expected NAME=VALUE"),
    (["--sensors", "typical", "--sensor", "imu.nope=1"], "'imu.nope': unknown"),
    (["--sensors", "typical", "--rate", "100", "--substeps", "1"], "IMU rate 200 Hz exceeds the physics rate 100 Hz"),
])
def test_bad_sensor_options_are_one_line_exit_2(args, words):
    r = subprocess.run([PYTHON, "-m", "sitl", "--listen", "udpin:127.0.0.1:0", *args], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2
    assert words in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_figure_replaced_by_name_is_checked_and_used():
    from sitl.sensors import with_figures
    spec = with_figures(load("ideal"), {"imu.accel_noise": 6.86e-4, "dvl.seabed_depth_m": 15.0})
    assert spec.get("imu", "accel_noise") == 6.86e-4 and spec.flat()["dvl.seabed_depth_m"] == 15.0
    assert load("ideal").get("imu", "accel_noise") == 0.0                    # the preset itself is untouched
    msgs, _, _ = _run(spec=spec, n=400)
    z = np.array([m.zacc for m in _of(msgs, "HIL_SENSOR")][100:])
    assert 0.007 < z.std() < 0.013                                           # the noise is the new figure's
    for figures, words in (({"imu.speed": 1.0}, "'imu.speed': unknown"),
                           ({"gps.noise": -1.0}, "gps.noise = -1.0: must be >= 0"),
                           ({"dvl.min_altitude_m": 60.0}, "min_altitude_m must be below max_altitude_m")):
        with pytest.raises(SensorFileError, match=re_escape(words)):
            with_figures(load("typical"), figures)


def re_escape(text):
    import re
    return re.escape(text)


def test_auv_sitl_sensor_option_replaces_a_figure(spawn, udp_port):
    proc = spawn(sitl_args(udp_port, "--sensors", "ideal", "--sensor", "imu.gyro_bias=0.01", "--seed", "1"),
                 name="sitl")
    ap = Autopilot(udp_port)
    try:
        ap.fly(5, [0.0, 0.0, 0.0, 0.0])
    finally:
        ap.close()
    gx = [m for m in ap.received if m.get_type() == "HIL_SENSOR"]
    assert len(gx) > 10 and all(abs(m.xgyro) > 1e-6 for m in gx)              # a gyro bias, no noise
    assert len({round(m.xgyro, 9) for m in gx}) == 1
    stop_and_summary(proc)
