"""Derivation of the vehicle parameters from the paper's printed linear models (re-run it to re-derive them).

- step 1, ``solve_surge/solve_heading/solve_depth``: unrounded reduced blocks (A entries, M^-1 entries, the
  pitch restoring stiffness) that round to every printed digit of eqs. (9), (11), (12), (15), (16), (18),
  chosen as far from every rounding edge as the printed digits allow (minimax, docs/model.md)
- step 2, ``to_parameters``: physical parameters (added mass, damping at u0, centre of buoyancy) from those
  blocks plus the documented assumptions in ``Assumptions`` (mass, inertias, size, damping at rest, ...)
- step 3, ``check``: the numerical Jacobian of the full nonlinear model (``sitl.linearize``) against the paper
- ``python -m sitl.identify [--write [PATH]] [--check]``

Linearized about nu0 = (u0, 0, 0, 0, 0, 0) the model of ``sitl.vehicle`` gives, with [p1; p2] = M nu,
A_nu = -M^-1 N where N = d(C(nu) nu + D(nu) nu)/d nu (paper eq. 8):

    sway-yaw   N = [[-(Y_v + Y_uv u0),            u0 m11 - Y_ur u0            ],
                    [ u0 (m22 - m11) - N_uv u0,   u0 m26 - (N_r + N_ur u0)    ]]
    heave-pitch N = [[-(Z_w + Z_uw u0),           -u0 m11 - Z_uq u0           ],
                    [ u0 (m11 - m33) - M_uw u0,   -u0 m35 - (M_q + M_uq u0)   ]]
    surge      N = -(X_u + 2 X_uu u0)
    pitch restoring  A[w, theta] = -Minv[w, q] k,  A[q, theta] = -Minv[q, q] k,  k = -z_b B

so M^-1 (from B and the TF numerators) and A fix M and N, and N splits into the damping derivatives once the
at-rest parts are chosen.
"""
from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sitl import paper, vehicle_file
from sitl.linearize import compare_paper, format_comparison, linearize, tf
from sitl.vehicle import DoubleHullAuv

from auv_common.cli import Parser, parse

__all__ = ["Assumptions", "solve_surge", "solve_heading", "solve_depth", "to_parameters", "derive", "check",
           "main"]


@dataclass(frozen=True)
class Assumptions:
    """What the paper does not fix: chosen for a plausible ~2.4 m double-hull vehicle (docs/model.md)."""
    length_m: float = 2.4            # overall length (two hulls side by side)
    hull_height_m: float = 0.45      # vertical extent of the displacing hulls (~0.34 m hulls + top fairing)
    hull_y_m: float = 0.30           # hull axes at y = +-0.30 m
    station_x_m: float = 0.65        # +-L_hull/sqrt(12) for 2.25 m hulls: the waterplane's second moment
    arm_horizontal_m: float = 0.30   # hull axes at y = +-0.30 m; the horizontal thrusters sit on them
    arm_vertical_m: float = 0.80     # vertical thrusters 0.8 m fore and aft of the CG
    m: float = 420.0                 # kg
    Ix: float = 45.0                 # kg m^2, radius of gyration 0.33 m (hulls at +-0.3 m)
    Iy: float = 150.0                # kg m^2, radius of gyration 0.60 m (2.4 m long)
    Iz: float = 190.0                # kg m^2, radius of gyration 0.67 m
    m22: float = 780.0               # kg, sway mass incl. added mass (not fixed by the paper: no tau2 input)
    K_pdot: float = -40.0            # kg m^2, roll added inertia (heave added mass of each hull x 0.3^2)
    rho: float = 1025.0              # kg/m^3
    g: float = 9.81                  # m/s^2
    residual_buoyancy_n: float = 20.0  # B - W, N (positively buoyant: floats up when idle)
    x_b: float = 0.0                 # CB straight above the CG
    y_b: float = 0.0
    # linear damping at rest (the part the linearization at u0 does not separate from the lift terms)
    X_u: float = -5.0
    Y_v: float = -40.0
    Z_w: float = -60.0
    K_p: float = -40.0
    M_q: float = -60.0
    N_r: float = -20.0
    # quadratic (cross-flow) drag, 0.5 rho Cd A with Cd ~ 1 on the projected areas; no effect at nu0
    Y_vv: float = -400.0
    Z_ww: float = -800.0
    K_pp: float = -30.0
    M_qq: float = -300.0
    N_rr: float = -150.0
    thrust_max_n: float = 120.0      # paper, "Simulation Results"
    thrust_min_n: float = -85.0
    time_constant_s: float = 0.0     # "Thruster dynamics were not considered"


