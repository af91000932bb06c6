"""The autopilot on its navigation filter against the real plant process with simulated sensors (real sockets)."""
from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from gcs.client import LinkError, VehicleClient
from sitl.sensors import preset_path
from tests.conftest import free_udp_port, wait_until
from tests.fwproc import firmware_args, heard, sitl_args

mavlink = mavutil.mavlink
SURFACE = 9          # ArduSub custom mode numbers
POSHOLD = 16


def _vehicle(spawn, tmp_path, sitl_extra=(), fw_extra=()):
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    pace = () if "--realtime" in sitl_extra else ("--speedup", "1")
    spawn(sitl_args(sim_port, *pace, "--quiet", *sitl_extra), name="sitl")
    fw = spawn(firmware_args(sim_port, gcs_port, "--param", "NAV_SOURCE=1", *fw_extra), name="fw")
    gcs.wait_heartbeat(timeout_s=20)
    assert heard(gcs, "plant link up", 10), fw.output()
    return gcs, fw


def test_arming_is_refused_until_the_filter_is_aligned(spawn, tmp_path):
    gcs, fw = _vehicle(spawn, tmp_path, ("--sensors", "typical"), ("--param", "NAV_ALIGN_TIME=3"))
    try:
        with pytest.raises(LinkError, match="TEMPORARILY_REJECTED"):
            gcs.arm(True, wait_s=0.0)                             # at once: no waiting for readiness
        assert heard(gcs, "Arming refused: EKF not aligned (aligning", 3), list(gcs.statustexts)
        assert gcs.ready_to_arm() is False                        # SYS_STATUS: the pre-arm check failing
        assert gcs.wait_ready_to_arm(10.0)                        # ... until the filter is aligned
        # aligned after 3 s of IMU at rest: ESTIMATOR_STATUS says so, and arming goes through
        st = gcs.wait("ESTIMATOR_STATUS", 10.0, "ESTIMATOR_STATUS",
                      cond=lambda m: m.flags & mavlink.ESTIMATOR_ATTITUDE)
        assert st.pos_vert_accuracy < 0.1
        gcs.arm(True)
        assert heard(gcs, "Armed", 3)
        for name in ("SCALED_IMU", "SCALED_PRESSURE", "GPS_RAW_INT", "SIM_STATE"):
            gcs.wait(name, 3.0, name)
        imu = gcs.wait("SCALED_IMU", 3.0, "SCALED_IMU")
        assert abs(imu.zacc + 1000) < 30                          # mG: the specific force at rest
    finally:
        gcs.close()


def test_truth_source_arms_without_a_filter(spawn, tmp_path):
    """NAV_SOURCE = 0 (the default): no pre-arm check of the filter, even with no sensors at all."""
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        spawn(sitl_args(sim_port, "--speedup", "1", "--quiet"), name="sitl")
        spawn(firmware_args(sim_port, gcs_port), name="fw")
        gcs.wait_heartbeat(timeout_s=20)
        assert heard(gcs, "plant link up", 10)
        gcs.arm(True)
        assert heard(gcs, "Armed", 3)
    finally:
        gcs.close()


def test_navigation_failsafe_on_a_forced_dvl_loss_surfaces(spawn, tmp_path):
    sensors = tmp_path / "no_dvl_after_4s.toml"
    sensors.write_text(preset_path("typical").read_text().replace("dropouts = []", "dropouts = [[4.0, 10000.0]]"))
    gcs, fw = _vehicle(spawn, tmp_path, ("--sensors", str(sensors), "--depth", "8"),
                       ("--param", "NAV_FS_DVL=3", "--param", "NAV_FS_ACTION=2", "--param", "NAV_ALIGN_TIME=0.5"))
    try:
        end = time.monotonic() + 10
        while True:                                               # arm once aligned
            try:
                gcs.arm(True)
                break
            except LinkError:
                assert time.monotonic() < end, list(gcs.statustexts)
                time.sleep(0.2)
        gcs.set_mode("POSHOLD")
        assert gcs.custom_mode == POSHOLD
        # bottom lock lost at 4 s, nothing else aids the position 8 m down: lost after 3 s more
        assert heard(gcs, "navigation lost (no DVL or GPS", 15), list(gcs.statustexts)
        hb = gcs.wait("HEARTBEAT", 3.0, "HEARTBEAT", cond=lambda m: m.type == mavlink.MAV_TYPE_SUBMARINE)
        assert hb.custom_mode == SURFACE and hb.system_status == mavlink.MAV_STATE_CRITICAL
        assert fw.alive()
    finally:
        gcs.close()


def test_real_time_too_the_filter_aligns_and_the_vehicle_holds_on_it(spawn, tmp_path):
    gcs, fw = _vehicle(spawn, tmp_path, ("--sensors", "typical", "--realtime"),
                       ("--realtime", "--param", "NAV_ALIGN_TIME=0.5"))
    try:
        assert wait_until(lambda: _try_arm(gcs), 10.0, interval_s=0.2), list(gcs.statustexts)
        gcs.set_mode("POSHOLD")
        truth = gcs.wait("SIM_STATE", 3.0, "SIM_STATE")
        est = gcs.wait("LOCAL_POSITION_NED", 3.0, "LOCAL_POSITION_NED")
        assert abs(est.z + truth.alt) < 0.05                     # depth: estimate vs truth
        assert gcs.wait("ESTIMATOR_STATUS", 3.0, "ESTIMATOR_STATUS").flags & mavlink.ESTIMATOR_ATTITUDE
    finally:
        gcs.close()


def _try_arm(gcs) -> bool:
    try:
        gcs.arm(True)
        return True
    except LinkError:
        return False


def test_a_dvl_on_the_ground_station_link_feeds_the_filter(spawn, tmp_path):
    """A companion computer's DVL driver (VISION_SPEED_ESTIMATE on the GCS link, as BlueOS sends it): the plant's
    own DVL cut for the whole run, the filter takes the messages and gates a wild one."""
    sensors = tmp_path / "no_dvl.toml"
    sensors.write_text(preset_path("typical").read_text().replace("dropouts = []", "dropouts = [[0.0, 10000.0]]"))
    gcs, fw = _vehicle(spawn, tmp_path, ("--sensors", str(sensors)), ("--param", "NAV_ALIGN_TIME=0.5"))
    try:
        gcs.wait("ESTIMATOR_STATUS", 5.0, "aligned", cond=lambda m: m.flags & mavlink.ESTIMATOR_ATTITUDE)
        assert gcs.wait("ESTIMATOR_STATUS", 3.0, "ESTIMATOR_STATUS").vel_ratio == 0.0     # no DVL yet

        def send(u):
            gcs.conn.mav.vision_speed_estimate_send(0, u, 0.0, 0.0, [1e-4] + [0.0] * 8, 0)

        def ratio_after(u, ok):
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                send(u)
                st = gcs.wait("ESTIMATOR_STATUS", 1.0, "ESTIMATOR_STATUS")
                if ok(st.vel_ratio):
                    return st.vel_ratio
            return None
        assert ratio_after(0.0, lambda r: 0.0 < r < 1.0) is not None        # at rest: consistent, taken
        assert ratio_after(5.0, lambda r: r > 1.0) is not None              # 5 m/s while still: gated out
        lp = gcs.wait("LOCAL_POSITION_NED", 2.0, "LOCAL_POSITION_NED")
        assert abs(lp.vx) < 0.2                                             # and the estimate did not follow
    finally:
        gcs.close()
