"""The plant link in one process, over real UDP, against a scripted plant socket (pymavlink encodes and decodes).

Lockstep rules: a new stamp is one tick, a duplicate is answered from the cache with the same command and no
step, a backwards stamp resets the controllers; bad datagrams are counted and dropped; silence raises the
plant failsafe (thrust zero) and the next state clears it.
"""
from __future__ import annotations

import math
import time

import pytest

from pymavlink.dialects.v20 import common as mavlink  # conftest set MAVLINK20 first

from firmware_py.flight.core import AutopilotCore, Mode, Waypoint
from firmware_py.config.gains import load_gains
from firmware_py.hal.sim import SimLink
from firmware_py.config.params import build_default_table
from firmware_py.runtime.perf import Perf
from firmware_py.config.process_params import declare_process_params
from firmware_py.flight.topics import FAILSAFE_PLANT, Health
from tests.fwproc import NAN21, ScriptedPlant, quaternion

def make_core():
    gains = load_gains()
    params = build_default_table(gains)
    declare_process_params(params)
    return AutopilotCore(params, gains)


@pytest.fixture
def rig():
    plant = ScriptedPlant()
    core = make_core()
    health = Health()
    perf = Perf(50.0)
    notes = []
    link = SimLink(f"udpout:127.0.0.1:{plant.port}", core, health, perf, lockstep=True, timeout_s=0.3,
                   notify=lambda sev, text: notes.append((sev, text)))
    ticks = []

    def on_tick(t_s, dt_s, wall_s):
        ticks.append((t_s, dt_s))
        core.step(dt_s)
        link.send_actuators()

    link.on_tick = on_tick
    link.heartbeat()
    hb = plant.recv(type_="HEARTBEAT")
    assert hb is not None and hb.type == mavlink.MAV_TYPE_SUBMARINE
    yield plant, core, health, link, ticks, notes
    link.close()
    plant.close()


def exchange(plant, link, t_us, **kw):
    plant.odometry(t_us, **kw)
    for _ in range(50):
        if link.poll(0.05):
            break
    return plant.recv()


def test_state_in_command_out_and_quaternion_to_euler(rig):
    plant, core, health, link, ticks, notes = rig
    core.set_mission([Waypoint(10.0, 20.0, 10.0), Waypoint(40.0, 20.0, 20.0)])
    core.arm(True)
    assert core.set_mode(Mode.AUTO)
    # attitude: roll 10 deg, pitch -5 deg, yaw 120 deg (zyx), as the plant encodes it
    phi, theta, psi = math.radians(10), math.radians(-5), math.radians(120)
    q = quaternion(phi, theta, psi)
    reply = exchange(plant, link, 1_000_000, x=1.0, y=2.0, z=3.0, q=q, uvw=(0.4, 0.1, -0.05),
                     pqr=(0.01, 0.02, -0.03))
    assert reply is not None
    st = core.state
    assert st.valid and st.time_us == 1_000_000
    assert (st.x, st.y, st.z) == pytest.approx((1.0, 2.0, 3.0))
    assert (st.phi, st.theta, st.psi) == pytest.approx((phi, theta, psi), abs=1e-6)
    assert (st.u, st.v, st.w, st.p, st.q, st.r) == pytest.approx((0.4, 0.1, -0.05, 0.01, 0.02, -0.03), abs=1e-7)
    assert health.plant_ok and health.plant_seen and health.plant_rx == 1
    assert reply.time_usec == 1_000_000
    assert reply.flags == mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    assert reply.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert reply.controls[:4] == pytest.approx(list(core.out.command), abs=1e-6)
    assert any(abs(c) > 1e-3 for c in reply.controls[:4])      # flying a mission: some thrust
    assert reply.controls[4:] == [0.0] * 12
    assert ticks == [(1.0, pytest.approx(0.02))]                # first stamp: the nominal step


def test_duplicate_answered_from_cache_without_a_step(rig):
    plant, core, health, link, ticks, notes = rig
    core.set_mission([Waypoint(10.0, 20.0, 10.0)])
    core.arm(True)
    core.set_mode(Mode.AUTO)
    first = exchange(plant, link, 0, x=0.0)
    second = exchange(plant, link, 20_000, x=0.01, uvw=(0.05, 0.0, 0.0))
    cmd = list(second.controls[:4])
    # the same stamp again, with a different body (a real retry repeats it; this proves no step is taken)
    dup = exchange(plant, link, 20_000, x=5.0, uvw=(1.0, 0.0, 0.0))
    assert dup.time_usec == 20_000
    assert list(dup.controls[:4]) == cmd
    assert len(ticks) == 2
    assert health.plant_dup == 1
    assert core.state.x == pytest.approx(0.01)                 # the duplicate's body was not taken
    nxt = exchange(plant, link, 40_000, x=0.02)
    assert nxt.time_usec == 40_000 and len(ticks) == 3
    assert ticks[2][1] == pytest.approx(0.02)
    assert first.time_usec == 0


