"""Benchmarks: ``python -m firmware_py.bench [--core] [--loop] [--lockstep] [--plant] [--signing] [--campaign]
[--json] [--quick]``.

Prints figures, asserts nothing. With no part flag every part runs.

- ``core`` (this module): microseconds per full core step (guidance + controller + allocation + saturation),
  median and p99 over 100,000 steps, for PID and for LQR, side by side with ``PlainNumpyCore``, the same step
  written the plain numpy way (arrays built per step, ``@``, ``np.clip``, ``np.linalg.norm``); the bytes the step
  allocates (tracemalloc over a replay, as in tests/unit/test_core_alloc.py) and the garbage collections seen.
  The core flies the paper's Table 1 against the paper's own linear models (eqs. 9, 11, 15 with the Euler
  kinematics), the mission restarting after 30 s of station keeping; only ``core.step`` is timed.
- ``loop``, ``lockstep``, ``plant``: the process parts, from ``firmware_py.bench.loop``.
- ``signing``: lockstep with and without signing on the ground-station link, from ``firmware_py.bench.signing``.

Targets (issue 3 section 7): <= 10 us median per full step, >= 2x faster than the plain numpy step, 0 bytes.
"""
from __future__ import annotations

import gc
import json
import math
import platform
import sys
import time
import tracemalloc

import numpy as np

from firmware_py.flight.core import AutopilotCore, Mode, Waypoint
from firmware_py.config.gains import load_gains
from firmware_py.flight.guidance.los import G_MISSION, wrap_pi
from firmware_py.config.params import build_default_table

from auv_common.cli import Parser, fail, parse

__all__ = ["PlainNumpyCore", "core_part", "core_targets", "main", "PARTS"]

TABLE1 = (Waypoint(10, 20, 10), Waypoint(40, 20, 20), Waypoint(50, 50, 10), Waypoint(80, 60, 0))
DT = 0.02
RESTART_AFTER_S = 30.0      # station keeping before the mission restarts from the origin


