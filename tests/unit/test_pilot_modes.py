"""The piloted modes (STABILIZE, ALT_HOLD): guidance shapes the sticks into references on a leash to the vehicle,
and at stick release resets each target to the vehicle's stopping point and holds it (as ArduSub does).

In process: ``Guidance`` alone with a ``PilotInput`` (the one writer of the setpoint and of its hold state), the
core on a fixed state, and the core flying the nonlinear plant (``sitl``, 20 N of residual buoyancy) with both
controllers: 15 s of full down stick, then release; 5 s of full yaw stick, then release.
"""
from __future__ import annotations

import math

import pytest

from firmware_py.flight.core import AutopilotCore, Mode
from firmware_py.config.gains import load_gains
from firmware_py.flight.guidance.los import Guidance, wrap_pi
from firmware_py.config.params import build_default_table
from firmware_py.flight.topics import GuidanceSetpoint, PilotInput, VehicleState
from tests.unit.paper_plant import DT, SitlPlant

YAW_RATE = math.radians(30.0)      # the link's PILOT_YAW_RATE and PILOT_CLIMB defaults
CLIMB = 0.5


def _pilot(surge=0.0, heave=0.0, yaw=0.0) -> PilotInput:
    return PilotInput(surge=surge, heave=heave, yaw=yaw, yaw_rate_rad_s=YAW_RATE, climb_m_s=CLIMB)


def _guidance_alt_hold(st: VehicleState) -> Guidance:
    g = Guidance()
    g.z_leash, g.psi_leash, g.stop_s, g.k_u = 1.0, math.radians(30.0), 0.25, 0.8
    g.start_depth(st, st.z, piloted=True)
    return g


def test_guidance_alone_shapes_the_sticks_into_the_setpoint():
    st = VehicleState(z=5.0, psi=0.2, valid=True)
    g = _guidance_alt_hold(st)
    sp = GuidanceSetpoint()
    pilot = _pilot(surge=0.5, heave=-1.0, yaw=1.0)
    for _ in range(10):                                   # 0.2 s: well inside both leashes
        g.update(st, sp, DT, pilot)
    assert sp.u_d == pytest.approx(0.5 * 0.8) and sp.speed_active            # half of k_u
    assert sp.z_r == pytest.approx(5.0 + CLIMB * 0.2) and sp.z_r == g.tz      # down stick: deeper
    assert sp.psi_r == pytest.approx(0.2 + YAW_RATE * 0.2) and sp.psi_r == g.psi_hold
    g.update(st, sp, DT)                                  # no pilot given: the sticks are not read
    assert sp.u_d == 0.0


def test_depth_and_heading_targets_stay_on_the_leash():
    st = VehicleState(z=5.0, psi=3.0, valid=True)        # a vehicle that does not follow at all
    g = _guidance_alt_hold(st)
    sp = GuidanceSetpoint()
    pilot = _pilot(heave=-1.0, yaw=1.0)
    for _ in range(15 * 50):                              # 15 s of full down and full starboard stick
        g.update(st, sp, DT, pilot)
    assert g.tz == pytest.approx(5.0 + 1.0)               # PILOT_Z_LEASH beyond the vehicle, not 12.5 m
    assert wrap_pi(g.psi_hold - st.psi) == pytest.approx(math.radians(30.0))   # across +-pi, wrapped
    st.z = 5.4                                            # the vehicle follows: the target moves on with it
    for _ in range(50):
        g.update(st, sp, DT, pilot)
    assert g.tz == pytest.approx(6.4)
    pilot.heave, pilot.yaw = 1.0, -1.0                    # reversed: the target moves at the stick's rate
    g.update(st, sp, DT, pilot)
    assert g.tz == pytest.approx(6.4 - CLIMB * DT)
    assert wrap_pi(g.psi_hold - st.psi) == pytest.approx(math.radians(30.0) - YAW_RATE * DT)
    st.z = 0.3
    for _ in range(1000):                                 # up near the surface: never above it
        g.update(st, sp, DT, pilot)
    assert g.tz == 0.0


