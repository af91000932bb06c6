"""MissionStore: item <-> local NED conversion, validation result codes, atomic replacement; geo accuracy."""
from __future__ import annotations

import math

import pytest

from auv_common import geo
from firmware_py.mission import store as ms
from firmware_py.mission.store import MissionItemError, MissionLimits, MissionStore

HOME = (38.40, -9.30)
NAN = float("nan")
INF = float("inf")


def make_store(**kw) -> MissionStore:
    return MissionStore(*HOME, **kw)


def wp(store: MissionStore, seq: int, north: float, east: float, depth: float, frame=ms.FRAME_GLOBAL_RELATIVE_ALT_INT,
       params=(0.0, 0.0, 0.0, NAN)) -> ms.MissionItem:
    """Decode an item built the way a ground station builds it from a local waypoint."""
    if frame == ms.FRAME_LOCAL_NED:
        return store.decode(seq, frame, ms.MAV_CMD_NAV_WAYPOINT, params, round(north * 1e4), round(east * 1e4),
                            depth, is_int=True)
    lat, lon = geo.global_from_ned(north, east, *HOME)
    return store.decode(seq, frame, ms.MAV_CMD_NAV_WAYPOINT, params, round(lat * 1e7), round(lon * 1e7), -depth,
                        is_int=True)


# ---------------------------------------------------------------------------------------------- geo
def _enu_exact(lat: float, lon: float, home_lat: float, home_lon: float) -> tuple[float, float]:
    """North, east of (lat, lon) about home on WGS-84, through ECEF (no approximation)."""
    a, f = 6378137.0, 1.0 / 298.257223563
    e2 = f * (2.0 - f)

    def ecef(la_deg, lo_deg):
        la, lo = math.radians(la_deg), math.radians(lo_deg)
        n = a / math.sqrt(1.0 - e2 * math.sin(la) ** 2)
        return n * math.cos(la) * math.cos(lo), n * math.cos(la) * math.sin(lo), n * (1.0 - e2) * math.sin(la)

    x, y, z = ecef(lat, lon)
    x0, y0, z0 = ecef(home_lat, home_lon)
    dx, dy, dz = x - x0, y - y0, z - z0
    la, lo = math.radians(home_lat), math.radians(home_lon)
    east = -math.sin(lo) * dx + math.cos(lo) * dy
    north = -math.sin(la) * math.cos(lo) * dx - math.sin(la) * math.sin(lo) * dy + math.cos(la) * dz
    return north, east


@pytest.mark.parametrize("home_lat, dist_m, rel_bound", [(38.4, 100.0, 0.003), (38.4, 1000.0, 0.003),
                                                         (0.0, 5000.0, 0.0068), (60.0, 5000.0, 0.003)])
def test_flat_earth_accuracy_against_wgs84(home_lat, dist_m, rel_bound):
    """The documented error (docs in geo.py): 0.28 % of the distance at 38.4 deg, 0.67 % at the equator."""
    worst = 0.0
    for k in range(24):
        b = math.radians(15.0 * k)
        n, e = dist_m * math.cos(b), dist_m * math.sin(b)
        lat, lon = geo.global_from_ned(n, e, home_lat, -9.3)
        n2, e2 = _enu_exact(lat, lon, home_lat, -9.3)
        worst = max(worst, math.hypot(n2 - n, e2 - e))
    assert worst < rel_bound * dist_m
    assert worst > 0.1 * rel_bound * dist_m       # the bound is not vacuous: the sphere does differ


def test_geo_known_values_and_inverse():
    # one degree of latitude on the 6378100 m sphere; east shrinks with cos(latitude)
    n, e = geo.ned_from_global(39.40, -9.30, *HOME)
    assert n == pytest.approx(111318.845, abs=1e-3) and e == 0.0
    n, e = geo.ned_from_global(38.40, -8.30, *HOME)
    assert e == pytest.approx(111318.845 * math.cos(math.radians(38.4)), abs=1e-3) and n == 0.0
    for north, east in ((10.0, 20.0), (-3000.0, 4000.0), (0.0, -0.5)):
        lat, lon = geo.global_from_ned(north, east, *HOME)
        assert geo.ned_from_global(lat, lon, *HOME) == pytest.approx((north, east), abs=1e-6)


def test_geo_crosses_the_antimeridian():
    lat, lon = geo.global_from_ned(0.0, 1000.0, 10.0, 179.9995)
    assert -180.0 <= lon < -179.99
    n, e = geo.ned_from_global(lat, lon, 10.0, 179.9995)
    assert e == pytest.approx(1000.0, abs=1e-6)


# ----------------------------------------------------------------------------------------- conversion
def test_global_relative_alt_int_item_to_local_ned():
    s = make_store()
    it = wp(s, 1, 10.0, 20.0, 10.0)
    # 1e-7 deg quantization: 1.1 cm north, 0.9 cm east
    assert it.north_m == pytest.approx(10.0, abs=0.012)
    assert it.east_m == pytest.approx(20.0, abs=0.01)
    assert it.depth_m == 10.0                    # altitude -10 relative to home at the surface = 10 m deep
    assert it.seq == 1 and it.command == 16