class PlainNumpyCore(AutopilotCore):
    """The same step as ``AutopilotCore.step`` in AUTO, written the plain numpy way (allocating per step).

    Same parameters, gains, slow path and guidance state; the hot step builds arrays, uses ``@``, ``np.clip``,
    ``np.linalg.norm``, ``np.where`` (scalar trigonometry through ``math``, as one would write it). It reproduces the core's thrusts (tests/unit/test_bench.py) and exists to
    show what the preallocated, plain-float step saves.
    """

    def _arrays(self) -> None:
        """Slow path: the mission and gains as arrays (integrator state is kept)."""
        g = self.guidance
        self._wps = np.array([g.item(i)[:3] for i in range(g.n)])
        pid = self.pid
        loops = (pid.speed, pid.heading, pid.depth, pid.pitch)
        self._kp = np.array([p.kp for p in loops])
        self._ki = np.array([p.ki for p in loops])
        self._kd = np.array([p.kd for p in loops])
        self._kb = np.array([p.kb for p in loops])
        self._imax = np.array([p.imax for p in loops])
        self._lo = np.array([p.out_min for p in loops])
        self._hi = np.array([p.out_max for p in loops])
        self._k_lon = self.lqr.k_lon
        self._k_lat = self.lqr.k_lat
        if not hasattr(self, "_i"):
            self._i = np.zeros(4)          # PID integrators, loop order speed, heading, depth, pitch
            self._iu_ith = np.zeros(2)     # LQR integrators (eqs. 22, 23)

    def set_mission(self, waypoints) -> None:
        super().set_mission(waypoints)
        self._arrays()

    def _configure(self) -> None:
        super()._configure()
        if hasattr(self, "_wps"):
            self._arrays()

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "_i"):
            self._i = np.zeros(4)
            self._iu_ith = np.zeros(2)

    def step(self, dt_s: float) -> None:
        st = self.state
        self.out.time_us = st.time_us
        if not self.armed or self.mode != Mode.AUTO or not st.valid or self.guidance.mode != G_MISSION:
            if self.armed and self.mode != Mode.MANUAL and st.valid:
                raise NotImplementedError("PlainNumpyCore implements AUTO only")
            self._i[:] = 0.0
            self._iu_ith[:] = 0.0
            self.out.thrust_n[:] = 0.0
            self.out.command[:] = 0.0
            return
        s = np.array([st.x, st.y, st.z, st.phi, st.theta, st.psi, st.u, st.v, st.w, st.p, st.q, st.r])
        if not np.all(np.isfinite(s)) or not math.isfinite(dt_s) or dt_s < 0:
            self.fault = True
            self.out.thrust_n[:] = 0.0
            self.out.command[:] = 0.0
            return
        sp = self._guidance_np(s, dt_s)
        u_d, psi_r, theta_r, z_r, speed_on = sp
        if self._ctl is self.pid:
            tau, demand, err = self._pid_np(s, u_d, psi_r, theta_r, z_r, speed_on)
        else:
            tau, ev = self._lqr_np(s, u_d, psi_r, theta_r, z_r, speed_on)
        thrust, achieved, sat_pos, sat_neg, gain = self._allocate_np(tau)
        self.out.thrust_n[:] = thrust
        self.out.command[:] = np.where(thrust >= 0.0, thrust / self.alloc.fwd, thrust / self.alloc.rev)
        dt = min(dt_s, self.pid.dt_max)
        if self._ctl is self.pid:
            ach = achieved.copy()
            ach[0] = achieved[0] / gain if gain > 1e-6 else demand[0]
            rate = np.array([dt * gain, dt, dt, dt])
            e_i = self._ki * err
            e_i = np.where((sat_pos & (e_i > 0)) | (sat_neg & (e_i < 0)), 0.0, e_i)
            new_i = np.clip(self._i + rate * (e_i + self._kb * (ach - demand)), -self._imax, self._imax)
            active = (self._ki != 0.0) & (np.array([speed_on, True, True, True]))
            self._i = np.where(active, new_i, self._i)
            if not speed_on:
                self._i[0] = 0.0
        else:
            k_int = np.array([self._k_lon[0, 5], self._k_lon[2, 6]])
            de = ev * dt
            push = -k_int * de
            frozen = (sat_pos[[0, 3]] & (push > 0)) | (sat_neg[[0, 3]] & (push < 0))
            limits = np.array([self.lqr.iu_max, self.lqr.ith_max])
            new = np.clip(self._iu_ith + np.where(frozen, 0.0, de), -limits, limits)
            if not speed_on:
                new[0] = 0.0
            self._iu_ith = new
        self.fault = False
        self._active = True

    # -- the blocks, numpy style --
    def _guidance_np(self, s, dt_s):
        g = self.guidance
        i = g.seq
        wp = self._wps[i]
        delta = wp[:2] - s[:2]
        d = float(np.linalg.norm(delta))
        if not g.holding and not g.complete:
            if d <= g.radius(i) and abs(wp[2] - s[2]) < g.depth_tol:
                g.reached_count += 1
                g.last_reached_seq = i
                last = i == g.n - 1
                if last or g.item(i)[4] > 0.0:
                    g.holding = True
                    g.complete = last
                    g.hold_left_s = g.item(i)[4]
                    g.inside = d <= g._sk_r(i)
                    g.psi_hold = float(s[5])
                else:
                    g._advance(i)
                    i = g.seq
                    wp = self._wps[i]
                    delta = wp[:2] - s[:2]
                    d = float(np.linalg.norm(delta))
        if g.holding:
            r = g._sk_r(i)
            if g.inside and d > r + g.sk_hyst:
                g.inside = False
            elif not g.inside and d <= r:
                g.inside = True
                g.psi_hold = float(s[5])
            if g.inside:
                out = (0.0, g.psi_hold, 0.0, float(wp[2]), g.sk_brake)
            else:
                dkf = max(d - r + g.sk_hyst, 0.0)
                out = (g.k_u * math.asin(dkf / (dkf + g.k_s)) * 2.0 / math.pi, math.atan2(delta[1], delta[0]),
                       np.clip(-math.atan2(wp[2] - s[2], d), -g.theta_max, g.theta_max), float(wp[2]), True)
            if not g.complete:
                g.hold_left_s -= dt_s
                if g.hold_left_s <= 0.0:
                    g.holding = False
                    g._advance(i)
        else:
            out = (g.k_u * math.asin(d / (d + g.k_s)) * 2.0 / math.pi, math.atan2(delta[1], delta[0]),
                   np.clip(-math.atan2(wp[2] - s[2], d), -g.theta_max, g.theta_max), float(wp[2]), True)
        sp = self.setpoint
        sp.u_d, sp.psi_r, sp.theta_r, sp.z_r = (float(v) for v in out[:4])
        sp.speed_active = bool(out[4])
        sp.seq, sp.dist_m, sp.complete = g.seq, d, g.complete
        return out

    def _pid_np(self, s, u_d, psi_r, theta_r, z_r, speed_on):
        phi, th = s[3], s[4]
        zdot = -s[6] * np.sin(th) + s[7] * np.cos(th) * np.sin(phi) + s[8] * np.cos(th) * np.cos(phi)
        zmax = self.pid.z_err_max
        err = np.array([u_d - s[6], wrap_pi(psi_r - s[5]), np.clip(z_r - s[2], -zmax, zmax), theta_r - s[4]])
        rate = np.array([0.0, -s[11], -zdot, -(s[10] * np.cos(phi) - s[11] * np.sin(phi))])
        ff = np.array([0.0, 0.0, self.pid.z_trim, 0.0])
        demand = ff + self._kp * err + self._i + self._kd * rate
        tau = np.clip(demand, self._lo, self._hi)
        if not speed_on:
            tau[0] = 0.0
            self._i[0] = 0.0
        return tau, demand, err

    def _lqr_np(self, s, u_d, psi_r, theta_r, z_r, speed_on):
        q = self.lqr
        ez = np.clip(s[2] - z_r, -q.z_err_max, q.z_err_max)
        x = np.array([s[6] - u_d, s[8], s[10], s[4] - theta_r, ez, self._iu_ith[0], self._iu_ith[1]])
        lon = np.array([q.trim(u_d), q.z_trim, 0.0]) - self._k_lon @ x
        lat = -(self._k_lat @ np.array([s[7], s[11], wrap_pi(s[5] - psi_r)]))
        if not speed_on:
            lon[0] = 0.0
        tau = np.array([lon[0], lat[0], lon[1], lon[2]])           # modes 1, 6, 3, 5
        return tau, np.array([s[6] - u_d, s[4] - theta_r])

    def _allocate_np(self, tau):
        """tau in the order [tau1, tau6, tau3, tau5]; returns thrusts and the achieved modes in the same order."""
        al = self.alloc
        lo, hi = -al.rev, al.fwd
        dmax = 0.5 * (hi - lo)
        gain = float(np.exp(-al.beta * abs(tau[1])))
        common = np.array([tau[0] * gain, tau[2]]) * 0.5
        arms = np.array([al.b, al.a])
        diff = np.clip(np.array([tau[1], tau[3]]) / (2.0 * arms), -dmax, dmax)
        common = np.clip(common, lo + np.abs(diff), hi - np.abs(diff))
        thrust = np.array([common[0] + diff[0], common[0] - diff[0], common[1] - diff[1], common[1] + diff[1]])
        achieved = np.array([2 * common[0], 2 * arms[0] * diff[0], 2 * common[1], 2 * arms[1] * diff[1]])
        wanted = tau * np.array([gain, 1.0, 1.0, 1.0])
        e = wanted - achieved
        tol = 1e-9 * (1.0 + np.abs(wanted))
        st = self.status
        st.tau1, st.tau6, st.tau3, st.tau5 = (float(v) for v in achieved)
        st.surge_gain = gain
        # the PID arrays are in loop order (speed, heading, depth, pitch) = modes (1, 6, 3, 5): the same order
        return thrust, achieved, e > tol, e < -tol, gain


