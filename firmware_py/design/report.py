"""Readable output of a design: a text table, Bode and step-response PNGs (cf. the paper's Figs. 4-5).

- ``table(result)``: gains, margins and closed-loop figures of every loop, on the design model and on the
  other model, and the LQR gains with their closed-loop eigenvalues.
- ``step_metrics(tf)``: rise time to 63 % and 90 %, overshoot and 5 % settling time of a unit step.
- ``reference_tf(design)``: the closed-loop reference response of a PID loop with the derivative on the
  measurement (y/r = (kp + ki/s) G / (1 + C G)).
- ``write_plots(result, directory)``: ``bode.png`` (open loop L and closed loop T of each loop, like
  Fig. 4), ``step.png`` (reference tracking, like Fig. 5), ``step_lqr.png`` (LQR responses to a step of
  the desired speed, depth and heading); returns the paths written.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .models import Tf
from .pid import LOOPS, PAPER_PHASE_MARGIN_DEG, PidDesign

__all__ = ["table", "step_metrics", "reference_tf", "write_plots", "lqr_initial_response"]

_UNITS = {"speed": ("N s/m", "N/m", "N s^2/m"), "heading": ("N m/rad", "N m/(rad s)", "N m s/rad"),
          "depth": ("N/m", "N/(m s)", "N s/m"), "pitch": ("N m/rad", "N m/(rad s)", "N m s/rad")}
_OUTPUT = {"speed": "u [m/s]", "heading": "psi [rad]", "depth": "z [m]", "pitch": "theta [rad]"}


def reference_tf(d: PidDesign) -> Tf:
    """y/r with the derivative acting on the measured rate only: (kp + ki/s) G / (1 + (kp + ki/s + kd s) G)."""
    cr = Tf((d.kp, d.ki), (1.0, 0.0)) if d.ki else Tf((d.kp,), (1.0,))
    c = d.controller
    g = d.plant
    # C and Cr share their denominator (1, or s with an integrator), which cancels
    num = np.polymul(cr.num, g.num)
    den = np.polyadd(np.polymul(c.den, g.den), np.polymul(c.num, g.num))
    return Tf(tuple(num), tuple(den))


def _t_end(tf: Tf) -> float:
    slow = min((-p.real for p in tf.poles() if p.real < 0.0), default=0.1)
    return float(min(max(8.0 / max(slow, 1e-6), 20.0), 600.0))


def step_metrics(tf: Tf, t_end: float | None = None) -> dict:
    """Unit-step figures of a stable ``tf``: t63_s, t90_s, overshoot_pct, settle5_s, final."""
    import control
    t_end = _t_end(tf) if t_end is None else t_end
    t = np.linspace(0.0, t_end, 4001)
    y = np.asarray(control.step_response(tf.to_control(), T=t).outputs).reshape(-1)
    final = tf.dc_gain if math.isfinite(tf.dc_gain) else float(y[-1])

    def first(level):
        idx = np.nonzero(y >= level * final)[0]
        return float(t[idx[0]]) if len(idx) else math.inf

    outside = np.nonzero(np.abs(y - final) > 0.05 * abs(final))[0]
    settle = float(t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(t) else \
        (0.0 if not len(outside) else math.inf)
    return {"t63_s": first(0.63), "t90_s": first(0.9),
            "overshoot_pct": float(max(0.0, (y.max() - final) / abs(final) * 100.0)) if final else 0.0,
            "settle5_s": settle, "final": float(final)}


def _fmt(x: float, spec: str = ".3g") -> str:
    return "inf" if (isinstance(x, float) and math.isinf(x)) else format(x, spec)


def table(r) -> str:
    """The --report table (plain text)."""
    src = {"paper": "paper eqs. (9), (12), (16), (18)", "sitl": "plant linearization (sitl.linearize)"}
    lines = [f"PID design on the {src[r.models.source]}, u0 = {r.models.u0:g} m/s",
             f"{'loop':8} {'type':4} {'kp':>9} {'ki':>9} {'kd':>9} {'wc rad/s':>9} {'PM deg':>7} "
             f"{'paper':>6} {'GM dB':>6} {'Ms':>6} {'t63 s':>6} {'t90 s':>6} {'OS %':>5}"]
    for loop in LOOPS:
        d = r.pid[loop]
        m = d.margins
        sm = step_metrics(reference_tf(d))
        lines.append(f"{loop:8} {d.structure:4} {d.kp:9.4g} {d.ki:9.4g} {d.kd:9.4g} {m.crossover_rad_s:9.3g} "
                     f"{m.phase_margin_deg:7.2f} {PAPER_PHASE_MARGIN_DEG[loop]:6.1f} {_fmt(m.gain_margin_db, '.1f'):>6} "
                     f"{m.ms:6.3f} {_fmt(sm['t63_s'], '.1f'):>6} {_fmt(sm['t90_s'], '.1f'):>6} "
                     f"{sm['overshoot_pct']:5.1f}")
    lines.append("  units: " + "; ".join(f"{k} kp [{u[0]}] ki [{u[1]}] kd [{u[2]}]" for k, u in _UNITS.items()))
    o = r.other
    if o.available:
        lines.append(f"Same gains on the {src[o.source]}:")
        for loop in LOOPS:
            m = o.pid[loop]
            lines.append(f"  {loop:8} PM {m.phase_margin_deg:7.2f} deg  GM {_fmt(m.gain_margin_db, '.1f'):>5} dB  "
                         f"Ms {m.ms:6.3f}  wc {m.crossover_rad_s:.3g} rad/s  "
                         f"{'stable' if m.stable else 'UNSTABLE'}")
    else:
        lines.append(f"Other model ({o.source}): {o.note}")
    for name, d in r.lqr.items():
        lines.append(f"LQR {name}: states {list(d.model.states)} inputs {list(d.model.inputs)} (u = -K x)")
        for i, inp in enumerate(d.model.inputs):
            lines.append(f"  K[{inp:5}] = [" + ", ".join(f"{k:9.4g}" for k in d.K[i]) + "]")
        lines.append("  eig(A - B K) = " + ", ".join(_c(e) for e in d.closed_loop_eigenvalues))
        if o.available:
            lines.append(f"  on the {o.source} model: " + ", ".join(_c(e) for e in o.lqr[name]))
    lines.append("Acceptance: " + ("PASS" if r.passed else "FAIL: " + "; ".join(r.failures)))
    if o.available:
        lines.append(f"On the {o.source} model: " + ("PASS" if not o.failures else "FAIL: " + "; ".join(o.failures)))
    return "\n".join(lines)


def _c(e: complex) -> str:
    return f"{e.real:.3g}" if abs(e.imag) < 1e-12 else f"{e.real:.3g}{e.imag:+.3g}j"


def lqr_initial_response(d, x0, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (n x len(t)) and inputs (m x len(t)) of x_dot = (A - B K) x from x0 (deviation coordinates)."""
    import control
    a = d.model.A - d.model.B @ d.K
    n = a.shape[0]
    sys = control.ss(a, np.zeros((n, 1)), np.eye(n), np.zeros((n, 1)))
    x = np.asarray(control.initial_response(sys, T=t, X0=np.asarray(x0, float)).outputs).reshape(n, -1)
    return x, -d.K @ x


