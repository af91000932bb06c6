"""The lockstep control path allocates nothing that stays: plant datagram in, framing, state, scheduler tick,
core step, HIL_ACTUATOR_CONTROLS out, over real UDP in one process, traced with tracemalloc.

Receiving a datagram creates a bytes object (the socket API) that is freed at once; what is checked is that
nothing accumulates: traced memory and the number of live GC-tracked objects do not grow over thousands of
exchanges, and no garbage collection runs.
"""
from __future__ import annotations

import gc
import socket
import tracemalloc

from pymavlink.dialects.v20 import common as mavlink  # conftest set MAVLINK20 first

from firmware_py.runtime.clock import FakeClock
from firmware_py.flight.core import AutopilotCore, Mode, Waypoint
from firmware_py.config.gains import load_gains
from firmware_py.hal.sim import SimLink
from firmware_py.config.params import build_default_table
from firmware_py.runtime.perf import Perf, task_clock
from firmware_py.config.process_params import declare_process_params
from firmware_py.runtime.scheduler import Scheduler, Task
from firmware_py.flight.topics import Health
from tests.fwproc import NAN21

N_WARM = 200
N_RUN = 1000


def test_lockstep_exchange_accumulates_nothing():
    gains = load_gains()
    params = build_default_table(gains)
    declare_process_params(params)
    core = AutopilotCore(params, gains)
    core.set_mission([Waypoint(10.0, 20.0, 10.0), Waypoint(40.0, 20.0, 20.0), Waypoint(50.0, 50.0, 10.0)])
    core.arm(True)
    health, perf = Health(), Perf(50.0)
    plant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant.bind(("127.0.0.1", 0))
    link = SimLink(f"udpout:127.0.0.1:{plant.getsockname()[1]}", core, health, perf, notify=lambda s, t: None)
    wall = FakeClock()
    sched = Scheduler([Task("control", 0, 2000, lambda dt: (core.step(dt), link.send_actuators())),
                       Task("failsafe", 20, 300, lambda dt: link.check(wall.now()), wall=True)], 50.0, wall, perf,
                      timer=task_clock)     # as the process measures its tasks
    link.on_tick = sched.tick
    sched.start(wall_s=wall.now())
    link.heartbeat()
    rxbuf = bytearray(512)
    _, peer = plant.recvfrom_into(rxbuf)
    # every state the plant will send, encoded before tracing starts: a straight run north-east, diving
    mav = mavlink.MAVLink(None, 1, 158)
    frames = []
    for k in range(N_WARM + 2 * N_RUN):
        t = 0.02 * k
        msg = mavlink.MAVLink_odometry_message(k * 20_000, 1, 12, 0.5 * t, 0.5 * t, 0.1 * t, [1.0, 0.0, 0.0, 0.0],
                                               0.7, 0.0, 0.05, 0.0, 0.0, 0.01, NAN21, NAN21, 0, 0, 100)
        frames.append(msg.pack(mav))
    assert core.set_mode(Mode.AUTO)

    def exchange(i: int) -> None:
        plant.sendto(frames[i], peer)
        link.poll(0.5)
        plant.recv_into(rxbuf)
        wall.advance(0.002)

    was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    perf.gc_hook_install()
    tracemalloc.start()
    try:
        for i in range(N_WARM):
            exchange(i)
        objs0 = len(gc.get_objects())
        mem0, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for i in range(N_WARM, N_WARM + N_RUN):
            exchange(i)
        mem1, peak1 = tracemalloc.get_traced_memory()
        objs1 = len(gc.get_objects())
        mem1b, _ = tracemalloc.get_traced_memory()
        for i in range(N_WARM + N_RUN, N_WARM + 2 * N_RUN):
            exchange(i)
        mem2, _ = tracemalloc.get_traced_memory()
        objs2 = len(gc.get_objects())
    finally:
        tracemalloc.stop()
        perf.gc_hook_remove()
        if was_enabled:
            gc.enable()
        link.close()
        plant.close()
    assert health.plant_rx == N_WARM + 2 * N_RUN and perf.ticks == health.plant_rx
    assert link.counters["sent"] == perf.ticks
    assert core.armed and not core.fault and any(abs(c) > 0 for c in core.out.command)
    assert perf.gc_count == 0
    # nothing stays behind: memory and live objects flat over 1000 and then 2000 exchanges
    assert mem1 - mem0 <= 2048, mem1 - mem0
    assert mem2 - mem1b <= 2048, mem2 - mem1b
    assert objs1 - objs0 <= 5 and objs2 - objs0 <= 5, (objs0, objs1, objs2)
    assert peak1 - mem0 < 8 * 1024, peak1 - mem0   # transient: a few small objects at a time