def _linear_vehicle(s: list, thrust, a: float, b: float, dt: float) -> None:
    """The paper's linear models (eqs. 9, 11, 15) with Euler kinematics, one semi-implicit Euler step, in place.

    s = [x, y, z, theta, psi, u, v, w, q, r]
    """
    t0, t1, t2, t3 = thrust.item(0), thrust.item(1), thrust.item(2), thrust.item(3)
    X, N, Z, M = t0 + t1, b * (t0 - t1), t2 + t3, a * (t3 - t2)
    x, y, z, th, psi, u, v, w, q, r = s
    u += dt * (-0.0544 * u + 0.0022 * X)
    v, r = v + dt * (-0.3108 * v - 0.4037 * r - 0.0003 * N), r + dt * (0.4979 * v - 0.0441 * r + 0.0037 * N)
    w, q = (w + dt * (-0.2604 * w + 0.4482 * q + 0.0974 * th + 0.0012 * Z - 0.0003 * M),
            q + dt * (-0.7934 * w - 0.3070 * q - 1.0902 * th - 0.0003 * Z + 0.0034 * M))
    cth, sth, cps, sps = math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    x += dt * (u * cps * cth - v * sps + w * cps * sth)
    y += dt * (u * sps * cth + v * cps + w * sps * sth)
    z += dt * (-u * sth + w * cth)
    th += dt * q
    psi = wrap_pi(psi + dt * r / cth)
    s[:] = [x, y, z, th, psi, u, v, w, q, r]