@pytest.mark.parametrize("frame", [ms.FRAME_GLOBAL, ms.FRAME_GLOBAL_INT, ms.FRAME_GLOBAL_RELATIVE_ALT,
                                   ms.FRAME_GLOBAL_RELATIVE_ALT_INT])
def test_every_global_frame_reads_depth_as_negative_altitude(frame):
    """GLOBAL is AMSL, but home is at the surface at AMSL 0, so every global frame gives depth = -z."""
    s = make_store()
    lat, lon = geo.global_from_ned(40.0, 20.0, *HOME)
    it = s.decode(2, frame, 16, (0, 0, 0, 0), lat, lon, -20.0, is_int=False)
    assert (it.north_m, it.east_m, it.depth_m) == pytest.approx((40.0, 20.0, 20.0), abs=1e-6)


def test_altitude_zero_is_the_surface_not_keep_depth():
    s = make_store()
    it = wp(s, 4, 80.0, 60.0, 0.0)
    assert it.depth_m == 0.0 and math.copysign(1.0, it.depth_m) == 1.0


def test_local_ned_int_is_scaled_by_1e4_and_float_is_metres():
    s = make_store()
    it = s.decode(1, ms.FRAME_LOCAL_NED, 16, (0, 0, 0, 0), 500000, -123456, 7.5, is_int=True)
    assert (it.north_m, it.east_m, it.depth_m) == (50.0, -12.3456, 7.5)
    it = s.decode(1, ms.FRAME_LOCAL_NED, 16, (0, 0, 0, 0), 50.0, -12.3456, 7.5, is_int=False)
    assert (it.north_m, it.east_m, it.depth_m) == (50.0, -12.3456, 7.5)


def test_params_hold_and_radius_nan_is_unset():
    s = make_store()
    it = wp(s, 1, 1.0, 1.0, 1.0, params=(5.0, 3.0, 0.0, NAN))
    assert (it.hold_s, it.radius_m) == (5.0, 3.0)
    it = wp(s, 1, 1.0, 1.0, 1.0, params=(NAN, NAN, NAN, NAN))
    assert (it.hold_s, it.radius_m) == (0.0, 0.0)


def test_item_fields_serve_back_exactly_what_was_uploaded():
    s = make_store()
    lat7, lon7 = 384000901, -93000123
    a = s.decode(1, ms.FRAME_GLOBAL_RELATIVE_ALT_INT, 16, (2.0, 4.0, 0.0, NAN), lat7, lon7, -10.0, is_int=True)
    b = s.decode(2, ms.FRAME_LOCAL_NED, 16, (0.0, 0.0, 0.0, 0.0), 123457, -98765, 3.25, is_int=True)
    s.replace([s.home, a, b])
    f = s.item_fields(1, is_int=True)
    assert (f["x"], f["y"], f["z"], f["frame"], f["param1"], f["param2"]) == (lat7, lon7, -10.0, 6, 2.0, 4.0)
    assert math.isnan(f["param4"])
    f = s.item_fields(2, is_int=True)
    assert (f["x"], f["y"], f["z"], f["frame"]) == (123457, -98765, 3.25, 1)
    f = s.item_fields(2, is_int=False)                       # legacy MISSION_ITEM: metres as floats
    assert (f["x"], f["y"]) == pytest.approx((12.3457, -9.8765))
    f = s.item_fields(1, is_int=False)
    assert (f["x"], f["y"]) == pytest.approx((38.4000901, -9.3000123), abs=1e-12)


def test_item_zero_is_home_whatever_was_sent():
    s = make_store()
    it = s.decode(0, 99, 999, (NAN, NAN, NAN, NAN), 0, 0, 1234.0, is_int=True)
    assert it is s.home
    f = s.item_fields(0, is_int=True)
    assert (f["x"], f["y"], f["z"], f["frame"]) == (384000000, -93000000, 0.0, ms.FRAME_GLOBAL)


