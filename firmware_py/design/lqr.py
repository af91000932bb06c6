"""LQR design for the longitudinal (eqs. 21-24) and lateral (eqs. 25-26) subsystems.

- ``LqrSpec``: Bryson's rule, the largest acceptable excursion of each state and input
  (Q_ii = 1/x_max^2, R_jj = 1/u_max^2; an infinite x_max leaves that state unweighted).
- ``design_lqr(model, spec)``: K from python-control's ``lqr`` (u = -K x, eq. 20), with the closed-loop
  eigenvalues eig(A - B K) and checks of controllability and of the sign of every eigenvalue.
- ``design_all(models)``: both subsystems; ``evaluate_lqr`` applies the same K to another model.

Lateral: "the Q matrix will only contain the element that dictates the evolution of the output" (text after
eq. 26), so only psi is weighted; (A, Q^1/2) stays detectable because v and r are stable and observable
through psi.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .models import DesignModels, StateSpace, lateral_model, longitudinal_model
from .pid import DesignError

__all__ = ["LqrSpec", "LqrDesign", "LQR_SPECS", "bryson", "design_lqr", "design_all", "evaluate_lqr", "check"]

_ZERO_REL = 1e-9      # |K_ij| below this fraction of max |K| is solver round-off


@dataclass(frozen=True)
class LqrSpec:
    """Largest acceptable excursions, in the model's state and input order (SI units)."""
    state_max: tuple[float, ...]
    input_max: tuple[float, ...]
    note: str = ""


LQR_SPECS: dict[str, LqrSpec] = {
    # [u m/s, w m/s, q rad/s, theta rad, z m, int_u m, int_theta rad s] ; [tau1 N, tau3 N, tau5 N m]
    "longitudinal": LqrSpec((0.25, 0.5, 0.3, 0.15, 1.5, 1.0, 0.5), (120.0, 100.0, 80.0),
                            note="eq. (24), Bryson's rule"),
    # [v m/s, r rad/s, psi rad] ; [tau6 N m]: only psi weighted (text after eq. 26)
    "lateral": LqrSpec((math.inf, math.inf, 0.5), (40.0,), note="eq. (26), Q on psi only"),
}


@dataclass(frozen=True)
class LqrDesign:
    """State feedback u = -K x of one subsystem and what it does to the design model."""
    name: str
    model: StateSpace
    spec: LqrSpec
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    closed_loop_eigenvalues: tuple[complex, ...]

    @property
    def stable(self) -> bool:
        return all(e.real < 0.0 for e in self.closed_loop_eigenvalues)


def bryson(state_max, input_max) -> tuple[np.ndarray, np.ndarray]:
    """Q = diag(1/x_max^2) (0 for an infinite x_max), R = diag(1/u_max^2)."""
    xs = np.asarray(state_max, float)
    us = np.asarray(input_max, float)
    if np.any(~(xs > 0.0)) or np.any(~(us > 0.0)) or not np.all(np.isfinite(us)):
        raise DesignError("Bryson limits must be positive (states may be inf, inputs finite)")
    return np.diag(np.where(np.isinf(xs), 0.0, 1.0 / xs ** 2)), np.diag(1.0 / us ** 2)


def _eig(a: np.ndarray) -> tuple[complex, ...]:
    e = np.linalg.eigvals(a)
    return tuple(complex(x) for x in e[np.lexsort((e.imag, e.real))])


def design_lqr(name: str, model: StateSpace, spec: LqrSpec) -> LqrDesign:
    """K minimizing int(x'Qx + u'Ru) dt for x_dot = A x + B u (python-control ``lqr``)."""
    import control
    n, m = model.B.shape
    if len(spec.state_max) != n or len(spec.input_max) != m:
        raise DesignError(f"{name}: spec has {len(spec.state_max)} states/{len(spec.input_max)} inputs, "
                          f"model {n}/{m}")
    ctrb_rank = np.linalg.matrix_rank(control.ctrb(model.A, model.B))
    if ctrb_rank < n:
        raise DesignError(f"{name}: (A, B) is not controllable (rank {ctrb_rank} < {n})")
    q, r = bryson(spec.state_max, spec.input_max)
    try:
        k, _s, _e = control.lqr(model.A, model.B, q, r)
    except Exception as e:           # python-control raises on a non-stabilizable/undetectable pair
        raise DesignError(f"{name}: LQR has no solution ({type(e).__name__}: {e})") from None
    k = np.asarray(k, float)
    # entries the Riccati solver leaves at round-off level (e.g. surge <-> vertical, decoupled in eq. 21)
    k[np.abs(k) < _ZERO_REL * np.abs(k).max()] = 0.0
    return LqrDesign(name, model, spec, q, r, k, _eig(model.A - model.B @ k))


def design_all(models: DesignModels, specs: dict[str, LqrSpec] | None = None) -> dict[str, LqrDesign]:
    """Longitudinal K (3x7, [u, w, q, theta, z, int_u, int_theta] -> [tau1, tau3, tau5]) and lateral K (1x3)."""
    specs = LQR_SPECS if specs is None else specs
    return {"longitudinal": design_lqr("longitudinal", longitudinal_model(models), specs["longitudinal"]),
            "lateral": design_lqr("lateral", lateral_model(models), specs["lateral"])}


def evaluate_lqr(designs: dict[str, LqrDesign], models: DesignModels) -> dict[str, tuple[complex, ...]]:
    """eig(A - B K) of the same gains on another model (e.g. the plant's own linearization)."""
    other = {"longitudinal": longitudinal_model(models), "lateral": lateral_model(models)}
    return {name: _eig(other[name].A - other[name].B @ d.K) for name, d in designs.items()}


def check(d: LqrDesign) -> list[str]:
    """Acceptance failures (empty when it passes): every closed-loop eigenvalue in the open left half plane."""
    if d.stable:
        return []
    worst = max(e.real for e in d.closed_loop_eigenvalues)
    return [f"lqr {d.name}: closed-loop eigenvalue with real part {worst:.4g} >= 0"]
