"""``auv-gcs`` against the real autopilot process (and the real plant, lockstep at real-time pace) over UDP:
every mission format round-trips (upload, download, compare), malformed or refused missions leave the vehicle's
mission untouched, commands and modes, parameters, and the errors a user sees."""
from __future__ import annotations

import subprocess

import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from auv_common.geo import global_from_ned
from gcs.client import LinkError, VehicleClient
from gcs.missions import FRAME_LOCAL_NED, Home, load_mission, save_mission, table1_path
from tests.conftest import PYTHON, Proc, free_udp_port

mavlink = mavutil.mavlink
HOME = Home(38.40, -9.30, 0.0)


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """sitl + firmware; yields the ground-station URL. Both stopped by PID at the end, pass or fail."""
    d = tmp_path_factory.mktemp("vehicle")
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    procs = []
    try:
        procs.append(Proc([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--speedup", "1",
                           "--quiet"], d / "sitl.log"))
        procs.append(Proc([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}",
                           "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--home", f"{HOME.lat_deg},{HOME.lon_deg}"],
                          d / "firmware.log"))
        yield f"udpin:127.0.0.1:{gcs_port}"
    finally:
        for p in reversed(procs):
            p.stop()


def gcs_cli(url: str, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, "-m", "gcs", "--connect", url, "--timeout", "20", *args],
                          capture_output=True, text=True, timeout=timeout_s)


