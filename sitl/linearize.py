"""Numerical linearization of the plant at the paper's operating point (eq. 8) and its check against the paper.

- ``linearize(u0, vehicle)``: A (12x12), B (12x6) by central differences of the nonlinear model at trim
- ``reduced_models(A, B)``: the paper's sub-blocks (surge eq. 9, heading eq. 11, depth eq. 15, and the LQR
  longitudinal eq. 21 / lateral eq. 25 blocks)
- ``compare_paper(A, B)``: every number printed in eqs. (9), (11), (12), (15), (16), (18) next to the model's
- ``python -m sitl.linearize --u0 0.8 [--compare-paper] [--vehicle FILE]``

Operating point: nu0 = (u0, 0, 0, 0, 0, 0), level, heading north, tau = the trim force that holds it. The paper's
eta0 = 0 is taken fully submerged (default depth 5 m): below the surface layer nothing in the model depends
on depth, so A and B are those of any submerged depth (docs/model.md). B is d(xdot)/d(tau): B's velocity rows
are +M^-1 (the paper's eq. 8 prints -M^-1, a sign slip: its printed B entries are +M^-1).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from sitl.vehicle import INPUTS, STATES, DoubleHullAuv, VehicleFileError, load_vehicle

from auv_common.cli import Parser, parse

__all__ = ["linearize", "reduced_models", "compare_paper", "tf", "format_comparison", "main",
           "DEFAULT_DEPTH_M"]

DEFAULT_DEPTH_M = 5.0
_EPS_X = 1e-7      # state perturbation (m/s, rad/s, m, rad)
_EPS_TAU = 1.0     # force perturbation, N or N m (the model is affine in tau)

_IDX = {s: i for i, s in enumerate(STATES)}
_IN = {s: i for i, s in enumerate(INPUTS)}


def linearize(u0: float = 0.8, vehicle: DoubleHullAuv | None = None,
              depth_m: float = DEFAULT_DEPTH_M) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of the nonlinear model at nu0 = (u0, 0, 0, 0, 0, 0), eta0 = (0, 0, depth, 0, 0, 0), trim tau.

    Parameters
    ----------
    u0 : float
        Surge speed of the operating point, m/s (paper: 0.8).
    vehicle : DoubleHullAuv, optional
        None -> the packaged vehicle.
    depth_m : float
        Depth of the operating point; any depth where the hull is fully submerged gives the same A and B.

    Returns
    -------
    A : ndarray (12, 12)
        d(xdot)/dx, states ``STATES`` = [u v w p q r x y z phi theta psi].
    B : ndarray (12, 6)
        d(xdot)/d(tau), inputs ``INPUTS`` = [X Y Z K M N] (generalized force, not per thruster).
    """
    auv = load_vehicle() if vehicle is None else vehicle
    if not math.isfinite(u0):
        raise ValueError(f"u0 must be finite, got {u0!r}")
    x0 = np.zeros(12)
    x0[0], x0[8] = u0, depth_m
    tau0 = np.array(auv.trim_tau(u0))
    fp, fm = np.empty(12), np.empty(12)
    a = np.empty((12, 12))
    for j in range(12):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += _EPS_X
        xm[j] -= _EPS_X
        auv.derivatives_tau(0.0, xp, tau0, fp)
        auv.derivatives_tau(0.0, xm, tau0, fm)
        a[:, j] = (fp - fm) / (2.0 * _EPS_X)
    b = np.empty((12, 6))
    for j in range(6):
        tp, tm = tau0.copy(), tau0.copy()
        tp[j] += _EPS_TAU
        tm[j] -= _EPS_TAU
        auv.derivatives_tau(0.0, x0, tp, fp)
        auv.derivatives_tau(0.0, x0, tm, fm)
        b[:, j] = (fp - fm) / (2.0 * _EPS_TAU)
    return a, b


def _block(A, B, states, inputs) -> dict:
    i = [_IDX[s] for s in states]
    k = [_IN[s] for s in inputs]
    return {"A": A[np.ix_(i, i)].copy(), "B": B[np.ix_(i, k)].copy(),
            "states": list(states), "inputs": list(inputs)}


