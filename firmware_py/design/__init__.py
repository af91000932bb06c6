"""Offline gain design with python-control: ``python -m firmware_py.design``.

- Designs the four PID loops (eqs. 10, 13, 17, 19) and the two LQRs (eqs. 20-26) on linear models: the
  paper's own (eqs. 9, 11/12, 15/16, 18; default) or the plant's linearization (``--from-sitl``).
- Checks the paper's acceptance: every loop stable, phase margin at least the paper's, infinite gain margin
  (or >= 20 dB), Ms < 2; every LQR closed-loop eigenvalue in the open left half plane.
- Reports the same gains on the other model (the plant's linearization for a paper design, and back).
- Writes the gains file the autopilot loads at start (``firmware_py/config/gains.py`` format).

Only this package imports python-control; the flight code reads the gains file and never designs.

Usage::

    result = run_design("paper")           # DesignResult: .pid, .lqr, .failures, .other
    doc = to_json(result)                  # the --json document
    write_gains(result, "gains.toml")
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .lqr import LQR_SPECS, LqrDesign, design_all, evaluate_lqr
from .lqr import check as check_lqr
from .models import DesignModels, ModelError, paper_models, sitl_models
from .pid import (LOOPS, PAPER_PHASE_MARGIN_DEG, PID_SPECS, DesignError, Margins, PidDesign, design_pid,
                  evaluate_pid)
from .pid import check as check_pid

__all__ = ["DesignResult", "OtherModel", "run_design", "to_json", "gains_document", "write_gains",
           "installed_gains_path", "ModelError", "DesignError"]


@dataclass
class OtherModel:
    """The same gains applied to the other model (``available`` False when it cannot be built)."""
    source: str
    available: bool
    note: str = ""
    pid: dict[str, Margins] = field(default_factory=dict)
    lqr: dict[str, tuple[complex, ...]] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)


@dataclass
class DesignResult:
    models: DesignModels
    pid: dict[str, PidDesign]
    lqr: dict[str, LqrDesign]
    failures: list[str]
    other: OtherModel

    @property
    def passed(self) -> bool:
        return not self.failures


def run_design(source: str = "paper", u0: float = 0.8, cross_check: bool = True) -> DesignResult:
    """Design every gain on ``source`` ("paper" | "sitl") and check the acceptance.

    Raises ``ModelError`` when the models cannot be built and ``DesignError`` when a spec cannot be placed.
    """
    if source == "paper":
        models = paper_models()
    elif source == "sitl":
        models = sitl_models(u0)
    else:
        raise ModelError(f"unknown model source {source!r} (paper or sitl)")
    pid = design_pid(models, PID_SPECS)
    lqr = design_all(models, LQR_SPECS)
    failures = [f for d in pid.values() for f in check_pid(d)] + [f for d in lqr.values() for f in check_lqr(d)]
    other_src = "sitl" if source == "paper" else "paper"
    other = OtherModel(other_src, False, "not requested")
    if cross_check:
        try:
            om = sitl_models(u0) if other_src == "sitl" else paper_models()
        except ModelError as e:
            other = OtherModel(other_src, False, str(e))
        else:
            other = OtherModel(other_src, True, "")
            other.pid = evaluate_pid(pid, om)
            other.lqr = evaluate_lqr(lqr, om)
            for loop, m in other.pid.items():
                probe = PidDesign(loop, pid[loop].structure, pid[loop].kp, pid[loop].ki, pid[loop].kd, 0.0,
                                  pid[loop].spec, om.plant(loop), m)
                other.failures += [f"{other_src} model: {f}" for f in check_pid(probe)]
            for name, eig in other.lqr.items():
                if not all(e.real < 0.0 for e in eig):
                    other.failures.append(f"{other_src} model: lqr {name}: closed-loop eigenvalue in the RHP")
    return DesignResult(models, pid, lqr, failures, other)


# ----- JSON ------------------------------------------------------------------------------------------

def _num(x: float):
    """JSON has no infinity: an infinite margin is written as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def _cplx(vals) -> list[list[float]]:
    """Complex numbers as [re, im] pairs."""
    return [[float(complex(v).real), float(complex(v).imag)] for v in vals]


def _margins_json(m: Margins) -> dict:
    return {"phase_margin_deg": _num(m.phase_margin_deg), "gain_margin_db": _num(m.gain_margin_db),
            "ms": _num(m.ms), "crossover_rad_s": _num(m.crossover_rad_s),
            "crossovers_rad_s": [float(w) for w in m.crossovers_rad_s],
            "closed_loop_poles": _cplx(m.closed_loop_poles), "stable": m.stable}


