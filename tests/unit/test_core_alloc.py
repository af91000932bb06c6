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
step and subtracted.
"""
from __future__ import annotations

import gc
import tracemalloc

import pytest

from firmware_py.core import AutopilotCore, Mode
from firmware_py.gains import load_gains
from firmware_py.params import build_default_table
from firmware_py.topics import VehicleState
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


def _traced_peak(step, st, warm, traced) -> tuple[int, int]:
    """Peak traced bytes above the baseline while ``traced`` is replayed through ``step``, and GC runs."""
    gc_runs = []

    def on_gc(phase, info):
        gc_runs.append(phase)

    dt = 0.02
    tracemalloc.start()
    try:
        for (t, x, y, z, phi, th, psi, u, v, w, p, q, r) in warm:
            st.time_us, st.x, st.y, st.z, st.phi, st.theta, st.psi = t, x, y, z, phi, th, psi
            st.u, st.v, st.w, st.p, st.q, st.r = u, v, w, p, q, r
            step(dt)
        gc.collect()                 # a full collection also empties CPython's free lists ...
        gc.disable()                 # ... so none may run until the traced loop starts
        spare = [float(i) + 0.5 for i in range(200)]    # freed at once: refills the float free list
        del spare
        drained = _drain_free_lists()                    # a tuple, list or dict made now must be allocated
        gc.enable()
        gc.collect(0)                # restart the allocation count (a young collection keeps the free lists)
        slot = [None]
        gc.callbacks.append(on_gc)
        tracemalloc.reset_peak()
        base, _ = tracemalloc.get_traced_memory()
        slot[0] = (base, base)          # takes back the 2-tuple that call just freed to the free list
        for (t, x, y, z, phi, th, psi, u, v, w, p, q, r) in traced:
            st.time_us = t      # one by one: a multiple assignment would build a tuple per step
            st.x = x
            st.y = y
            st.z = z
            st.phi = phi
            st.theta = th
            st.psi = psi
            st.u = u
            st.v = v
            st.w = w
            st.p = p
            st.q = q
            st.r = r
            step(dt)
        _, peak = tracemalloc.get_traced_memory()
        del drained
    finally:
        tracemalloc.stop()
        if on_gc in gc.callbacks:
            gc.callbacks.remove(on_gc)
    return peak - base, len(gc_runs)


def _drain_free_lists() -> list:
    """Take every cached tuple (sizes 1-20), list and dict off CPython's free lists and keep them alive."""
    keep: list = [tuple(range(n)) for n in range(1, 21) for _ in range(2100)]
    keep += [[] for _ in range(200)]
    keep += [{} for _ in range(200)]
    return keep


def _noop(dt_s: float) -> None:
    return None


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_step_allocates_nothing_and_runs_no_gc(controller):
    rows = _record(controller)
    warm, traced = rows[:WARMUP], rows[WARMUP:]
    # the replay loop itself (iterator, the baseline's int) costs a few bytes: measure it with a no-op step
    harness, _ = _traced_peak(_noop, VehicleState(), warm, traced)
    core = _core(controller)
    extra, gc_runs = _traced_peak(core.step, core.state, warm, traced)
    assert core.reached_count == 4 and core.mission_complete     # every switch happened while traced
    assert extra - harness == 0, f"{extra - harness} bytes allocated over {STEPS} steps"
    assert gc_runs == 0


OTHER_MODES = [("STABILIZE", Mode.STABILIZE), ("ALT_HOLD", Mode.ALT_HOLD), ("GUIDED", Mode.GUIDED),
               ("SURFACE", Mode.SURFACE), ("POSHOLD", Mode.POSHOLD), ("MANUAL", Mode.MANUAL), ("DISARMED", None)]


@pytest.mark.parametrize("controller", ["pid", "lqr"])
@pytest.mark.parametrize("name,mode", OTHER_MODES, ids=[n for n, _ in OTHER_MODES])
def test_every_other_mode_allocates_nothing(controller, name, mode):
    # the recorded flight's states (the vehicle moving, turning and diving) fed to a core in each other mode
    rows = _record(controller)
    warm, traced = rows[:WARMUP], rows[WARMUP:WARMUP + 3000]
    harness, _ = _traced_peak(_noop, VehicleState(), warm, traced)
    core = _core(controller)
    st = core.state
    (st.time_us, st.x, st.y, st.z, st.phi, st.theta, st.psi, st.u, st.v, st.w, st.p, st.q, st.r) = rows[0]
    if mode is None:
        core.arm(False)
    else:
        if mode == Mode.GUIDED:
            assert core.set_guided_target(40.0, -20.0, 5.0)
        assert core.set_mode(mode) and core.mode == mode
    extra, gc_runs = _traced_peak(core.step, core.state, warm, traced)
    assert extra - harness == 0, f"{name}: {extra - harness} bytes allocated over {len(traced)} steps"
    assert gc_runs == 0
    if mode in (Mode.MANUAL, None):
        assert not core.out.thrust_n.any()               # idle / disarmed: exactly zero thrust
    else:
        assert core.out.thrust_n.any()                   # the mode's loops did run