def test_backwards_stamp_resets_controllers_and_ticks(rig):
    plant, core, health, link, ticks, notes = rig
    core.set_mission([Waypoint(10.0, 20.0, 10.0)])
    core.arm(True)
    core.set_mode(Mode.AUTO)
    for k in range(10):
        exchange(plant, link, 5_000_000 + k * 20_000, x=0.1 * k, uvw=(0.3, 0.0, 0.0))
    assert core.pid.speed.i != 0.0                             # the speed PI has integrated
    reply = exchange(plant, link, 0, x=0.0)                    # the plant restarted at t = 0
    assert reply.time_usec == 0
    assert health.plant_back == 1 and len(ticks) == 11
    # reset, then one fresh step: the integrator holds only that step's contribution
    assert abs(core.pid.speed.i) <= abs(core.pid.speed.ki * 0.02 * 2.0) + 1e-12
    assert ticks[-1] == (0.0, pytest.approx(0.02))
    assert any("went back" in text for _, text in notes)


def test_bad_datagrams_counted_and_dropped(rig):
    plant, core, health, link, ticks, notes = rig
    exchange(plant, link, 0)
    good = mavlink.MAVLink_odometry_message(20_000, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                            0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, NAN21, NAN21, 0, 0, 100)
    frame = bytearray(good.pack(plant.mav))
    frame[15] ^= 0x55                                          # bad CRC
    plant.send_raw(bytes(frame))
    plant.send_raw(b"\x00garbage\xfd\x03")                    # junk, and a frame cut short
    plant.odometry(20_000, x=math.nan)                        # a non-finite state
    plant.odometry(20_000, frame=mavlink.MAV_FRAME_BODY_FRD)  # not LOCAL_NED
    plant.odometry(20_000, q=(0.0, 0.0, 0.0, 0.0))            # not a rotation
    time.sleep(0.05)                                           # nothing to await: these get no answer
    assert link.poll(0.05) == 0
    assert health.plant_bad >= 5
    assert link.counters["bad_state"] == 3
    assert len(ticks) == 1
    assert plant.recv(timeout_s=0.1) is None                   # none of them was answered
    reply = exchange(plant, link, 20_000)                      # and the link still works
    assert reply.time_usec == 20_000 and len(ticks) == 2


def test_silence_failsafe_zero_thrust_and_recovery(rig):
    plant, core, health, link, ticks, notes = rig
    core.set_mission([Waypoint(10.0, 20.0, 10.0)])
    core.arm(True)
    core.set_mode(Mode.AUTO)
    reply = exchange(plant, link, 0)
    assert any(abs(c) > 1e-3 for c in reply.controls[:4])
    t_last = time.monotonic()
    link.check(t_last + 0.1)
    assert health.plant_ok                                     # within the timeout
    link.check(t_last + 0.5)                                   # 0.5 s > 0.3 s of silence
    assert not health.plant_ok and health.failsafe & FAILSAFE_PLANT
    assert health.plant_timeouts == 1 and not core.state.valid
    assert list(core.out.command) == [0.0] * 4 and list(core.out.thrust_n) == [0.0] * 4
    zero = plant.recv()
    assert zero is not None and zero.controls[:4] == [0.0] * 4
    assert zero.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED     # still armed: only the thrust is cut
    assert not link.output_allowed()
    assert any("plant silent" in text for _, text in notes)
    reply = exchange(plant, link, 20_000)
    assert health.plant_ok and not health.failsafe & FAILSAFE_PLANT
    assert any(abs(c) > 1e-3 for c in reply.controls[:4])
    assert any("restored" in text for _, text in notes)


def test_disarmed_sends_zero_without_the_armed_bit(rig):
    plant, core, health, link, ticks, notes = rig
    reply = exchange(plant, link, 0)
    assert reply.controls[:4] == [0.0] * 4
    assert not reply.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_udpin_learns_the_plant_from_its_first_state():
    from tests.conftest import free_udp_port
    port = free_udp_port()
    core = make_core()
    health = Health()
    link = SimLink(f"udpin:127.0.0.1:{port}", core, health, Perf(50.0), notify=lambda s, t: None)
    link.on_tick = lambda t, dt, w: link.send_actuators()
    plant = ScriptedPlant()
    plant.peer = ("127.0.0.1", port)
    try:
        for k in range(3):
            plant.odometry(k * 20_000)
            assert link.poll(2.0) == 1
            reply = plant.recv()
            assert reply is not None and reply.time_usec == k * 20_000
        assert health.plant_rx == 3
    finally:
        link.close()
        plant.close()
