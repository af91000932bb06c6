"""The full step (guidance + controller + allocation + saturation) allocates nothing and triggers no GC, in AUTO
(every waypoint switch and the start of station keeping) and in every other mode, disarmed included.

A Table 1 flight against the paper's linear models is recorded first (tests/unit/paper_plant.py); its states are
replayed into a fresh core under tracemalloc: warm-up, ``reset_peak()``, 10,000 steps that include every
waypoint switch and the start of station keeping, traced peak minus baseline == 0 bytes, no ``gc`` run.

Scalars are plain Python floats. CPython keeps freed floats on a free list (100 in 3.11) and serves new ones
from it without calling the allocator; the number of live floats changes by a handful when an attribute
switches between a shared constant (a clamp limit, 0.0) and a computed value. The warm-up therefore ends by
a full collection (which empties every free list), then refills the float free list, so that the traced
peak does not count that bounded reserve, and keeps the tuple, list and dict free lists empty (holding what
they get), so that a tuple, list or dict made in the step has to come from the allocator and shows in the
peak, as arrays, ints beyond the small-int cache and exceptions always do. No collection may run in between
(it would empty the float free list again). The replay loop's own cost is measured the same way with a no-op
step and subtracted. The harness is ``firmware_py.bench.suite.traced_bytes``, the one the benchmark reports with.
"""
from __future__ import annotations

import pytest

from firmware_py.bench.suite import traced_bytes
from firmware_py.flight.core import AutopilotCore, Mode
from firmware_py.config.gains import load_gains
from firmware_py.config.params import build_default_table
from firmware_py.flight.topics import VehicleState
from tests.unit.paper_plant import TABLE1, fly_table1

WARMUP = 100
STEPS = 10_000


def _core(controller: str) -> AutopilotCore:
    g = load_gains()
    core = AutopilotCore(build_default_table(g), g)
    core.set_controller(controller)
    core.set_mission(TABLE1)
    core.arm(True)
    core.state.valid = True
    assert core.set_mode(Mode.AUTO)
    return core


def _record(controller: str) -> list[tuple]:
    rows = fly_table1(controller).rows[:WARMUP + STEPS]
    assert len(rows) == WARMUP + STEPS
    return rows


def _noop(dt_s: float) -> None:
    return None


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_step_allocates_nothing_and_runs_no_gc(controller):
    rows = _record(controller)
    # the replay loop itself (iterator, the baseline's int) costs a few bytes: measure it with a no-op step
    harness, _ = traced_bytes(_noop, VehicleState(), rows, warmup=WARMUP)
    core = _core(controller)
    extra, gc_runs = traced_bytes(core.step, core.state, rows, warmup=WARMUP)
    assert core.reached_count == 4 and core.mission_complete     # every switch happened while traced
    assert extra - harness == 0, f"{extra - harness} bytes allocated over {STEPS} steps"
    assert gc_runs == 0


OTHER_MODES = [("STABILIZE", Mode.STABILIZE), ("ALT_HOLD", Mode.ALT_HOLD), ("GUIDED", Mode.GUIDED),
               ("SURFACE", Mode.SURFACE), ("POSHOLD", Mode.POSHOLD), ("MANUAL", Mode.MANUAL), ("DISARMED", None),
               ("MANUAL_STICKS", Mode.MANUAL), ("STABILIZE_STICKS", Mode.STABILIZE),
               ("ALT_HOLD_STICKS", Mode.ALT_HOLD)]


@pytest.mark.parametrize("controller", ["pid", "lqr"])
@pytest.mark.parametrize("name,mode", OTHER_MODES, ids=[n for n, _ in OTHER_MODES])
def test_every_other_mode_allocates_nothing(controller, name, mode):
    # the recorded flight's states (the vehicle moving, turning and diving) fed to a core in each other mode
    rows = _record(controller)[:WARMUP + 3000]
    harness, _ = traced_bytes(_noop, VehicleState(), rows, warmup=WARMUP)
    core = _core(controller)
    st = core.state
    (st.time_us, st.x, st.y, st.z, st.phi, st.theta, st.psi, st.u, st.v, st.w, st.p, st.q, st.r) = rows[0]
    if mode is None:
        core.arm(False)
    else:
        if mode == Mode.GUIDED:
            assert core.set_guided_target(40.0, -20.0, 5.0)
        assert core.set_mode(mode) and core.mode == mode
    if name.endswith("_STICKS"):                         # a pilot on the sticks (MANUAL_CONTROL)
        pi = core.pilot
        pi.surge, pi.heave, pi.yaw, pi.yaw_rate_rad_s, pi.climb_m_s = 0.6, -0.3, 0.4, 0.5, 0.5
    extra, gc_runs = traced_bytes(core.step, core.state, rows, warmup=WARMUP)
    assert extra - harness == 0, f"{name}: {extra - harness} bytes allocated over {len(rows) - WARMUP} steps"
    assert gc_runs == 0
    if name in ("MANUAL", "DISARMED"):
        assert not core.out.thrust_n.any()               # idle / disarmed: exactly zero thrust
    else:
        assert core.out.thrust_n.any()                   # the mode's loops did run