def _make(cls, controller: str):
    g = load_gains()
    core = cls(build_default_table(g), g)
    core.set_controller(controller)
    core.set_mission(TABLE1)
    core.arm(True)
    return core


def fly(core: AutopilotCore, steps: int, times_ns: np.ndarray | None = None, record: list | None = None) -> int:
    """Fly Table 1 repeatedly for ``steps`` control steps; time each ``core.step`` into ``times_ns``.

    Returns the number of waypoints reached. ``record`` collects the states fed to the core (for replays).
    """
    a, b = core.params.get("THR_ARM_A"), core.params.get("THR_ARM_B")
    s = [0.0] * 10
    st = core.state
    clock = time.perf_counter_ns
    t_restart = None
    t = 0.0
    core.state.valid = True
    core.set_mode(Mode.AUTO)
    for k in range(steps):
        st.x, st.y, st.z, st.theta, st.psi, st.u, st.v, st.w, st.q, st.r = s
        st.time_us = k * 20_000
        if record is not None:
            record.append((st.time_us, st.x, st.y, st.z, 0.0, st.theta, st.psi, st.u, st.v, st.w, 0.0, st.q, st.r))
        t0 = clock()
        core.step(DT)
        t1 = clock()
        if times_ns is not None:
            times_ns[k] = t1 - t0
        _linear_vehicle(s, core.out.thrust_n, a, b, DT)
        t += DT
        if core.mission_complete:
            if t_restart is None:
                t_restart = t + RESTART_AFTER_S
            elif t >= t_restart:          # slow path, untimed: back to the origin, mission again
                s[:] = [0.0] * 10
                st.x, st.y, st.z, st.theta, st.psi, st.u, st.v, st.w, st.q, st.r = s
                core.set_mission(TABLE1)
                core.set_mode(Mode.AUTO)
                t_restart = None
    return core.reached_count


def _timer_overhead_ns(n: int = 20000) -> float:
    clock = time.perf_counter_ns
    d = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        t1 = clock()
        d[k] = t1 - t0
    return float(np.median(d))


def _stats(times_ns: np.ndarray) -> tuple[float, float]:
    return round(float(np.median(times_ns)) / 1e3, 3), round(float(np.percentile(times_ns, 99)) / 1e3, 3)


