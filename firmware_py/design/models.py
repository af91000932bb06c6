"""The linear models the gains are designed on.

- ``Tf``: a SISO transfer function (polynomials, highest power of s first) that evaluates itself at s.
- ``paper_models()``: the paper's own models: eq. (9) u/tau1, eq. (11) [v, r, psi] with eq. (12) psi/tau6,
  eq. (15) [w, q, theta, z] with eq. (16) z/tau3 and eq. (18) theta/tau5, all from ``sitl.paper.load()``.
- ``sitl_models(u0)``: the same sub-blocks taken from the plant's own linearization
  (``sitl.linearize.linearize`` and ``reduced_models``), transfer functions computed from them.
- ``longitudinal_model(models)``: the 7-state LQR design model of eq. (24), [u, w, q, theta, z, int_u,
  int_theta] driven by [tau1, tau3, tau5].

Eq. (15) as printed omits the kinematic term of the depth rate: z_dot = w cos(theta) - u sin(theta)
linearizes to z_dot = w - u0 theta, so A[z, theta] = -u0 = -0.8. The plant has it, and it is what lets a
pitch change move the vehicle in depth (the whole point of the diving LOS, eq. 5), so the LQR design model
puts it back. Eq. (16) is z/tau3 of eq. (15) *without* it; the PID depth loop is designed on eq. (16) as the
paper did, and its margins are also reported on the plant's coupled model (docs/design.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Tf", "StateSpace", "DesignModels", "ModelError", "paper_models", "sitl_models",
           "longitudinal_model", "lateral_model", "ss_to_tf", "LONGITUDINAL_STATES", "LONGITUDINAL_INPUTS",
           "LATERAL_STATES", "LATERAL_INPUTS"]

LONGITUDINAL_STATES = ("u", "w", "q", "theta", "z", "int_u", "int_theta")   # eqs. (21)-(24)
LONGITUDINAL_INPUTS = ("tau1", "tau3", "tau5")
LATERAL_STATES = ("v", "r", "psi")                                           # eq. (25)
LATERAL_INPUTS = ("tau6",)

_TRIM_REL = 1e-9      # polynomial coefficients this small relative to the largest are round-off


class ModelError(RuntimeError):
    """A design model cannot be built (the plant's linearization is missing or malformed); one line."""


def _trim(p) -> tuple[float, ...]:
    """Polynomial coefficients with round-off leading terms removed (ss -> tf leaves e.g. -1e-16 s^3)."""
    c = [float(x) for x in np.atleast_1d(np.asarray(p, dtype=float))]
    big = max((abs(x) for x in c), default=0.0)
    while len(c) > 1 and abs(c[0]) <= _TRIM_REL * big:
        c.pop(0)
    return tuple(c)


@dataclass(frozen=True)
class Tf:
    """SISO transfer function num(s)/den(s), coefficients highest power first."""
    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "num", _trim(self.num))
        object.__setattr__(self, "den", _trim(self.den))
        if not any(self.den):
            raise ModelError("transfer function with a zero denominator")

    def __call__(self, s):
        """Value at complex frequency ``s`` (scalar or array)."""
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def __mul__(self, other: "Tf") -> "Tf":
        return Tf(tuple(np.polymul(self.num, other.num)), tuple(np.polymul(self.den, other.den)))

    @property
    def dc_gain(self) -> float:
        """num(0)/den(0); inf for a free integrator."""
        d = self.den[-1]
        return float(self.num[-1] / d) if d != 0.0 else float("inf")

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        return np.roots(self.num)

    def to_control(self):
        """The python-control ``TransferFunction`` (imported here only: the flight loop never needs it)."""
        import control
        return control.tf(list(self.num), list(self.den))


@dataclass(frozen=True)
class StateSpace:
    """x_dot = A x + B u with named states and inputs."""
    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]

    def __post_init__(self):
        a = np.array(self.A, dtype=float)
        b = np.array(self.B, dtype=float).reshape(a.shape[0], -1)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] != len(self.states) \
                or b.shape[1] != len(self.inputs) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ModelError(f"state-space model {self.states}/{self.inputs}: bad shape or non-finite entries")
        a.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "A", a)
        object.__setattr__(self, "B", b)

    def index(self, state: str) -> int:
        return self.states.index(state)

    def siso(self, output: str, inp: str) -> Tf:
        """Transfer function from input ``inp`` to state ``output``, other inputs held at zero."""
        c = np.zeros(len(self.states))
        c[self.index(output)] = 1.0
        return ss_to_tf(self.A, self.B[:, self.inputs.index(inp)], c)