# ---------------------------------------------------------------------------- step 1: reduced blocks
def _half_ulp_sig(v: float, digits: int) -> float:
    e = np.floor(np.log10(abs(v)))
    return 0.5 * 10.0 ** (e - digits + 1)


def _minimax(residuals, x0, hard=(), hard_limit=0.95):
    """Minimize max |r_i| over the soft residuals, with |r_j| <= hard_limit on the hard ones (SLSQP)."""
    from scipy.optimize import minimize
    x0 = np.asarray(x0, dtype=float)
    scale = np.abs(x0)
    soft = [i for i in range(len(residuals(x0))) if i not in hard]
    hard = list(hard)

    def r(z):
        return residuals(z[:-1] * scale)

    cons = [{"type": "ineq", "fun": lambda z: z[-1] - r(z)[soft]},
            {"type": "ineq", "fun": lambda z: z[-1] + r(z)[soft]}]
    if hard:
        cons.append({"type": "ineq", "fun": lambda z: hard_limit - np.abs(r(z)[hard])})
    z0 = np.r_[np.ones(len(x0)), 3.0]
    res = minimize(lambda z: z[-1], z0, constraints=cons, method="SLSQP",
                   options={"ftol": 1e-15, "maxiter": 2000})
    x = res.x[:-1] * scale
    return x, float(np.max(np.abs(residuals(x)[soft])))


def solve_surge(ref: dict) -> dict:
    """Eq. (9): u/tau1 = b/(s + a) -> Minv[u,u] = b, A[u,u] = -a (both at their printed values)."""
    return {"A_uu": -float(ref["surge"]["tf_den"][1]), "Minv_uu": float(ref["surge"]["tf_num"][0])}


def _heading_model(x):
    a11, a12, a21, a22, b1, b2 = x
    A = np.array([[a11, a12, 0.0], [a21, a22, 0.0], [0.0, 1.0, 0.0]])
    B = np.array([[b1], [b2], [0.0]])
    return A, B


def solve_heading(ref: dict) -> dict:
    """Eqs. (11), (12): [v, r] block of A and Minv[v,r], Minv[r,r] (6 unknowns, 4 TF equations + rounding)."""
    h = ref["heading"]
    pa = [h["A"][0][0], h["A"][0][1], h["A"][1][0], h["A"][1][1]]
    pb = [h["B"][0][0], h["B"][1][0]]
    pn, pd = h["tf_psi_tau6_num"], h["tf_psi_tau6_den"]

    def residuals(x):
        A, B = _heading_model(x)
        num, den = tf(A, B, 2, 0)
        r = [(x[i] - pa[i]) / 5e-5 for i in range(4)]
        r += [(x[4 + i] - pb[i]) / 5e-5 for i in range(2)]
        r += [(num[-2] - pn[0]) / _half_ulp_sig(pn[0], 4), (num[-1] - pn[1]) / _half_ulp_sig(pn[1], 4)]
        r += [(den[1] - pd[1]) / _half_ulp_sig(pd[1], 4), (den[2] - pd[2]) / _half_ulp_sig(pd[2], 4)]
        return np.array(r)

    # start: printed A, then B from the TF numerator (b2 = num s^1, num s^0 = a21 b1 - a11 b2)
    b2 = pn[0]
    b1 = (pn[1] + pa[0] * b2) / pa[2]
    x, margin = _minimax(residuals, pa + [b1, b2], hard=(4, 5))
    return {"A": np.array([[x[0], x[1]], [x[2], x[3]]]), "Minv_vr": x[4], "Minv_rr": x[5], "margin": margin}


def _depth_model(x):
    a11, a12, a21, a22, k, b11, b12, b22 = x
    A = np.array([[a11, a12, -b12 * k, 0.0], [a21, a22, -b22 * k, 0.0], [0.0, 1.0, 0.0, 0.0],
                  [1.0, 0.0, 0.0, 0.0]])
    B = np.array([[b11, b12], [b12, b22], [0.0, 0.0], [0.0, 0.0]])
    return A, B