def reduced_models(A: np.ndarray, B: np.ndarray, paper_z_row: bool = False) -> dict:
    """The paper's subsystems, cut from the full linearization.

    Parameters
    ----------
    A, B : ndarray (12, 12), (12, 6)
        From ``linearize``.
    paper_z_row : bool
        True -> zero A[z, theta] in "depth" and "longitudinal", as printed in eq. (15) (the paper omits the
        kinematic term z_dot = ... - u0 theta; physics keeps it, A[z, theta] = -u0).

    Returns
    -------
    dict
        "surge" ([u], [X]; eq. 9), "heading" ([v, r, psi], [N]; eq. 11), "depth" ([w, q, theta, z], [Z, M];
        eq. 15), "longitudinal" ([u, w, q, theta, z], [X, Z, M]; eq. 21), "lateral" ([v, r, psi], [N]; eq. 25);
        each {"A", "B", "states", "inputs"} with numpy arrays.
    """
    out = {
        "surge": _block(A, B, ("u",), ("X",)),
        "heading": _block(A, B, ("v", "r", "psi"), ("N",)),
        "depth": _block(A, B, ("w", "q", "theta", "z"), ("Z", "M")),
        "longitudinal": _block(A, B, ("u", "w", "q", "theta", "z"), ("X", "Z", "M")),
        "lateral": _block(A, B, ("v", "r", "psi"), ("N",)),
    }
    if paper_z_row:
        out["depth"]["A"][3, 2] = 0.0
        out["longitudinal"]["A"][4, 3] = 0.0
    return out


def tf(a: np.ndarray, b: np.ndarray, out_idx: int, in_idx: int) -> tuple[np.ndarray, np.ndarray]:
    """Transfer function y/u of (a, b, c = e_out), monic denominator, highest power first.

    num(s) = det(sI - a + b_col c_row) - det(sI - a) for a single input and output (no feedthrough).
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    den = np.poly(a)
    bc = np.zeros((n, n))
    bc[:, out_idx] = np.asarray(b, dtype=float)[:, in_idx]
    num = np.poly(a - bc) - den
    # drop the structurally zero leading coefficient (strictly proper)
    return num[1:], den


# ---------------------------------------------------------------------------- paper comparison
def _sig(x: float, digits: int) -> float:
    """x rounded to ``digits`` significant digits (0 stays 0)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.{digits}g}")


def _dec(x: float, decimals: int = 4) -> float:
    return float(f"{x:.{decimals}f}") + 0.0   # +0.0 turns -0.0 into 0.0


def compare_paper(A: np.ndarray, B: np.ndarray, ref: dict | None = None) -> list[dict]:
    """Every printed number of eqs. (9), (11), (12), (15), (16), (18) next to the model's.

    Precision rules (docs/model.md): A and B entries are printed to 4 decimals (so B's small entries keep only
    1 or 2 significant digits),
    transfer-function coefficients to 4 significant digits (%.4g, so 0.00119 means 0.001190); a printed 0
    coefficient must be 0 to 1e-9. Eq. (15)'s A[z, theta] = 0 omits the kinematic term; the model keeps
    physics (-u0), the row is marked "physics" and eq. (16) is compared on the model with that entry zeroed.

    Returns
    -------
    list of dict
        {"eq", "item", "printed", "model", "ok", "rule"}.
    """
    from sitl import paper
    ref = paper.load() if ref is None else ref
    u0 = float(ref["operating_point"]["nu0"][0])
    rm = reduced_models(A, B)
    rows: list[dict] = []

    def add(eq, item, printed, model, rule):
        if rule == "dec4":
            ok = _dec(model) == float(printed)
        elif rule == "sig4":
            ok = abs(model) < 1e-9 if printed == 0 else _sig(model, 4) == float(printed)
        elif rule == "physics":
            ok = abs(model - (-u0)) < 1e-6
        else:
            raise ValueError(rule)
        rows.append({"eq": eq, "item": item, "printed": float(printed), "model": float(model), "ok": bool(ok),
                     "rule": rule})

    # eq. (9): u/tau1 = b/(s + a)
    s = rm["surge"]
    add("(9)", "num s^0", ref["surge"]["tf_num"][0], s["B"][0, 0], "sig4")
    add("(9)", "den s^1", ref["surge"]["tf_den"][0], 1.0, "sig4")
    add("(9)", "den s^0", ref["surge"]["tf_den"][1], -s["A"][0, 0], "sig4")
    add("(9)", "A[u,u]", -ref["surge"]["tf_den"][1], s["A"][0, 0], "dec4")

    # eq. (11) and (12)
    h = rm["heading"]
    names = h["states"]
    for i in range(3):
        for j in range(3):
            add("(11)", f"A[{names[i]},{names[j]}]", ref["heading"]["A"][i][j], h["A"][i, j], "dec4")
    for i in range(3):
        add("(11)", f"B[{names[i]},tau6]", ref["heading"]["B"][i][0], h["B"][i, 0], "dec4")
    num, den = tf(h["A"], h["B"], 2, 0)
    _add_tf(add, "(12)", ref["heading"]["tf_psi_tau6_num"], ref["heading"]["tf_psi_tau6_den"], num, den)

    # eq. (15), (16), (18)
    d = rm["depth"]
    names = d["states"]
    for i in range(4):
        for j in range(4):
            rule = "physics" if (names[i], names[j]) == ("z", "theta") else "dec4"
            add("(15)", f"A[{names[i]},{names[j]}]", ref["depth"]["A"][i][j], d["A"][i, j], rule)
    for i in range(4):
        for j, tname in enumerate(("tau3", "tau5")):
            add("(15)", f"B[{names[i]},{tname}]", ref["depth"]["B"][i][j], d["B"][i, j], "dec4")
    dp = reduced_models(A, B, paper_z_row=True)["depth"]
    num, den = tf(dp["A"], dp["B"], 3, 0)
    _add_tf(add, "(16)", ref["depth"]["tf_z_tau3_num"], ref["depth"]["tf_z_tau3_den"], num, den)
    a3, b3 = d["A"][:3, :3], d["B"][:3, :]
    num, den = tf(a3, b3, 2, 1)
    _add_tf(add, "(18)", ref["depth"]["tf_theta_tau5_num"], ref["depth"]["tf_theta_tau5_den"], num, den)
    return rows