def to_json(r: DesignResult) -> dict:
    """The ``--json`` document (public keys: pid.<loop>.{kp, ki, kd, controller, phase_margin_deg,
    gain_margin_db, ms, crossover_rad_s}, lqr.<name>.{Q, R, K, closed_loop_eigenvalues}).

    ``gain_margin_db`` null means infinite; complex numbers are [re, im] pairs; ``controller`` is C(s) with
    the loop broken at the plant input (L = C G), ``plant`` is G(s).
    """
    o = r.other
    pid = {}
    for loop in LOOPS:
        d = r.pid[loop]
        c = d.controller
        pid[loop] = {
            "structure": d.structure, "kp": d.kp, "ki": d.ki, "kd": d.kd, "kb": d.kb,
            "controller": {"num": list(c.num), "den": list(c.den)},
            "plant": {"num": list(d.plant.num), "den": list(d.plant.den)},
            **_margins_json(d.margins),
            "required_phase_margin_deg": PAPER_PHASE_MARGIN_DEG[loop],
            "spec": {"crossover_rad_s": d.spec.crossover_rad_s, "phase_margin_deg": d.spec.phase_margin_deg,
                     **({"kd": d.spec.kd} if d.structure == "PID" else {})},
            "other_model": _margins_json(o.pid[loop]) if o.available else None,
        }
    lqr = {}
    for name, d in r.lqr.items():
        lqr[name] = {
            "states": list(d.model.states), "inputs": list(d.model.inputs),
            "A": d.model.A.tolist(), "B": d.model.B.tolist(),
            "Q": d.Q.tolist(), "R": d.R.tolist(), "K": d.K.tolist(),
            "state_max": [_num(x) for x in d.spec.state_max], "input_max": list(d.spec.input_max),
            "closed_loop_eigenvalues": _cplx(d.closed_loop_eigenvalues), "stable": d.stable,
            "other_model": ({"closed_loop_eigenvalues": _cplx(o.lqr[name]),
                             "stable": all(e.real < 0.0 for e in o.lqr[name])} if o.available else None),
        }
    return {"source": r.models.source, "u0": r.models.u0, "pid": pid, "lqr": lqr,
            "acceptance": {"passed": r.passed, "failures": list(r.failures)},
            "other_model": {"source": o.source, "available": o.available, "note": o.note,
                            "failures": list(o.failures)}}


# ----- gains file ------------------------------------------------------------------------------------

def gains_document(r: DesignResult) -> dict:
    """The gains file content (``firmware_py/config/gains.py`` format) with the design figures as extra keys."""
    pid = {}
    for loop in LOOPS:
        d = r.pid[loop]
        m = d.margins
        t = {"kp": d.kp, "ki": d.ki, "kd": d.kd}
        if d.ki > 0.0:
            t["kb"] = d.kb
        t.update({"structure": d.structure, "phase_margin_deg": m.phase_margin_deg,
                  "gain_margin_db": m.gain_margin_db, "ms": m.ms, "crossover_rad_s": m.crossover_rad_s})
        pid[loop] = t
    lqr = {}
    for name, d in r.lqr.items():
        lqr[name] = {"states": list(d.model.states), "inputs": list(d.model.inputs), "K": d.K.tolist(),
                     "Q": d.Q.tolist(), "R": d.R.tolist(),
                     "closed_loop_eigenvalues_re": [float(e.real) for e in d.closed_loop_eigenvalues]}
    return {"format_version": 1, "source": r.models.source, "pid": pid, "lqr": lqr,
            "design": {"tool": "python -m firmware_py.design", "u0": r.models.u0,
                       "models": ("paper eqs. (9), (11), (12), (15) with A[z,theta] = -u0, (16), (18)"
                                  if r.models.source == "paper" else "sitl.linearize reduced models")}}


def installed_gains_path() -> Path:
    """The packaged gains file the autopilot loads by default."""
    return Path(__file__).resolve().parent.parent / "config" / "data" / "gains.toml"


def write_gains(r: DesignResult, path) -> Path:
    """Write the gains file through ``firmware_py.config.gains.save_gains`` (validated on the way out)."""
    from firmware_py.config.gains import save_gains
    path = Path(path)
    save_gains(gains_document(r), path)
    return path
