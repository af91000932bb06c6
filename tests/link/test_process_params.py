"""Process parameters over MAVLink: LOOP_RATE set by PARAM_SET changes the running loop (real-time mode), and
an out-of-range value is refused with the old one kept. Loose wall-clock bounds: marked ``timing``."""
from __future__ import annotations

import time

import pytest

from gcs.client import LinkError, VehicleClient
from tests.conftest import free_udp_port
from tests.fwproc import ScriptedPlant, firmware_args

pytestmark = pytest.mark.timing


def commands_per_s(plant: ScriptedPlant, seconds: float) -> float:
    """HIL_ACTUATOR_CONTROLS arriving per second (the real-time loop sends one per tick)."""
    n = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if plant.recv(timeout_s=max(0.001, end - time.monotonic())) is not None:
            n += 1
    return n / seconds


def loop_hz(gcs: VehicleClient) -> float:
    """The next fresh LOOP_HZ NAMED_VALUE_FLOAT (ticks per wall second over the last 1 s window)."""
    while gcs.pump(0.0) is not None:        # what queued up while the test was counting is stale
        pass
    return gcs.wait("NAMED_VALUE_FLOAT", 3, "LOOP_HZ", cond=lambda m: m.name == "LOOP_HZ").value


def test_loop_rate_param_changes_the_running_loop(spawn):
    plant = ScriptedPlant()
    gcs_port = free_udp_port()
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        spawn(firmware_args(plant.port, gcs_port, "--realtime", "--rate", "20"), name="fw")
        assert plant.recv(timeout_s=20, type_="HEARTBEAT") is not None
        gcs.wait_heartbeat(timeout_s=10)
        assert gcs.param_get("LOOP_RATE")[0] == 20.0
        assert 14 <= commands_per_s(plant, 1.5) <= 22
        assert 14 <= loop_hz(gcs) <= 22                  # what the 1 Hz timing report tells the ground station
        assert gcs.param_set("LOOP_RATE", 80.0) == 80.0
        commands_per_s(plant, 0.2)                      # the change lands between two ticks
        assert 60 <= commands_per_s(plant, 1.5) <= 85
        assert 60 <= loop_hz(gcs) <= 85
        with pytest.raises(LinkError):
            gcs.param_set("LOOP_RATE", 5000.0)          # out of range: refused
        assert gcs.param_get("LOOP_RATE")[0] == 80.0
    finally:
        gcs.close()
        plant.close()