def ss_to_tf(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> Tf:
    """Minimal SISO transfer function c (sI - A)^-1 b of a strictly proper system.

    det(sI - A + b c) - det(sI - A) = c adj(sI - A) b (matrix determinant lemma) gives the numerator without
    the round-off terms of a generic conversion; modes the output cannot see or the input cannot reach leave
    a pole and a zero at the same place (e.g. z in theta/tau5), and those pairs are cancelled.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float).reshape(-1)
    c = np.asarray(c, float).reshape(-1)
    den = np.poly(a)
    num = np.array(_trim(np.poly(a - np.outer(b, c)) - den))
    return _cancel(num, den)


_CANCEL_TOL = 1e-7


def _cancel(num: np.ndarray, den: np.ndarray) -> Tf:
    """Remove pole/zero pairs that coincide within _CANCEL_TOL (relative to 1 + |root|)."""
    zeros = list(np.roots(num)) if len(num) > 1 else []
    poles = list(np.roots(den))
    keep_z = []
    for z in zeros:
        j = next((j for j, p in enumerate(poles) if abs(p - z) <= _CANCEL_TOL * (1.0 + abs(z))), None)
        if j is None:
            keep_z.append(z)
        else:
            poles.pop(j)
    if len(keep_z) == len(zeros):
        return Tf(tuple(num), tuple(den))
    n = num[0] * np.real_if_close(np.poly(keep_z)) if keep_z else np.array([num[0]])
    d = den[0] * np.real_if_close(np.poly(poles)) if poles else np.array([den[0]])
    return Tf(tuple(np.real(n)), tuple(np.real(d)))


@dataclass(frozen=True)
class DesignModels:
    """Everything the PID and LQR designs need, from one source.

    ``speed``, ``heading``, ``depth``, ``pitch`` are the SISO plants of the four PID loops (eqs. 9, 12, 16, 18);
    ``surge`` (1x1, eq. 9), ``lateral`` (eq. 11), ``vertical`` (eq. 15 with A[z, theta] = -u0) and
    ``longitudinal`` (eq. 21: surge and vertical together) are the state-space blocks of the LQRs.
    """
    source: str                 # "paper" | "sitl"
    u0: float                   # operating surge speed, m/s
    speed: Tf                   # u/tau1
    heading: Tf                 # psi/tau6
    depth: Tf                   # z/tau3
    pitch: Tf                   # theta/tau5
    surge: StateSpace           # [u], [tau1]
    lateral: StateSpace         # [v, r, psi], [tau6]
    vertical: StateSpace        # [w, q, theta, z], [tau3, tau5]
    longitudinal: StateSpace    # [u, w, q, theta, z], [tau1, tau3, tau5] (eq. 21)

    def plant(self, loop: str) -> Tf:
        return getattr(self, loop)


def paper_models() -> DesignModels:
    """The paper's printed models (eqs. 9, 11, 12, 15, 16, 18) from ``sitl.paper.load()``.

    The vertical block is eq. (15) with the kinematic term A[z, theta] = -u0 restored (see the module doc);
    the PID plants are the printed transfer functions, eq. (16) included as printed.
    """
    from sitl.paper import load
    p = load()
    u0 = float(p["operating_point"]["nu0"][0])
    su, hd, dp = p["surge"], p["heading"], p["depth"]
    num, den = np.asarray(su["tf_num"], float), np.asarray(su["tf_den"], float)
    if len(num) != 1 or len(den) != 2:
        raise ModelError("eq. (9) must be first order: b/(s + a)")
    # eq. (9) as a state space: u_dot = -a u + b tau1 (den normalized to a monic polynomial)
    surge = StateSpace([[-den[1] / den[0]]], [[num[0] / den[0]]], ("u",), ("tau1",))
    lateral = StateSpace(hd["A"], hd["B"], tuple(hd["states"]), (hd["input"],))        # eq. (11)
    a_v = np.array(dp["A"], dtype=float)
    states_v = tuple(dp["states"])
    a_v[states_v.index("z"), states_v.index("theta")] = -u0          # z_dot = w - u0 theta (not printed)
    vertical = StateSpace(a_v, dp["B"], states_v, tuple(dp["inputs"]))                 # eq. (15)
    return DesignModels(
        source="paper", u0=u0,
        speed=Tf(su["tf_num"], su["tf_den"]),                                            # eq. (9)
        heading=Tf(hd["tf_psi_tau6_num"], hd["tf_psi_tau6_den"]),                        # eq. (12)
        depth=Tf(dp["tf_z_tau3_num"], dp["tf_z_tau3_den"]),                              # eq. (16)
        pitch=Tf(dp["tf_theta_tau5_num"], dp["tf_theta_tau5_den"]),                      # eq. (18)
        surge=surge, lateral=lateral, vertical=vertical, longitudinal=_stack(surge, vertical))


def _stack(surge: StateSpace, vertical: StateSpace) -> StateSpace:
    """Eq. (21) from eq. (9) and eq. (15): surge decoupled from the vertical plane, as eq. (9) assumes."""
    a = np.zeros((5, 5))
    b = np.zeros((5, 3))
    a[0, 0], b[0, 0] = surge.A[0, 0], surge.B[0, 0]
    a[1:, 1:] = vertical.A
    b[1:, 1:] = vertical.B
    return StateSpace(a, b, ("u",) + vertical.states, surge.inputs + vertical.inputs)


# the plant names its inputs by generalized force (X, Z, M, N); the paper by mode (tau1, tau3, tau5, tau6)
_MODE_OF_FORCE = {"X": "tau1", "Y": "tau2", "Z": "tau3", "K": "tau4", "M": "tau5", "N": "tau6"}


def _block(blocks: dict, name: str, states: tuple[str, ...], inputs: tuple[str, ...]) -> StateSpace:
    try:
        b = blocks[name]
        ss = StateSpace(b["A"], b["B"], tuple(b["states"]),
                        tuple(_MODE_OF_FORCE.get(i, i) for i in b["inputs"]))
    except (KeyError, TypeError, ValueError) as e:
        raise ModelError(f"plant linearization: block {name!r} is malformed ({e})") from None
    if ss.states != states or ss.inputs != inputs:
        raise ModelError(f"plant linearization: block {name!r} has states {ss.states} inputs {ss.inputs}, "
                         f"expected {states} {inputs}")
    return ss


def sitl_models(u0: float = 0.8) -> DesignModels:
    """The paper's sub-blocks taken from the plant's numerical linearization at nu0 = (u0, 0, 0, 0, 0, 0).

    The PID plants are the SISO transfer functions of those blocks: u/tau1, psi/tau6, z/tau3 and
    theta/tau5. The plant's depth block carries its own A[z, theta] (the kinematic term), so its z/tau3
    is the coupled one, unlike eq. (16).
    """
    try:
        from sitl.linearize import linearize, reduced_models
    except ImportError as e:
        raise ModelError(f"--from-sitl needs sitl.linearize, which cannot be imported ({e})") from None
    try:
        a, b = linearize(u0=u0)
        blocks = reduced_models(a, b)
    except Exception as e:          # the plant's own error, reported in one line
        raise ModelError(f"plant linearization at u0={u0:g} failed: {type(e).__name__}: {e}") from None
    surge = _block(blocks, "surge", ("u",), ("tau1",))
    lateral = _block(blocks, "heading", LATERAL_STATES, LATERAL_INPUTS)
    vertical = _block(blocks, "depth", ("w", "q", "theta", "z"), ("tau3", "tau5"))
    longitudinal = _block(blocks, "longitudinal", LONGITUDINAL_STATES[:5], LONGITUDINAL_INPUTS)
    return DesignModels(
        source="sitl", u0=float(u0),
        speed=surge.siso("u", "tau1"), heading=lateral.siso("psi", "tau6"),
        depth=vertical.siso("z", "tau3"), pitch=vertical.siso("theta", "tau5"),
        surge=surge, lateral=lateral, vertical=vertical, longitudinal=longitudinal)


def longitudinal_model(m: DesignModels) -> StateSpace:
    """Eq. (24): [u, w, q, theta, z] (eq. 21) augmented with x_int_u (eq. 22) and x_int_theta (eq. 23).

    The integrator rows use the selector [1 0 0 0 0; 0 0 0 1 0] (2x5; the printed 2x4 is a misprint).
    """
    a = np.zeros((7, 7))
    b = np.zeros((7, 3))
    a[:5, :5] = m.longitudinal.A
    b[:5, :] = m.longitudinal.B
    a[5, 0] = 1.0                     # d/dt int(u - u_d) = u - u_d   (eq. 22)
    a[6, 3] = 1.0                     # d/dt int(theta - theta_r)     (eq. 23)
    return StateSpace(a, b, LONGITUDINAL_STATES, LONGITUDINAL_INPUTS)


def lateral_model(m: DesignModels) -> StateSpace:
    """Eq. (25): [v, r, psi - psi_d] driven by tau6 (the block of eq. 11)."""
    return m.lateral