def write_plots(r, directory) -> list[Path]:
    """``bode.png``, ``step.png`` (the four PID loops) and ``step_lqr.png`` into ``directory`` (created)."""
    import control
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullLocator

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    # Bode of the open loop L = C G (blue) and the closed loop L/(1+L) (black), as in Fig. 4
    fig, axes = plt.subplots(2, len(LOOPS), sharex="col", figsize=(16, 6.5), squeeze=False)
    w = np.logspace(-3, 2, 600)
    for col, loop in enumerate(LOOPS):
        d = r.pid[loop]
        lj = (d.controller * d.plant)(1j * w)
        tj = lj / (1.0 + lj)
        ax1, ax2 = axes[0][col], axes[1][col]
        ax1.semilogx(w, 20 * np.log10(np.abs(lj)), "b", label="open loop L = C G")
        ax1.semilogx(w, 20 * np.log10(np.abs(tj)), "k", label="closed loop L/(1+L)")
        ax1.axhline(0.0, color="0.6", lw=0.8)
        ax1.axvline(d.margins.crossover_rad_s, color="0.6", lw=0.8, ls="--")
        ax1.set_title(f"{loop} {d.structure}: PM {d.margins.phase_margin_deg:.1f} deg, "
                      f"GM {_fmt(d.margins.gain_margin_db, '.1f')} dB, Ms {d.margins.ms:.2f}", fontsize=9)
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(lj))), "b")
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(tj))), "k")
        ax2.axhline(-180.0, color="0.6", lw=0.8)
        ax2.set_xlabel("frequency [rad/s]")
        for ax in (ax1, ax2):
            ax.grid(True, lw=0.3)
            # plain decade labels and no minor ticks: mathtext tick labels make log axes slow to draw
            ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x:g}"))
        if col == 0:
            ax1.set_ylabel("magnitude [dB]")
            ax2.set_ylabel("phase [deg]")
            ax1.legend(loc="lower left", fontsize=8)
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.09, top=0.94, wspace=0.25, hspace=0.15)
    paths.append(out / "bode.png")
    fig.savefig(paths[-1], dpi=72)
    plt.close(fig)

    # reference tracking of each loop (derivative on the measurement), as in Fig. 5
    fig, axes = plt.subplots(1, len(LOOPS), figsize=(16, 3.6), squeeze=False)
    for col, loop in enumerate(LOOPS):
        d = r.pid[loop]
        ref = reference_tf(d)
        t = np.linspace(0.0, _t_end(ref), 1200)
        y = np.asarray(control.step_response(ref.to_control(), T=t).outputs).reshape(-1)
        ax = axes[0][col]
        ax.plot(t, np.ones_like(t), "k--", lw=0.8, label="reference")
        ax.plot(t, y, "b", label=_OUTPUT[loop])
        ax.set_xlabel("time [s]")
        ax.set_title(f"{loop}: kp={d.kp:.4g} ki={d.ki:.4g} kd={d.kd:.4g}", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0][0].set_ylabel("unit step response")
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.16, top=0.9, wspace=0.25)
    paths.append(out / "step.png")
    fig.savefig(paths[-1], dpi=72)
    plt.close(fig)

    # LQR: deviation responses from an initial error (a step of the desired value)
    cases = [("longitudinal", "u_d step +0.5 m/s", [-0.5, 0, 0, 0, 0, 0, 0], 0, 60.0),
             ("longitudinal", "z_d step +5 m", [0, 0, 0, 0, -5.0, 0, 0], 4, 120.0),
             ("lateral", "psi_d step +90 deg", [0, 0, -math.pi / 2], 2, 40.0)]
    fig, axes = plt.subplots(2, len(cases), figsize=(15, 6), squeeze=False)
    for col, (name, label, x0, idx, t_end) in enumerate(cases):
        d = r.lqr[name]
        t = np.linspace(0.0, t_end, 1200)
        x, u = lqr_initial_response(d, x0, t)
        ax = axes[0][col]
        for i, s in enumerate(d.model.states):
            if not s.startswith("int_"):
                ax.plot(t, x[i], label=s, lw=1.8 if i == idx else 0.9)
        ax.set_title(f"LQR {name}: {label}", fontsize=9)
        ax.set_ylabel("deviation from desired [SI]")
        ax.legend(fontsize=7)
        ax = axes[1][col]
        for j, inp in enumerate(d.model.inputs):
            ax.plot(t, u[j], label=inp)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("demand [N, N m]")
        ax.legend(fontsize=7)
        for ax in axes[:, col]:
            ax.grid(True, lw=0.3)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.09, top=0.94, wspace=0.28, hspace=0.2)
    paths.append(out / "step_lqr.png")
    fig.savefig(paths[-1], dpi=72)
    plt.close(fig)
    return paths