def traced_bytes(step, st, rows, warmup: int = 100) -> tuple[int, int]:
    """Peak traced bytes above the baseline while ``rows[warmup:]`` are replayed through ``step`` into the state
    ``st`` (after ``rows[:warmup]``, traced too), and the garbage collections that ran meanwhile.

    Before the traced stretch: a full collection (it empties CPython's free lists), the float free list refilled
    (so its bounded reserve is not counted), the tuple, list and dict free lists drained and held empty (so a
    tuple, list or dict made in the step has to be allocated and shows in the peak). The replay's own cost is
    measured by calling this with a no-op step; ``tests/unit/test_core_alloc.py`` explains the method.
    """
    runs = []

    def on_gc(phase, info):
        runs.append(phase)

    def replay(fn, rs):
        for (t, x, y, z, phi, th, psi, u, v, w, p, q, r) in rs:
            st.time_us = t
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
            fn(DT)

    warm, traced = rows[:warmup], rows[warmup:]
    tracemalloc.start()
    try:
        replay(step, warm)
        gc.collect()
        gc.disable()
        spare = [float(i) + 0.5 for i in range(200)]
        del spare
        keep = [tuple(range(n)) for n in range(1, 21) for _ in range(2100)] + [[] for _ in range(200)]
        keep += [{} for _ in range(200)]
        gc.enable()
        gc.collect(0)
        slot = [None]
        gc.callbacks.append(on_gc)
        tracemalloc.reset_peak()
        base, _ = tracemalloc.get_traced_memory()
        slot[0] = (base, base)
        replay(step, traced)
        _, peak = tracemalloc.get_traced_memory()
        del keep
    finally:
        tracemalloc.stop()
        if on_gc in gc.callbacks:
            gc.callbacks.remove(on_gc)
    return peak - base, len(runs) // 2


def core_part(steps: int = 100_000) -> dict:
    """The core benchmark (module docstring). ``steps`` per variant."""
    res: dict = {"steps": steps, "python": platform.python_version(), "numpy": np.__version__,
                 "timer_overhead_us": round(_timer_overhead_ns() / 1e3, 3)}
    times = np.empty(steps, dtype=np.int64)
    for ctl in ("pid", "lqr"):
        core = _make(AutopilotCore, ctl)
        reached = fly(core, steps, times)
        res[f"{ctl}_step_us_median"], res[f"{ctl}_step_us_p99"] = _stats(times)
        res[f"{ctl}_waypoints_reached"] = reached
        plain = _make(PlainNumpyCore, ctl)
        fly(plain, steps, times)
        res[f"plain_numpy_{ctl}_step_us_median"], res[f"plain_numpy_{ctl}_step_us_p99"] = _stats(times)
        res[f"speedup_{ctl}"] = round(res[f"plain_numpy_{ctl}_step_us_median"] / res[f"{ctl}_step_us_median"], 2)
    faster = min(("pid", "lqr"), key=lambda c: res[f"plain_numpy_{c}_step_us_median"])
    res["plain_numpy_step_us_median"] = res[f"plain_numpy_{faster}_step_us_median"]
    res["plain_numpy_step_us_p99"] = res[f"plain_numpy_{faster}_step_us_p99"]
    # allocation: replay a recorded stretch (every waypoint switch and station keeping) under tracemalloc
    n_alloc = min(steps, 10_000)      # 200 s: the whole mission and the start of station keeping
    alloc = {}
    gc_runs = 0
    for ctl in ("pid", "lqr"):
        rows: list = []
        fly(_make(AutopilotCore, ctl), n_alloc + 100, record=rows)
        harness, _ = traced_bytes(lambda dt_s: None, _make(AutopilotCore, ctl).state, rows)
        core = _make(AutopilotCore, ctl)
        core.state.valid = True
        core.set_mode(Mode.AUTO)
        extra, runs = traced_bytes(core.step, core.state, rows)
        alloc[ctl] = (extra - harness) / n_alloc
        gc_runs += runs
        plain = _make(PlainNumpyCore, ctl)
        plain.state.valid = True
        plain.set_mode(Mode.AUTO)
        extra_plain, _ = traced_bytes(plain.step, plain.state, rows)
        res[f"plain_numpy_{ctl}_alloc_peak_bytes"] = extra_plain - harness
    res["alloc_bytes_per_step"] = max(alloc.values())
    res["alloc_bytes_per_step_pid"] = alloc["pid"]
    res["alloc_bytes_per_step_lqr"] = alloc["lqr"]
    res["gc_runs_during_traced_steps"] = gc_runs
    res["alloc_traced_steps"] = n_alloc
    return res


def core_targets(res: dict) -> list[tuple[str, bool, str]]:
    """(target, met, figure) for issue 3 section 7."""
    out = []
    for ctl in ("pid", "lqr"):
        m = res[f"{ctl}_step_us_median"]
        out.append((f"{ctl} step median <= 10 us", m <= 10.0, f"{m} us"))
        sp = res[f"plain_numpy_{ctl}_step_us_median"] / m
        out.append((f"{ctl} step >= 2x faster than plain numpy", sp >= 2.0, f"{sp:.2f}x"))
    b = res["alloc_bytes_per_step"]
    out.append(("0 bytes allocated per step", b == 0, f"{b} B/step"))
    return out