def _ok(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
    return r.stdout


def _one_line_error(r: subprocess.CompletedProcess, code: int) -> str:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("vehicle:")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def _same_local(a, b, tol_m: float) -> None:
    assert len(a) == len(b)
    for (an, ae, ad), (bn, be, bd) in zip(a, b):
        assert abs(an - bn) < tol_m and abs(ae - be) < tol_m and abs(ad - bd) < 1e-3, ((an, ae, ad), (bn, be, bd))


def test_local_table_round_trips_as_global_items(vehicle, tmp_path):
    _ok(gcs_cli(vehicle, "upload", str(table1_path())))
    out = tmp_path / "back.toml"
    _ok(gcs_cli(vehicle, "download", str(out)))
    back = load_mission(out)
    assert back.home is not None and abs(back.home.lat_deg - HOME.lat_deg) < 1e-7
    # 1e-7 deg quantization of MISSION_ITEM_INT: about 1 cm
    _same_local(load_mission(table1_path()).local_points(), back.local_points(), 0.02)


def test_local_frame_round_trips_exactly(vehicle, tmp_path):
    src = tmp_path / "m.csv"
    src.write_text("x,y,z,radius_m,hold_s\n10.5,-20.25,10,3,2\n40,20,20.5,0,0\n")
    _ok(gcs_cli(vehicle, "upload", "--local", str(src)))
    home, m = _download_in_process(vehicle)
    assert all(it.frame == FRAME_LOCAL_NED for it in m.items)
    assert [(it.x, it.y, it.z, it.radius_m, it.hold_s) for it in m.items] == \
        [(10.5, -20.25, 10.0, 3.0, 2.0), (40.0, 20.0, 20.5, 0.0, 0.0)]


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
def test_global_formats_round_trip(vehicle, tmp_path, ext):
    g = load_mission(table1_path()).to_global(HOME)
    src, back = tmp_path / f"m{ext}", tmp_path / f"back{ext}"
    save_mission(g, src)
    _ok(gcs_cli(vehicle, "upload", str(src)))
    _ok(gcs_cli(vehicle, "download", str(back)))
    a, b = load_mission(src), load_mission(back)
    assert len(a.items) == len(b.items) == 4
    for x, y in zip(a.items, b.items):
        assert x.frame == y.frame and x.command == y.command == 16
        assert abs(x.x - y.x) <= 1.01e-7 and abs(x.y - y.y) <= 1.01e-7 and abs(x.z - y.z) < 1e-4


def test_a_generic_autopilot_gets_no_home_item(vehicle, tmp_path):
    # GCS_ARDUPILOT = 0: the vehicle numbers the waypoints from 0; the client follows the HEARTBEAT's autopilot
    _ok(gcs_cli(vehicle, "param", "set", "GCS_ARDUPILOT", "0"))
    try:
        _ok(gcs_cli(vehicle, "upload", str(table1_path())))
        with VehicleClient(vehicle) as c:
            c.wait_heartbeat(20)
            assert not c.home_on_wire
            c.conn.mav.mission_request_list_send(c.target_system, c.target_component, 0)
            assert c.wait("MISSION_COUNT", 5.0, "MISSION_COUNT").count == 4      # the four waypoints, no home
            home, m = c.download_mission()
        assert home is not None and abs(home.lat_deg - HOME.lat_deg) < 1e-7     # from HOME_POSITION
        _same_local(load_mission(table1_path()).local_points(), m.local_points(), 0.02)
        out = tmp_path / "back.toml"
        _ok(gcs_cli(vehicle, "download", str(out)))
        _same_local(load_mission(table1_path()).local_points(), load_mission(out).local_points(), 0.02)
    finally:
        _ok(gcs_cli(vehicle, "param", "set", "GCS_ARDUPILOT", "1"))


def _download_in_process(url):
    with VehicleClient(url) as c:
        c.wait_heartbeat(20)
        return c.download_mission()


def test_malformed_or_refused_missions_upload_nothing(vehicle, tmp_path):
    _ok(gcs_cli(vehicle, "upload", str(table1_path())))
    _home, before = _download_in_process(vehicle)
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "version": 1, "mission": {"items": [\n'
                   '  {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, 38.4, "x", -5]}]}}\n')
    line = _one_line_error(gcs_cli(vehicle, "upload", str(bad)), 2)
    assert str(bad) in line and ":2:" in line and "params[5]" in line
    csv_bad = tmp_path / "bad.csv"
    csv_bad.write_text("x,y,z\n1,2,3\n4,five,6\n")
    line = _one_line_error(gcs_cli(vehicle, "upload", str(csv_bad)), 2)
    assert f"{csv_bad}:3: y:" in line
    # parsed fine, refused by the vehicle (deeper than its rated 3000 m): the transfer fails atomically
    deep = tmp_path / "deep.csv"
    deep.write_text("x,y,z\n10,20,10\n20,20,3500\n")
    line = _one_line_error(gcs_cli(vehicle, "upload", str(deep)), 1)
    assert "mission upload refused: MAV_MISSION_INVALID_PARAM7" in line
    _home, after = _download_in_process(vehicle)
    assert after.items == before.items


def test_clear_empties_the_mission(vehicle):
    _ok(gcs_cli(vehicle, "upload", str(table1_path())))
    _ok(gcs_cli(vehicle, "clear"))
    _home, m = _download_in_process(vehicle)
    assert m.items == ()


def test_arm_mode_start_and_errors(vehicle):
    _ok(gcs_cli(vehicle, "upload", str(table1_path())))
    _ok(gcs_cli(vehicle, "arm"))
    _ok(gcs_cli(vehicle, "mode", "poshold"))
    with VehicleClient(vehicle) as c:
        hb = c.wait_heartbeat(20)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 16
        c.set_mode("MANUAL")
    _ok(gcs_cli(vehicle, "start"))                       # MISSION_START enters AUTO at waypoint 1
    with VehicleClient(vehicle) as c:
        c.wait_heartbeat(20)
        assert c.custom_mode == 3
        cur = c.wait("MISSION_CURRENT", 10, "MISSION_CURRENT")
        assert cur.seq >= 1
    _ok(gcs_cli(vehicle, "disarm"))
    with VehicleClient(vehicle) as c:
        hb = c.wait_heartbeat(20)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    line = _one_line_error(gcs_cli(vehicle, "mode", "CRUISE"), 2)
    assert "unknown mode 'CRUISE'" in line and "POSHOLD" in line and "SURFACE" in line


def test_params_get_set_refuse_save_load(vehicle, tmp_path):
    assert _ok(gcs_cli(vehicle, "param", "set", "WP_KU", "0.7")).split() == ["WP_KU", "0.7"]
    assert _ok(gcs_cli(vehicle, "param", "get", "wp_ku")).split() == ["WP_KU", "0.7"]
    line = _one_line_error(gcs_cli(vehicle, "param", "set", "WP_KU", "99"), 1)
    assert "WP_KU" in line and "refused 99" in line and "kept 0.7" in line
    assert "out of range [0, 3]" in line                  # the vehicle's reason, sent just after its answer
    line = _one_line_error(gcs_cli(vehicle, "param", "get", "NO_SUCH_PARAM"), 1)
    assert "NO_SUCH_PARAM" in line
    listing = _ok(gcs_cli(vehicle, "param", "list"))
    names = [ln.split()[0] for ln in listing.splitlines()]
    assert len(names) > 20 and "ALLOC_BETA" in names and len(set(names)) == len(names)
    saved = tmp_path / "p.toml"
    _ok(gcs_cli(vehicle, "param", "save", str(saved)))
    assert "[WP]" in saved.read_text() and "KU = 0.7" in saved.read_text()
    _ok(gcs_cli(vehicle, "param", "set", "WP_KU", "0.5"))
    one = tmp_path / "one.parm"
    one.write_text("# MAVProxy format\nWP_KU 0.65\n")
    _ok(gcs_cli(vehicle, "param", "load", str(one)))
    assert _ok(gcs_cli(vehicle, "param", "get", "WP_KU")).split() == ["WP_KU", "0.65"]
    out = _ok(gcs_cli(vehicle, "param", "load", str(saved), timeout_s=120))
    assert "loaded" in out
    assert _ok(gcs_cli(vehicle, "param", "get", "WP_KU")).split() == ["WP_KU", "0.7"]


def test_goto_enters_guided_and_sets_the_target(vehicle):
    _one_line_error(gcs_cli(vehicle, "goto", "10", "5", "-2"), 2)            # above the surface
    _one_line_error(gcs_cli(vehicle, "goto", "10", "x", "2"), 2)
    out = _ok(gcs_cli(vehicle, "goto", "12", "-6", "3"))
    assert "GUIDED" in out
    with VehicleClient(vehicle) as c:
        c.wait_heartbeat(20)
        hb = c.wait("HEARTBEAT", 5, "HEARTBEAT", cond=lambda m: m.type == mavlink.MAV_TYPE_SUBMARINE)
        assert hb.custom_mode == 4                                            # GUIDED
        lat, lon = global_from_ned(120.0, 0.0, HOME.lat_deg, HOME.lon_deg)
        with pytest.raises(LinkError, match="DENIED"):
            c.goto(lat, lon, 5000.0)                                          # below the rated depth
    line = _one_line_error(gcs_cli(vehicle, "goto", "--global", "38.4", "-9.3", "6000"), 1)
    assert "DENIED" in line and "rated" in line                               # the vehicle's reason


def test_no_vehicle_is_a_one_line_error():
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--timeout", "0.5",
                        "arm"], capture_output=True, text=True, timeout=30)
    line = _one_line_error(r, 1)
    assert "no vehicle heartbeat" in line


@pytest.mark.parametrize("url, text", [
    ("udpin:127.0.0.1:notaport", "--connect: 'udpin:127.0.0.1:notaport' is not PREFIX:HOST:PORT with a port in "
                                 "1..65535"),
    ("/dev/no_such_tty,57600", "--connect: '/dev/no_such_tty,57600' is neither udpin:/udpout:/tcp:HOST:PORT nor an "
                               "existing serial device"),
    ("/dev/no_such_tty,fast", "--connect: '/dev/no_such_tty,fast': baud rate 'fast' is not a positive integer"),
])
def test_a_connection_that_cannot_open_is_a_usage_error(url, text):
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", url, "--timeout", "0.5", "arm"],
                       capture_output=True, text=True, timeout=30)
    assert text in _one_line_error(r, 2)
