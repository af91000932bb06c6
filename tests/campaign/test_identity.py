"""The in-process flight (``gcs.campaign.flight``) is the real system's flight: Table 1 flown with each controller by
the two real processes in lockstep over UDP (the ground station uploads the mission as ``fly_mission`` does, arms
and selects AUTO before the plant starts; the plant logs every control step's state) and in one process gives
the same plant state, bit for bit, at every tick of the whole mission and its station keeping."""
from __future__ import annotations

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.campaign.flight import FlightSetup, fly
from gcs.client import VehicleClient
from gcs.missions import load_mission, table1_path
from gcs.summary import summarize
from sitl.hil import read_state_log
from tests.conftest import free_udp_port
from tests.fwproc import firmware_args, sitl_args

pytestmark = pytest.mark.e2e
mavlink = mavutil.mavlink
SIM_TIME_S = 250                   # Table 1 takes 181-188 s, then 60 s of station keeping
FORCE_ARM = 21196.0


def _lockstep_flights(spawn, tmp_path, mission):
    home = mission.home
    runs = []
    try:
        for ctl in ("pid", "lqr"):
            plant_port, gcs_port = free_udp_port(), free_udp_port()
            client = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
            fw = spawn(firmware_args(plant_port, gcs_port, "--controller", ctl, "--home",
                                     f"{home.lat_deg!r},{home.lon_deg!r}"), name=f"fw-{ctl}")
            runs.append((ctl, client, fw, plant_port, tmp_path / f"{ctl}.states"))
        for _ctl, client, _fw, _port, _log in runs:
            client.wait_heartbeat(timeout_s=30)
            client.upload_mission(mission.to_global(home), home)        # fly_mission's wire: global frames
            client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_ARM)
            client.set_mode("AUTO")
        plants = [spawn(sitl_args(port, "--max-time", str(SIM_TIME_S), "--log-states", str(log), "--quiet"),
                        name=f"sitl-{ctl}") for ctl, _c, _f, port, log in runs]
        while any(p.alive() for p in plants):
            for _ctl, client, *_ in runs:
                client.pump(0.02)          # the ground station's heartbeat keeps going
        for p in plants:
            assert p.popen.wait(5) == 0, p.output()
        return {ctl: read_state_log(str(log)) for ctl, _c, _f, _p, log in runs}
    finally:
        for _ctl, client, *_ in runs:
            client.close()


def test_in_process_flight_equals_the_lockstep_processes_at_every_tick(spawn, tmp_path):
    mission = load_mission(table1_path())
    logs = _lockstep_flights(spawn, tmp_path, mission)
    for ctl in ("pid", "lqr"):
        ref = logs[ctl]
        r = fly(FlightSetup(mission, controller=ctl, max_time_s=SIM_TIME_S))
        assert len(ref) == SIM_TIME_S * 50 + 1 == len(r.states), (ctl, len(ref), len(r.states))
        assert np.array_equal(ref["t_us"], r.t_us)
        diff = np.nonzero(np.any(ref["x"] != r.states, axis=1))[0]
        assert diff.size == 0, (ctl, f"first differing tick {diff[:1]}: {ref['x'][diff[0]]} != {r.states[diff[0]]}")
        assert ref["x"].tobytes() == r.states.tobytes()
        # the flight is the whole mission: every waypoint accepted and the station keeping flown
        s = summarize(r.flight)
        assert [w for w, _t in r.flight.reached] == [1, 2, 3, 4], (ctl, r.flight.reached)
        assert s["station_keeping"]["duration_s"] >= 60.0 and all(s["checks"].values()), (ctl, s["checks"])


def test_on_the_filter_too_the_in_process_flight_equals_the_lockstep_processes(tmp_path):
    """With the plant's ``typical`` sensors and NAV_SOURCE 1 (the autopilot flies on its filter): the same sensor
    frames reach the same navigator, so the plant state is equal bit for bit at every tick, alignment included
    (no thrust until the filter is aligned), in the processes (``fly_lockstep``: auv-sitl --sensors typical --seed 3)
    and in one process."""
    from gcs.campaign.lockstep import fly_lockstep
    from sitl.sensors import load as load_sensors
    mission = load_mission(table1_path())
    sim_s = 40.0
    log, _wall = fly_lockstep(mission, "lqr", sim_s, tmp_path, sensors="typical", seed=3, params={"NAV_SOURCE": 1})
    r = fly(FlightSetup(mission, controller="lqr", max_time_s=sim_s, sensors=load_sensors("typical"), sensor_seed=3,
                        params={"NAV_SOURCE": 1}))
    assert len(log) == int(sim_s * 50) + 1 == len(r.states)
    diff = np.nonzero(np.any(log["x"] != r.states, axis=1))[0]
    assert diff.size == 0, f"first differing tick {diff[:1]}"
    # not a trivial flight: the vehicle sat still while the filter aligned, then flew on the estimate
    still = int(round(r.flight.start_s * 50))
    assert 0 < still < 200 and np.all(np.abs(r.states[:still, 0]) < 1e-9) and r.states[-1, 6] > 10.0
    assert r.flight.est_pos is not None and not np.array_equal(r.flight.est_pos, r.flight.pos)
    # another sensor seed is another flight: the frames do reach the autopilot
    other = fly(FlightSetup(mission, controller="lqr", max_time_s=sim_s, sensors=load_sensors("typical"),
                            sensor_seed=4, params={"NAV_SOURCE": 1}))
    assert not np.array_equal(other.states, r.states)