def solve_depth(ref: dict) -> dict:
    """Eqs. (15), (16), (18): [w, q] block, restoring stiffness k, Minv [w, q] block (8 unknowns, 8 TF equations).

    Eq. (16) is z/tau3 with z_dot = w (the printed z row); the theta column is -Minv k (restoring).
    """
    d = ref["depth"]
    pa = [d["A"][0][0], d["A"][0][1], d["A"][1][0], d["A"][1][1], d["A"][0][2], d["A"][1][2]]
    pb = [d["B"][0][0], d["B"][0][1], d["B"][1][0], d["B"][1][1]]
    pz, pdz = d["tf_z_tau3_num"], d["tf_z_tau3_den"]
    pt, pdt = d["tf_theta_tau5_num"], d["tf_theta_tau5_den"]

    def residuals(x):
        A, B = _depth_model(x)
        r = [(A[0, 0] - pa[0]) / 5e-5, (A[0, 1] - pa[1]) / 5e-5, (A[1, 0] - pa[2]) / 5e-5,
             (A[1, 1] - pa[3]) / 5e-5, (A[0, 2] - pa[4]) / 5e-5, (A[1, 2] - pa[5]) / 5e-5]
        r += [(B[0, 0] - pb[0]) / 5e-5, (B[0, 1] - pb[1]) / 5e-5, (B[1, 0] - pb[2]) / 5e-5, (B[1, 1] - pb[3]) / 5e-5]
        num, den = tf(A, B, 3, 0)
        r += [(num[-3 + i] - pz[i]) / _half_ulp_sig(pz[i], 4) for i in range(3)]
        r += [(den[1 + i] - pdz[1 + i]) / _half_ulp_sig(pdz[1 + i], 4) for i in range(3)]
        num, den = tf(A[:3, :3], B[:3, :], 2, 1)
        r += [(num[-2 + i] - pt[i]) / _half_ulp_sig(pt[i], 4) for i in range(2)]
        r += [(den[1 + i] - pdt[1 + i]) / _half_ulp_sig(pdt[1 + i], 4) for i in range(3)]
        return np.array(r)

    x0 = [pa[0], pa[1], pa[2], pa[3], -pa[5] / pt[0], pz[0], pb[1], pt[0]]
    x, margin = _minimax(residuals, x0, hard=(6, 7, 8, 9))
    return {"A": np.array([[x[0], x[1]], [x[2], x[3]]]), "k": x[4], "Minv": np.array([[x[5], x[6]], [x[6], x[7]]]),
            "margin": margin}


# ---------------------------------------------------------------------------- step 2: physical parameters
def to_parameters(surge: dict, heading: dict, depth: dict, u0: float, asm: Assumptions = Assumptions()) -> dict:
    """Physical parameters (vehicle-file entries) from the reduced blocks and the assumptions."""
    p: dict[str, float] = {}
    a = asdict(asm)
    for name in ("length_m", "hull_height_m", "hull_y_m", "station_x_m", "arm_horizontal_m", "arm_vertical_m", "m", "Ix", "Iy", "Iz",
                 "K_pdot", "rho", "g", "x_b", "y_b", "X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r", "Y_vv", "Z_ww",
                 "K_pp", "M_qq", "N_rr", "thrust_max_n", "thrust_min_n", "time_constant_s"):
        p[name] = float(a[name])
    m = asm.m
    # surge: Minv_uu = 1/(m - X_udot); A_uu = -(-(X_u + 2 X_uu u0)) / m11
    m11 = 1.0 / surge["Minv_uu"]
    p["X_udot"] = m - m11
    p["X_uu"] = (surge["A_uu"] * m11 - asm.X_u) / (2.0 * abs(u0))
    # sway-yaw: Minv block [[pvv, pvr], [pvr, prr]] with pvv from the chosen m22
    pvr, prr = heading["Minv_vr"], heading["Minv_rr"]
    pvv = 1.0 / asm.m22 + pvr * pvr / prr
    mh = np.linalg.inv(np.array([[pvv, pvr], [pvr, prr]]))
    m22, m26, m66 = mh[0, 0], mh[0, 1], mh[1, 1]
    p["Y_vdot"] = m - m22
    p["Y_rdot"] = -m26
    p["N_rdot"] = asm.Iz - m66
    nh = -mh @ heading["A"]
    p["Y_uv"] = -(nh[0, 0] + asm.Y_v) / abs(u0)
    p["Y_ur"] = (u0 * m11 - nh[0, 1]) / u0
    p["N_uv"] = (u0 * (m22 - m11) - nh[1, 0]) / u0
    p["N_ur"] = (u0 * m26 - nh[1, 1] - asm.N_r) / u0
    # heave-pitch
    md = np.linalg.inv(depth["Minv"])
    m33, m35, m55 = md[0, 0], md[0, 1], md[1, 1]
    p["Z_wdot"] = m - m33
    p["Z_qdot"] = -m35
    p["M_qdot"] = asm.Iy - m55
    nd = -md @ depth["A"]
    p["Z_uw"] = -(nd[0, 0] + asm.Z_w) / abs(u0)
    p["Z_uq"] = -(nd[0, 1] + u0 * m11) / u0
    p["M_uw"] = (u0 * (m11 - m33) - nd[1, 0]) / u0
    p["M_uq"] = (-u0 * m35 - nd[1, 1] - asm.M_q) / u0
    # hydrostatics: B = W + residual; k = -z_b B
    w = m * asm.g
    b = w + asm.residual_buoyancy_n
    p["volume"] = b / (asm.rho * asm.g)
    p["z_b"] = -depth["k"] / b
    return {n: p[n] for n in vehicle_file.NAMES}