# ----------------------------------------------------------------------------------------- validation
CASES = [
    # (what, frame, command, params, x, y, z (altitude or down), result)
    ("terrain frame", 10, 16, (0, 0, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_UNSUPPORTED_FRAME),
    ("body frame", 8, 16, (0, 0, 0, 0), 0, 0, 5.0, ms.MAV_MISSION_UNSUPPORTED_FRAME),
    ("loiter command", 6, 17, (0, 0, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_UNSUPPORTED),
    ("do-change-speed", 2, 178, (0, 1, -1, 0), 0, 0, 0.0, ms.MAV_MISSION_UNSUPPORTED),
    ("negative hold", 6, 16, (-1, 0, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM1),
    ("infinite hold", 6, 16, (INF, 0, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM1),
    ("negative radius", 6, 16, (0, -2, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM2),
    ("huge radius", 6, 16, (0, 1e4, 0, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM2),
    ("infinite pass radius", 6, 16, (0, 0, -INF, 0), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM3),
    ("infinite yaw", 6, 16, (0, 0, 0, INF), 384000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM4),
    ("latitude beyond the pole", 6, 16, (0, 0, 0, 0), 950000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude beyond 180", 6, 16, (0, 0, 0, 0), 384000000, -1900000000, -5.0, ms.MAV_MISSION_INVALID_PARAM6_Y),
    ("too far from home", 6, 16, (0, 0, 0, 0), 385000000, -93000000, -5.0, ms.MAV_MISSION_INVALID_PARAM5_X),
    ("local x nan", 1, 16, (0, 0, 0, 0), NAN, 0.0, 5.0, ms.MAV_MISSION_INVALID_PARAM5_X),
    ("local y inf", 1, 16, (0, 0, 0, 0), 0.0, INF, 5.0, ms.MAV_MISSION_INVALID_PARAM6_Y),
    ("z nan", 6, 16, (0, 0, 0, 0), 384000000, -93000000, NAN, ms.MAV_MISSION_INVALID_PARAM7),
    ("above the surface", 6, 16, (0, 0, 0, 0), 384000000, -93000000, 2.0, ms.MAV_MISSION_INVALID_PARAM7),
    ("local above the surface", 1, 16, (0, 0, 0, 0), 0.0, 0.0, -0.5, ms.MAV_MISSION_INVALID_PARAM7),
    ("below the rated depth", 6, 16, (0, 0, 0, 0), 384000000, -93000000, -3000.5, ms.MAV_MISSION_INVALID_PARAM7),
]


@pytest.mark.parametrize("what, frame, command, params, x, y, z, result", CASES, ids=[c[0] for c in CASES])
def test_invalid_items_get_their_result_code(what, frame, command, params, x, y, z, result):
    s = make_store()
    is_int = frame != 1
    with pytest.raises(MissionItemError) as ei:
        s.decode(3, frame, command, params, x, y, z, is_int=is_int)
    assert ei.value.result == result
    assert "item 3" in str(ei.value) and "\n" not in str(ei.value)


def test_limits_are_the_rated_depth_and_distance_by_default_and_configurable():
    s = make_store()
    assert wp(s, 1, 0.0, 0.0, 3000.0).depth_m == 3000.0     # exactly the rated depth is allowed
    assert wp(s, 1, 4990.0, 0.0, 1.0).north_m == pytest.approx(4990.0, abs=0.02)
    s.limits = MissionLimits(max_depth_m=50.0, max_dist_m=100.0)
    with pytest.raises(MissionItemError) as ei:
        wp(s, 1, 0.0, 0.0, 60.0)
    assert ei.value.result == ms.MAV_MISSION_INVALID_PARAM7
    with pytest.raises(MissionItemError) as ei:
        wp(s, 1, 80.0, 80.0, 1.0)                          # 113 m from home
    assert ei.value.result == ms.MAV_MISSION_INVALID_PARAM5_X


# ---------------------------------------------------------------------------------------- replacement
def test_replace_is_atomic_and_notifies_only_on_success():
    seen = []
    s = make_store(on_change=lambda wps: seen.append([(w.north_m, w.east_m, w.depth_m) for w in wps]))
    table1 = [(10, 20, 10), (40, 20, 20), (50, 50, 10), (80, 60, 0)]
    items = [s.home] + [wp(s, i + 1, *p, frame=ms.FRAME_LOCAL_NED) for i, p in enumerate(table1)]
    s.replace(items)
    assert s.count == 5 and s.version == 1
    assert seen == [[tuple(map(float, p)) for p in table1]]
    # a mission with a gap in the sequence numbers changes nothing
    bad = [s.home, items[1], items[3]]
    with pytest.raises(MissionItemError) as ei:
        s.replace(bad)
    assert ei.value.result == ms.MAV_MISSION_INVALID_SEQUENCE
    assert s.count == 5 and s.version == 1 and len(seen) == 1
    s.clear()
    assert s.count == 1 and s.waypoints == [] and seen[-1] == []


def test_replace_restores_the_old_mission_when_the_consumer_refuses():
    calls = []

    def consumer(wps):
        calls.append(len(wps))
        if len(wps) == 2:
            raise ValueError("refused")

    s = make_store(on_change=consumer)
    one = [s.home, wp(s, 1, 5, 5, 5)]
    s.replace(one)
    with pytest.raises(ValueError):
        s.replace([s.home, wp(s, 1, 1, 1, 1), wp(s, 2, 2, 2, 2)])
    assert s.count == 2 and s.item(1).north_m == pytest.approx(5.0, abs=0.02) and calls == [1, 2]


def test_no_space_beyond_the_core_capacity():
    s = make_store()
    items = [s.home] + [wp(s, i, 1.0, 1.0, 1.0) for i in range(1, ms.MAX_WAYPOINTS + 2)]
    with pytest.raises(MissionItemError) as ei:
        s.replace(items)
    assert ei.value.result == ms.MAV_MISSION_NO_SPACE and s.count == 1
    s.replace(items[:-1])
    assert s.count == ms.MAX_WAYPOINTS + 1


def test_bad_home_is_refused():
    with pytest.raises(ValueError):
        MissionStore(NAN, 0.0)
    with pytest.raises(ValueError):
        MissionStore(91.0, 0.0)