def _format_core(res: dict) -> str:
    lines = [f"core step, {res['steps']} steps per variant (Python {res['python']}, numpy {res['numpy']}; "
             f"timer overhead {res['timer_overhead_us']} us, included)",
             f"  {'variant':<22}{'median us':>11}{'p99 us':>10}"]
    for ctl in ("pid", "lqr"):
        lines.append(f"  {ctl + ' (core)':<22}{res[f'{ctl}_step_us_median']:>11}{res[f'{ctl}_step_us_p99']:>10}")
        lines.append(f"  {ctl + ' (plain numpy)':<22}{res[f'plain_numpy_{ctl}_step_us_median']:>11}"
                     f"{res[f'plain_numpy_{ctl}_step_us_p99']:>10}")
    lines.append(f"  allocated per step: {res['alloc_bytes_per_step']} B (plain numpy peak: "
                 f"{res['plain_numpy_pid_alloc_peak_bytes']} B pid, {res['plain_numpy_lqr_alloc_peak_bytes']} B lqr); "
                 f"GC runs: {res['gc_runs_during_traced_steps']}")
    for name, met, fig in core_targets(res):
        lines.append(f"  [{'met' if met else 'SHORT'}] {name}: {fig}")
    return "\n".join(lines)


PARTS = ("core", "loop", "lockstep", "plant", "signing")


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="python -m firmware_py.bench", description="Benchmarks of the autopilot (figures only).")
    for part in PARTS:
        ap.add_argument(f"--{part}", action="store_true", help=f"run the {part} part")
    ap.add_argument("--campaign", action="store_true", help="in-process flight and campaign figures "
                    "(firmware_py.bench.campaign; not part of the default set)")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--quick", action="store_true", help="every part briefly")
    ap.add_argument("--steps", type=int, default=None, help="core steps per variant (default 100000)")
    args = parse(ap, argv)
    if args.steps is not None and args.steps < 1000:
        raise SystemExit(fail(ap.prog, f"--steps {args.steps}: at least 1000"))
    parts = [p for p in PARTS if getattr(args, p)] or ([] if args.campaign else list(PARTS))
    res: dict = {}
    text = []
    targets: list = []
    if "core" in parts:
        steps = args.steps or (10_000 if args.quick else 100_000)
        core = core_part(steps)
        from firmware_py.bench import nav as bench_nav    # the navigation filter's step (issue 14)
        nav = bench_nav.nav_part(min(steps, 20_000))
        core.update(nav)
        res.update(core)                 # the core issue's keys at the top level, as `--core --json` prints them
        res["core"] = dict(core)         # and under "core", beside "loop", "lockstep", ... (issue 6)
        targets += core_targets(core) + bench_nav.nav_targets(nav)
        res["core_targets"] = [{"target": n, "met": m, "figure": f} for n, m, f in targets]
        text.append(_format_core(core) + "\n" + bench_nav.format_nav(nav))
    others = tuple(p for p in parts if p not in ("core", "signing"))
    if others:
        from firmware_py.bench import loop as bench_loop
        loop = bench_loop.run_parts(others, quick=args.quick)
        res.update(loop)
        targets += bench_loop.targets(loop)
        text.append(bench_loop.format_table(loop))
    if "signing" in parts:               # firmware_py/bench/signing.py: lockstep with signing on the GCS link
        from firmware_py.bench import signing as bench_signing
        res["signing"] = bench_signing.run(quick=args.quick)
        text.append(bench_signing.format_table(res["signing"]))
    if args.campaign:
        from firmware_py.bench import campaign as bench_campaign
        res["campaign"] = bench_campaign.run(quick=args.quick)
        targets += bench_campaign.targets(res["campaign"])
        text.append(bench_campaign.format_table(res["campaign"]))
    res["targets"] = [{"target": n, "met": m, "figure": f} for n, m, f in targets]
    print(json.dumps(res, indent=1) if args.json else "\n\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
