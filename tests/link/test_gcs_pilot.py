"""MANUAL_CONTROL over the ground-station link, in process over real UDP: stick scaling (ArduSub's ranges),
unused axes, another vehicle's sticks, and the pilot-loss timeout to neutral."""
from __future__ import annotations

import math

import pytest

from tests.link.gcs_harness import mavlink

UNUSED = 32767


def _send(b, x=0, y=0, z=500, r=0, target=1):
    b.gcs.mav.manual_control_send(target, x, y, z, r, 0)
    b.step()


def test_sticks_are_normalized_as_ardusub_sends_them(bench):
    p = bench.core.pilot
    _send(bench, x=500, z=1000, r=-1000)
    assert (p.surge, p.heave, p.yaw) == (0.5, 1.0, -1.0)
    _send(bench, x=-1000, z=0, r=250)
    assert (p.surge, p.heave, p.yaw) == (-1.0, -1.0, 0.25)
    _send(bench, x=5000, z=-20, r=-30000)                     # out of range: clamped
    assert (p.surge, p.heave, p.yaw) == (1.0, -1.0, -1.0)
    _send(bench, x=UNUSED, z=UNUSED, r=UNUSED)                # INT16_MAX: axis not used
    assert (p.surge, p.heave, p.yaw) == (0.0, 0.0, 0.0)
    _send(bench, x=800, target=7)                             # for another vehicle: ignored
    assert p.surge == 0.0
    assert p.yaw_rate_rad_s == pytest.approx(math.radians(30.0)) and p.climb_m_s == 0.5
    bench.gcs.mav.param_set_send(1, 1, b"PILOT_YAW_RATE", 60.0, mavlink.MAV_PARAM_TYPE_REAL32)
    bench.expect("PARAM_VALUE", lambda m: m.param_id == "PILOT_YAW_RATE")
    assert p.yaw_rate_rad_s == pytest.approx(math.radians(60.0))


def test_a_silent_pilot_leaves_the_sticks_neutral_and_a_new_one_takes_over(bench):
    p = bench.core.pilot
    _send(bench, x=1000, r=500)
    bench.step(100)                                           # 2 s (wall, simulated): still the pilot's
    assert p.surge == 1.0
    bench.flush()
    bench.step(60)                                            # past PILOT_TIMEOUT (3 s)
    assert (p.surge, p.heave, p.yaw) == (0.0, 0.0, 0.0)
    _, text = bench.expect_text(lambda t: t.startswith("Pilot input lost"))
    assert bench.link.pilot.timeouts == 1
    _send(bench, x=300)
    assert p.surge == 0.3
    bench.expect_text(lambda t: t == "Pilot input back")