def _add_tf(add, eq, pnum, pden, num, den):
    """Compare printed polynomials (highest power first) with the model's, aligned on the lowest power."""
    num = list(num)
    while len(num) > len(pnum) and abs(num[0]) < 1e-12:
        num.pop(0)
    for k, (pv, mv) in enumerate(zip(pnum, num[-len(pnum):])):
        add(eq, f"num s^{len(pnum) - 1 - k}", pv, mv, "sig4")
    for k, (pv, mv) in enumerate(zip(pden, list(den)[-len(pden):])):
        add(eq, f"den s^{len(pden) - 1 - k}", pv, mv, "sig4")


def format_comparison(rows: list[dict]) -> str:
    """A readable side-by-side table with ok/off marks."""
    rules = {"dec4": "4 decimals", "sig4": "4 sig. digits",
             "physics": "kept -u0 (eq. 15 omits it)"}
    lines = [f"{'eq':<5} {'entry':<18} {'paper':>12} {'model':>16}  {'':4} precision"]
    for r in rows:
        mark = "ok" if r["ok"] else "OFF"
        lines.append(f"{r['eq']:<5} {r['item']:<18} {r['printed']:>12.7g} {r['model']:>16.9g}  {mark:<4} "
                     f"{rules[r['rule']]}")
    n_ok = sum(r["ok"] for r in rows)
    lines.append(f"{n_ok}/{len(rows)} printed numbers reproduced")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- CLI
def _finite_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not finite: {s!r}")
    return v


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.linearize``: print the Jacobians as JSON, or the comparison with the paper."""
    ap = Parser(prog="python -m sitl.linearize",
                 description="Numerical linearization of the SITL plant at nu0 = (u0, 0, 0, 0, 0, 0).")
    ap.add_argument("--u0", type=_finite_float, default=0.8, help="surge speed of the operating point, m/s")
    ap.add_argument("--vehicle", default=None, help="vehicle file (default: the packaged double_hull.toml)")
    ap.add_argument("--compare-paper", action="store_true",
                    help="print every number of eqs. (9)-(18) next to the model's (needs --u0 0.8)")
    args = parse(ap, argv)
    try:
        auv = load_vehicle(args.vehicle)
    except VehicleFileError as e:
        print(f"python -m sitl.linearize: error: {e}", file=sys.stderr)
        return 2
    A, B = linearize(args.u0, auv)
    if args.compare_paper:
        if args.u0 != 0.8:
            print("python -m sitl.linearize: error: --compare-paper needs --u0 0.8 (the paper's operating point)",
                  file=sys.stderr)
            return 2
        rows = compare_paper(A, B)
        print(format_comparison(rows))
        return 0 if all(r["ok"] for r in rows) else 1
    json.dump({"u0": args.u0, "states": list(STATES), "inputs": list(INPUTS),
               "A": A.tolist(), "B": B.tolist()}, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