_DERIVED = ("X_udot", "X_uu", "Y_vdot", "Y_rdot", "N_rdot", "Y_uv", "Y_ur", "N_uv", "N_ur", "Z_wdot", "Z_qdot",
            "M_qdot", "Z_uw", "Z_uq", "M_uw", "M_uq", "volume", "z_b")


def _round_sig(v: float, digits: int) -> float:
    return 0.0 if v == 0.0 else float(f"{v:.{digits}g}")


def derive(asm: Assumptions = Assumptions(), digits: int = 6, ref: dict | None = None) -> tuple[dict, dict]:
    """The full derivation: returns (parameters rounded to ``digits`` significant digits, solver report)."""
    ref = paper.load() if ref is None else ref
    u0 = float(ref["operating_point"]["nu0"][0])
    s, h, d = solve_surge(ref), solve_heading(ref), solve_depth(ref)
    p = to_parameters(s, h, d, u0, asm)
    p = {n: (_round_sig(v, digits) if n in _DERIVED else v) for n, v in p.items()}
    return p, {"surge": s, "heading": h, "depth": d, "u0": u0}


def check(params: dict) -> list[dict]:
    """Compare the nonlinear model built from ``params`` with every printed number (``compare_paper`` rows)."""
    A, B = linearize(0.8, DoubleHullAuv(params, source="identify"))
    return compare_paper(A, B)


HEADER = """Double-hull AUV for the SITL plant (sitl/vehicle.py). Every entry: value, [unit], meaning.
Generated by `python -m sitl.identify --write`: the derived entries reproduce the linear models printed in
Mendes et al. (ICEUBI 2017), eqs. (9), (11), (12), (15), (16), (18); the others are documented assumptions
(docs/model.md). Body frame: origin at the CG, x forward, y starboard, z down; SNAME derivative names, the
hydrodynamic terms are forces on the vehicle (X = X_u u + X_uu |u| u + ...)."""

NOTES = {
    "X_udot": "from eq. (9)", "X_uu": "from eq. (9)", "Y_vdot": "chosen m22 = m - Y_vdot",
    "Y_rdot": "from eqs. (11), (12)", "N_rdot": "from eqs. (11), (12)", "Y_uv": "from eq. (11)",
    "Y_ur": "from eq. (11)", "N_uv": "from eq. (11)", "N_ur": "from eq. (11)",
    "Z_wdot": "from eqs. (15), (16), (18)", "Z_qdot": "from eqs. (15), (16), (18)",
    "M_qdot": "from eqs. (15), (16), (18)", "Z_uw": "from eq. (15)", "Z_uq": "from eq. (15)",
    "M_uw": "from eq. (15)", "M_uq": "from eq. (15)", "z_b": "from eq. (15) theta column",
    "volume": "20 N residual buoyancy",
}


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.identify``: derive, print the check table, optionally write the vehicle file."""
    ap = Parser(prog="python -m sitl.identify",
                 description="Derive the vehicle parameters from the paper's linear models.")
    ap.add_argument("--write", nargs="?", const=str(vehicle_file.default_path()), default=None, metavar="PATH",
                    help="write the vehicle file (default: the packaged sitl/vehicles/double_hull.toml)")
    ap.add_argument("--check", action="store_true",
                    help="check the packaged vehicle file instead (exit 1 if a printed number is off)")
    ap.add_argument("--digits", type=int, default=6, choices=range(4, 17), metavar="{4..16}",
                    help="significant digits of the derived entries (default 6)")
    args = parse(ap, argv)
    if args.check:
        rows = check(vehicle_file.read())
        print(format_comparison(rows))
        return 0 if all(r["ok"] for r in rows) else 1
    params, rep = derive(digits=args.digits)
    print(f"heading: rounding margin used {rep['heading']['margin']:.3f} of a half unit of the last printed digit")
    print(f"depth:   rounding margin used {rep['depth']['margin']:.3f} of a half unit of the last printed digit")
    rows = check(params)
    print(format_comparison(rows))
    ok = all(r["ok"] for r in rows)
    if args.write:
        if not ok:
            print("python -m sitl.identify: not writing: the derived set does not reproduce the paper", file=sys.stderr)
            return 1
        try:
            Path(args.write).write_text(vehicle_file.dumps(params, HEADER, NOTES), encoding="utf-8")
        except OSError as e:
            print(f"python -m sitl.identify: error: cannot write {args.write}: {e.strerror or e}", file=sys.stderr)
            return 2
        print(f"wrote {args.write}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
