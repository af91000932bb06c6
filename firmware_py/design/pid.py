"""PID design for the paper's four loops by placing one point of the loop's Nyquist curve.

- ``LoopSpec``: structure (PI | PD | PID), the crossover frequency and phase margin to place, the fixed
  derivative gain of the PID, the paper's phase margin to meet.
- ``place(plant, spec)``: solve L(j wc) = C(j wc) G(j wc) = exp(j (PM - 180 deg)) for the gains
  (Astrom & Hagglund's frequency-domain point placement).
- ``loop_margins(plant, controller)``: phase margin (smallest over all gain crossovers), gain margin,
  maximum sensitivity Ms = max |1/(1 + L(jw))|, crossovers and closed-loop poles.
- ``design_pid(models)``: the four loops (eqs. 10, 13, 17, 19) with their margins.

The controller C(s) is the loop broken at the plant input, acting on the measured output y:
speed PI  C = kp + ki/s (eq. 10), heading PD C = kp + kd s (eq. 13: tau6 = kp psi_err - kd r, r = s psi),
depth PD C = kp + kd s (eq. 17), pitch PID C = kp + ki/s + kd s (eq. 19). The derivative acts on a measured
rate (r, q, or the depth rate), so C needs no derivative filter and L = C G stays strictly proper.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .models import DesignModels, Tf

__all__ = ["LoopSpec", "Margins", "PidDesign", "PID_SPECS", "PAPER_PHASE_MARGIN_DEG", "LOOPS", "place",
           "controller_tf", "loop_margins", "max_sensitivity", "check", "design_pid", "evaluate_pid", "DesignError",
           "MS_MAX", "GM_MIN_DB"]

LOOPS = ("speed", "heading", "depth", "pitch")

# Phase margins printed in the paper (text after eqs. 10, 14, 17 and 19): the acceptance floor.
PAPER_PHASE_MARGIN_DEG = {"speed": 84.7, "heading": 84.9, "depth": 82.2, "pitch": 96.7}
MS_MAX = 2.0                  # "max sensitivity value is below 2" (text after eq. 10)
GM_MIN_DB = 20.0              # floor when a gain margin is finite


class DesignError(ValueError):
    """A specification cannot be met (negative gain, unstable loop, margin below the floor); one line."""


@dataclass(frozen=True)
class LoopSpec:
    """What to place for one loop.

    crossover_rad_s, phase_margin_deg : the Nyquist point L(j wc) = exp(j (PM - 180 deg)).
    kd : PID only, the derivative gain held fixed while kp and ki are solved for.
    """
    structure: str                    # "PI" | "PD" | "PID"
    crossover_rad_s: float
    phase_margin_deg: float
    kd: float = 0.0
    note: str = ""


# The design choices (docs/design.md explains each). Phase margins are placed about 1.3-1.5 deg above the
# paper's so the plant's own linearization, which differs in the last printed digits, still meets them.
PID_SPECS: dict[str, LoopSpec] = {
    # speed: wc = 0.3 rad/s (about 5.5x the open-loop pole 0.0544); 1 m/s error -> ~135 N of 240 N
    "speed": LoopSpec("PI", 0.30, 86.0, note="eq. (10) on eq. (9)"),
    # heading: wc = 0.5 rad/s, just above the sway-yaw mode (|p| = 0.46 rad/s); below it kd < 0
    "heading": LoopSpec("PD", 0.50, 86.3, note="eq. (13) on eq. (12)"),
    # depth: wc = 0.2 rad/s; 1 m error -> ~60 N of ~170 N heave authority
    "depth": LoopSpec("PD", 0.20, 83.6, note="eq. (17) on eq. (16)"),
    # pitch: PM >= 96.7 deg forces kp G(0) < 1 and a low, integral-set crossover (docs/design.md)
    "pitch": LoopSpec("PID", 0.17, 98.5, kd=100.0, note="eq. (19) on eq. (18)"),
}


@dataclass(frozen=True)
class Margins:
    """Robustness figures of one loop L = C G."""
    phase_margin_deg: float           # smallest over all gain crossovers
    gain_margin_db: float             # +inf when the phase never crosses -180 deg
    ms: float                         # max |S(jw)|, S = 1/(1 + L)
    crossover_rad_s: float            # gain crossover of the smallest phase margin
    crossovers_rad_s: tuple[float, ...]
    closed_loop_poles: tuple[complex, ...]

    @property
    def stable(self) -> bool:
        return all(p.real < 0.0 for p in self.closed_loop_poles)


@dataclass(frozen=True)
class PidDesign:
    """Gains of one loop, its controller C(s) and its margins on the design plant."""
    loop: str
    structure: str
    kp: float
    ki: float
    kd: float
    kb: float                         # back-calculation gain (1/s) for loops with an integrator, else 0
    spec: LoopSpec
    plant: Tf
    margins: Margins
    extra: dict = field(default_factory=dict)

    @property
    def controller(self) -> Tf:
        return controller_tf(self.kp, self.ki, self.kd)


def controller_tf(kp: float, ki: float, kd: float) -> Tf:
    """C(s) = kp + ki/s + kd s as num/den (PD: den [1]; with an integrator: den [1, 0])."""
    if ki != 0.0:
        return Tf((kd, kp, ki) if kd != 0.0 else (kp, ki), (1.0, 0.0))
    return Tf((kd, kp) if kd != 0.0 else (kp,), (1.0,))


def place(plant: Tf, spec: LoopSpec) -> tuple[float, float, float]:
    """Gains (kp, ki, kd) that put L(j wc) at exp(j (PM - 180 deg)).

    C(j wc) = exp(j (PM - 180 deg)) / G(j wc) fixes the complex value of C at wc: its real part is kp and its
    imaginary part is kd wc - ki / wc, which gives ki (PI), kd (PD), or ki for the given kd (PID).
    """
    wc = spec.crossover_rad_s
    if not (wc > 0.0 and math.isfinite(wc)):
        raise DesignError(f"crossover frequency {wc!r} rad/s must be positive")
    c = complex(np.exp(1j * math.radians(spec.phase_margin_deg - 180.0)) / complex(plant(1j * wc)))
    kp = c.real
    if spec.structure == "PI":
        ki, kd = -wc * c.imag, 0.0
    elif spec.structure == "PD":
        ki, kd = 0.0, c.imag / wc
    elif spec.structure == "PID":
        kd = float(spec.kd)
        ki = wc * (kd * wc - c.imag)
    else:
        raise DesignError(f"unknown controller structure {spec.structure!r}")
    for name, v in (("kp", kp), ("ki", ki), ("kd", kd)):
        if v < 0.0:
            raise DesignError(f"{spec.structure} at wc={wc:g} rad/s, PM={spec.phase_margin_deg:g} deg needs "
                              f"{name}={v:.4g} < 0: choose another crossover")
    return float(kp), float(ki), float(kd)


def _freq_grid(loop: Tf) -> np.ndarray:
    """Log grid spanning every pole/zero corner by 3 decades on each side."""
    corners = [abs(x) for x in np.concatenate([loop.poles(), loop.zeros()]) if abs(x) > 1e-12]
    lo = min(corners, default=1.0) * 1e-3
    hi = max(corners, default=1.0) * 1e3
    return np.logspace(math.log10(lo), math.log10(hi), 6000)


def max_sensitivity(loop: Tf) -> tuple[float, float]:
    """(Ms, w) with Ms = sup_w |1/(1 + L(jw))|: dense log grid, then golden-section refinement.

    L is strictly proper, so |S| -> 1 as w -> inf and Ms >= 1.
    """
    w = _freq_grid(loop)
    s_mag = 1.0 / np.abs(1.0 + loop(1j * w))
    i = int(np.argmax(s_mag))
    best_w, best = float(w[i]), float(s_mag[i])
    if 0 < i < len(w) - 1:
        a, b = math.log10(w[i - 1]), math.log10(w[i + 1])
        f = lambda lw: 1.0 / abs(1.0 + complex(loop(1j * 10.0 ** lw)))
        g = (math.sqrt(5.0) - 1.0) / 2.0
        c, d = b - g * (b - a), a + g * (b - a)
        for _ in range(60):
            if f(c) > f(d):
                b, d = d, c
                c = b - g * (b - a)
            else:
                a, c = c, d
                d = a + g * (b - a)
        lw = 0.5 * (a + b)
        if f(lw) > best:
            best_w, best = 10.0 ** lw, f(lw)
    if best < 1.0:
        return 1.0, math.inf
    return best, best_w


def loop_margins(plant: Tf, controller: Tf) -> Margins:
    """Margins of L = C G.

    Crossover frequencies come from python-control's ``stability_margins`` (polynomial method). At each gain
    crossover the phase margin is the angle between L(j wc) and -1, 180 deg - |arg L(j wc)| with arg in
    (-180, 180]: the usual 180 + arg L for a lagging loop, and still the distance to -1 where a PID's
    lead pushes arg L above 0 (python-control then prints about -179). The loop's phase margin is the
    smallest over all crossovers. The gain margin is the one nearest 0 dB over all phase crossovers
    (+inf when there are none). Ms is searched separately (``max_sensitivity``).
    """
    import control
    loop = controller * plant
    if len(loop.num) >= len(loop.den):
        raise DesignError("loop transfer function C G is not strictly proper")
    gms, _pms, _sms, _wpcs, wgcs, _ = control.stability_margins(loop.to_control(), returnall=True)
    wgcs = sorted(float(w) for w in np.atleast_1d(wgcs) if w > 0.0)
    pm, wgc = math.inf, math.nan
    for w in wgcs:
        p = 180.0 - abs(math.degrees(np.angle(complex(loop(1j * w)))))
        if p < pm:
            pm, wgc = p, w
    gm_db = math.inf
    for g in np.atleast_1d(gms):
        if math.isfinite(g) and g > 0.0:
            db = 20.0 * math.log10(float(g))
            if abs(db) < abs(gm_db):
                gm_db = db
    ms, _ = max_sensitivity(loop)
    char = np.polyadd(loop.den, loop.num)
    poles = tuple(complex(p) for p in np.roots(char))
    return Margins(float(pm), float(gm_db), float(ms), float(wgc), tuple(wgcs), poles)


def _kb(kp: float, ki: float, kd: float, wc: float) -> float:
    """Back-calculation gain 1/Tt: Tt = sqrt(Ti Td) for a PID, Tt = min(Ti, 1/wc) for a PI (Astrom-Hagglund)."""
    if ki <= 0.0:
        return 0.0
    ti = kp / ki if kp > 0.0 else 1.0 / wc
    tt = math.sqrt(ti * kd / kp) if (kd > 0.0 and kp > 0.0) else min(ti, 1.0 / wc)
    return 1.0 / tt


def check(d: PidDesign, required_pm_deg: float | None = None) -> list[str]:
    """Acceptance failures of one loop (empty when it passes): stable, PM >= paper's, GM, Ms < 2."""
    m = d.margins
    req = PAPER_PHASE_MARGIN_DEG[d.loop] if required_pm_deg is None else required_pm_deg
    fails = []
    if not m.stable:
        fails.append(f"{d.loop}: closed loop unstable")
    if not m.phase_margin_deg >= req:
        fails.append(f"{d.loop}: phase margin {m.phase_margin_deg:.2f} deg < {req:g} deg")
    if math.isfinite(m.gain_margin_db) and m.gain_margin_db < GM_MIN_DB:
        fails.append(f"{d.loop}: gain margin {m.gain_margin_db:.1f} dB < {GM_MIN_DB:g} dB")
    if not m.ms < MS_MAX:
        fails.append(f"{d.loop}: max sensitivity {m.ms:.3f} >= {MS_MAX:g}")
    return fails


def design_pid(models: DesignModels, specs: dict[str, LoopSpec] | None = None) -> dict[str, PidDesign]:
    """The four PID loops designed on ``models`` (eqs. 10, 13, 17, 19), each with its margins."""
    specs = PID_SPECS if specs is None else specs
    out = {}
    for loop in LOOPS:
        spec = specs[loop]
        plant = models.plant(loop)
        kp, ki, kd = place(plant, spec)
        margins = loop_margins(plant, controller_tf(kp, ki, kd))
        out[loop] = PidDesign(loop, spec.structure, kp, ki, kd, _kb(kp, ki, kd, spec.crossover_rad_s),
                              spec, plant, margins)
    return out


def evaluate_pid(designs: dict[str, PidDesign], models: DesignModels) -> dict[str, Margins]:
    """The same gains' margins on other plants (e.g. the plant's own linearization)."""
    return {loop: loop_margins(models.plant(loop), d.controller) for loop, d in designs.items()}