def test_release_resets_the_targets_to_the_stopping_point_and_holds_them():
    st = VehicleState(z=5.0, psi=1.0, valid=True)
    g = _guidance_alt_hold(st)
    sp = GuidanceSetpoint()
    pilot = _pilot(heave=-1.0, yaw=-1.0)
    for _ in range(100):
        g.update(st, sp, DT, pilot)
    assert g.tz == pytest.approx(6.0) and g.psi_hold == pytest.approx(1.0 - math.radians(30.0))
    st.z, st.w, st.psi, st.r = 5.5, 0.2, 0.8, -0.1        # moving down and to port at release
    pilot.heave = pilot.yaw = 0.0
    g.update(st, sp, DT, pilot)
    assert g.tz == pytest.approx(5.5 + 0.2 * 0.25)        # z + z_dot stop_s
    assert g.psi_hold == pytest.approx(0.8 - 0.1 * 0.25)  # psi + psi_dot stop_s
    st.z, st.psi = 7.0, 0.0                               # then held, wherever the vehicle goes
    for _ in range(50):
        g.update(st, sp, DT, pilot)
    assert (sp.z_r, sp.psi_r) == (pytest.approx(5.55), pytest.approx(0.775))


def test_stabilize_ignores_the_heave_stick_and_other_modes_every_stick():
    core = _core("pid")
    core.state.z, core.state.valid = 4.0, True
    core.arm(True)
    assert core.set_mode(Mode.STABILIZE)
    core.pilot.heave, core.pilot.yaw, core.pilot.yaw_rate_rad_s = 1.0, 1.0, YAW_RATE
    core.step(DT)
    assert core.setpoint.z_r == 4.0 and core.guidance.psi_hold == pytest.approx(YAW_RATE * DT)
    assert core.set_mode(Mode.SURFACE)
    core.step(DT)
    assert core.setpoint.z_r == 0.0 and core.guidance.psi_hold == core.state.psi


def _core(controller: str) -> AutopilotCore:
    g = load_gains()
    core = AutopilotCore(build_default_table(g), g)
    core.set_controller(controller)
    return core


def _fly(core, plant, seconds, surge=0.0, heave=0.0, yaw=0.0):
    p = core.pilot
    p.surge, p.heave, p.yaw, p.yaw_rate_rad_s, p.climb_m_s = surge, heave, yaw, YAW_RATE, CLIMB
    st = core.state
    out = []
    for _ in range(int(round(seconds / DT))):
        plant.write(st)
        core.step(DT)
        plant.step(core.out.thrust_n, DT)
        out.append((st.z, st.psi))
    plant.write(st)
    return out


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_alt_hold_full_down_stick_then_release_stops_near_the_release_depth(controller):
    core, plant = _core(controller), SitlPlant()
    plant.write(core.state)
    core.arm(True)
    assert core.set_mode(Mode.ALT_HOLD)
    _fly(core, plant, 1.0)
    z0 = core.state.z
    _fly(core, plant, 15.0, heave=-1.0)                   # full down stick
    z_rel = core.state.z
    assert z_rel - z0 > 1.0                               # it did dive
    assert core.guidance.tz - z_rel <= 1.0 + 1e-9         # the target on its leash, not 7.5 m below
    after = [z for z, _ in _fly(core, plant, 25.0)]       # released
    assert max(after) - z_rel < 0.5                       # overshoot under 0.5 m
    assert abs(after[-1] - z_rel) < 0.5                   # held near the release depth
    assert max(after[-250:]) - min(after[-250:]) < 0.05   # and held: still over the last 5 s


@pytest.mark.parametrize("mode", [Mode.STABILIZE, Mode.ALT_HOLD])
@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_full_yaw_stick_then_release_stops_near_the_release_heading(controller, mode):
    core, plant = _core(controller), SitlPlant()
    plant.write(core.state)
    core.arm(True)
    assert core.set_mode(mode)
    _fly(core, plant, 1.0)
    psi0 = core.state.psi
    _fly(core, plant, 5.0, yaw=1.0)                       # full starboard stick: 150 deg asked
    psi_rel = core.state.psi
    assert math.degrees(wrap_pi(psi_rel - psi0)) > 10.0   # it did turn
    after = [math.degrees(wrap_pi(p - psi_rel)) for _, p in _fly(core, plant, 30.0)]
    assert max(after) < 20.0                              # overshoot past the release heading
    assert abs(after[-1]) < 5.0                           # held near it (the old target: 150 deg on)
    assert max(after[-250:]) - min(after[-250:]) < 1.5    # and held: settling over the last 5 s
