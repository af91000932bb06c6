"""A campaign's results: ``runs.csv``, ``summary.json``, the printed table and the plots, from the batch files.

- ``rows_sorted(batches, spec)``: every run's row, sorted by run index, then label (the spec's order).
- ``write_csv(rows, path, columns)``: the public columns first (``run, controller, seed, success, reason,
  mission_time_s, cross_track_rms_m, depth_rms_m, energy_j``), then the other metrics, then one column per
  sampled quantity; numbers as Python's shortest round-trip text, so equal figures give equal bytes.
- ``summarize_campaign(rows, spec) -> dict``: per label (controller, or ``<controller>_<group>``) the run count,
  success rate with its 95 % Wilson interval, p50/p95 of each metric (over the runs that have it); the paired
  PID-LQR comparison per group (pairs where both succeeded: share of pairs where LQR is faster, mean
  difference PID - LQR with its 95 % t interval); the beta effect when a group sets ``ALLOC_BETA`` = 0 (paired
  overshoot difference); success against the largest perturbation (``report.x``, in bins) with the speed at
  which each label's success first drops below 95 %; and which of the paper's conclusions hold.
- ``plot_all(rows, tracks, spec, out)``: ``mission_time_ecdf.png``, ``success_vs_<x>.png``, ``tracks.png``.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from gcs.campaign.runner import METRICS

__all__ = ["rows_sorted", "write_csv", "summarize_campaign", "table", "plot_all", "wilson", "PUBLIC_COLUMNS"]

PUBLIC_COLUMNS = ("run", "controller", "seed", "success", "reason", "mission_time_s", "cross_track_rms_m",
                  "depth_rms_m", "energy_j")
_REPORTED = ("mission_time_s", "cross_track_rms_m", "depth_rms_m", "energy_j", "overshoot_m", "max_abs_pitch_deg",
             "saturated_share")
SUCCESS_FLOOR = 0.95


def wilson(k: int, n: int, z: float = 1.959963984540054) -> list:
    """95 % Wilson score interval of k successes in n trials, [low, high]."""
    if n == 0:
        return [None, None]
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [round(max(0.0, c - h), 4), round(min(1.0, c + h), 4)]


def rows_sorted(batches: dict, spec) -> list[dict]:
    order = {lab: i for i, (lab, _c, _p) in enumerate(spec.labels())}
    rows = [r for b in batches.values() for r in b["rows"]]
    rows.sort(key=lambda r: (r["run"], order.get(r["label"], 99)))
    return rows


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if v != v:
            return ""
        return repr(v)
    return str(v)


def write_csv(rows: list[dict], path: Path, sampled: list[str]) -> None:
    extra = [m for m in METRICS if m not in PUBLIC_COLUMNS]
    cols = list(PUBLIC_COLUMNS) + extra + ["group", "label", "mission"] + [c for c in sampled if c != "mission"]
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(buf.getvalue())
    tmp.replace(path)


def _pct(vals: list[float]) -> dict:
    if not vals:
        return {"p50": None, "p95": None}
    a = np.asarray(vals, float)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p95": round(float(np.percentile(a, 95)), 3)}


def _mean_ci(d: list[float]) -> dict:
    n = len(d)
    if n == 0:
        return {"n": 0, "mean": None, "ci95": [None, None]}
    a = np.asarray(d, float)
    m = float(a.mean())
    if n < 2:
        return {"n": n, "mean": round(m, 3), "ci95": [None, None]}
    h = float(stats.t.ppf(0.975, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return {"n": n, "mean": round(m, 3), "ci95": [round(m - h, 3), round(m + h, 3)]}


def _x_value(r: dict, x: str):
    v = r.get(x)
    return None if v in (None, "") else float(v)


def summarize_campaign(rows: list[dict], spec) -> dict:
    labels = [lab for lab, _c, _p in spec.labels()]
    by = {lab: [r for r in rows if r.get("label") == lab] for lab in labels}
    out: dict = {"campaign": spec.name, "spec": spec.path, "runs_per_label": spec.runs, "seed": spec.seed,
                 "controllers": {}}
    for lab in labels:
        rs = by[lab]
        k = sum(int(r["success"]) for r in rs)
        entry = {"runs": len(rs), "successes": k, "success_rate": round(k / len(rs), 4) if rs else None,
                 "success_ci95": wilson(k, len(rs))}
        for m in _REPORTED:
            entry[m] = _pct([float(r[m]) for r in rs if r.get(m) not in (None, "") and int(r["success"])])
        reasons: dict = {}
        for r in rs:
            if not int(r["success"]):
                key = str(r["reason"]).split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
        entry["failures"] = dict(sorted(reasons.items()))
        if spec.sensors is not None:    # flown with sensors: the navigation error over every run that has one
            nav = {m[4:]: _pct([float(r[m]) for r in rs if r.get(m) not in (None, "")])
                   for m in ("nav_horizontal_rms_m", "nav_horizontal_max_m", "nav_depth_rms_m", "nav_depth_max_m")}
            nav["failsafe_runs"] = sum(1 for r in rs if r.get("nav_failsafe") not in (None, "", 0, "0"))
            entry["navigation"] = nav
        out["controllers"][lab] = entry
    # paired comparison per group: run k of PID against run k of LQR (the same world)
    comp = {}
    if set(spec.controllers) == {"pid", "lqr"}:
        for gi, (g, _p) in enumerate(spec.groups):
            lp, ll = ("pid", "lqr") if gi == 0 else (f"pid_{g}", f"lqr_{g}")
            pid = {r["run"]: r for r in by[lp]}
            lqr = {r["run"]: r for r in by[ll]}
            d = [float(pid[k]["mission_time_s"]) - float(lqr[k]["mission_time_s"]) for k in sorted(pid)
                 if k in lqr and int(pid[k]["success"]) and int(lqr[k]["success"])]
            comp[g] = {"pairs": len(d), "lqr_faster_share": round(sum(x > 0 for x in d) / len(d), 4) if d else None,
                       "pid_minus_lqr_mission_time_s": _mean_ci(d)}
    out["pid_vs_lqr"] = comp
    # the beta effect: a group with ALLOC_BETA = 0 against the first group, per controller
    beta = {}
    base_g = spec.groups[0][0]
    for gi, (g, p) in enumerate(spec.groups):
        if gi == 0 or p.get("ALLOC_BETA") != 0.0:
            continue
        for c in spec.controllers:
            on = {r["run"]: r for r in by[c]}
            off = {r["run"]: r for r in by[f"{c}_{g}"]}
            d = [float(off[k]["overshoot_m"]) - float(on[k]["overshoot_m"]) for k in sorted(on)
                 if k in off and on[k].get("overshoot_m") not in (None, "") and off[k].get("overshoot_m") not in (None, "")
                 and int(on[k]["success"]) and int(off[k]["success"])]
            beta[c] = {"vs_group": g, "base_group": base_g, "pairs": len(d),
                       "beta_smaller_share": round(sum(x > 0 for x in d) / len(d), 4) if d else None,
                       "beta0_minus_beta_overshoot_m": _mean_ci(d)}
    out["beta_effect"] = beta
    # success against the largest perturbation
    x = spec.report_x
    if x:
        vals = [v for v in (_x_value(r, x) for r in rows) if v is not None]
        if vals:
            lo, hi = min(vals), max(vals)
            edges = np.linspace(lo, hi, 7) if hi > lo else np.array([lo, lo + 1.0])
            per = {}
            for lab in labels:
                bins = []
                first_below = None
                for i in range(len(edges) - 1):
                    a, b = float(edges[i]), float(edges[i + 1])
                    sel = [r for r in by[lab] if (v := _x_value(r, x)) is not None and
                           (a <= v < b or (i == len(edges) - 2 and v == b))]
                    k = sum(int(r["success"]) for r in sel)
                    rate = k / len(sel) if sel else None
                    bins.append({"from": round(a, 4), "to": round(b, 4), "runs": len(sel),
                                 "success_rate": None if rate is None else round(rate, 4),
                                 "success_ci95": wilson(k, len(sel))})
                    if rate is not None and rate < SUCCESS_FLOOR and first_below is None:
                        first_below = round(a, 4)
                per[lab] = {"bins": bins, "success_below_95_from": first_below}
            out["success_vs"] = {"x": x, "labels": per}
    out["conclusions"] = _conclusions(out)
    return out


def _conclusions(s: dict) -> dict:
    c = {}
    for g, comp in s["pid_vs_lqr"].items():
        mc = comp["pid_minus_lqr_mission_time_s"]
        lo = mc["ci95"][0]
        c[f"lqr_faster_than_pid_{g}"] = bool(lo is not None and lo > 0)
    for ctl, be in s["beta_effect"].items():
        lo = be["beta0_minus_beta_overshoot_m"]["ci95"][0]
        c[f"{ctl}_beta_reduces_overshoot"] = bool(lo is not None and lo > 0)
    for lab, e in s["controllers"].items():
        c[f"{lab}_success_at_least_95"] = bool(e["success_ci95"][0] is not None and e["success_rate"] >= SUCCESS_FLOOR)
    return c


def _f(v, nd=2) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def table(s: dict) -> str:
    hdr = (f"{'label':<12} {'runs':>5} {'success':>8} {'95% CI':>15} {'time p50':>9} {'time p95':>9} "
           f"{'xtrack p50':>10} {'depth p50':>9} {'overshoot p50':>13} {'|thrust|dt p50':>14}")
    lines = [hdr, "-" * len(hdr)]
    for lab, e in s["controllers"].items():
        ci = e["success_ci95"]
        lines.append(f"{lab:<12} {e['runs']:>5} {_f(e['success_rate'] * 100 if e['success_rate'] is not None else None, 1):>7}% "
                     f"{'[' + _f(ci[0] * 100 if ci[0] is not None else None, 1) + ', ' + _f(ci[1] * 100 if ci[1] is not None else None, 1) + ']':>15} "
                     f"{_f(e['mission_time_s']['p50'], 1):>9} {_f(e['mission_time_s']['p95'], 1):>9} "
                     f"{_f(e['cross_track_rms_m']['p50']):>10} {_f(e['depth_rms_m']['p50']):>9} "
                     f"{_f(e['overshoot_m']['p50']):>13} {_f(e['energy_j']['p50'], 0):>14}")
    for g, comp in s["pid_vs_lqr"].items():
        mc = comp["pid_minus_lqr_mission_time_s"]
        lines.append(f"PID - LQR mission time ({g}): mean {_f(mc['mean'])} s, 95% CI [{_f(mc['ci95'][0])}, "
                     f"{_f(mc['ci95'][1])}] over {comp['pairs']} pairs; LQR faster in "
                     f"{_f(comp['lqr_faster_share'] * 100 if comp['lqr_faster_share'] is not None else None, 1)}%")
    for ctl, be in s["beta_effect"].items():
        mc = be["beta0_minus_beta_overshoot_m"]
        lines.append(f"{ctl.upper()} overshoot beta=0 minus beta: mean {_f(mc['mean'], 3)} m, 95% CI "
                     f"[{_f(mc['ci95'][0], 3)}, {_f(mc['ci95'][1], 3)}] over {be['pairs']} pairs")
    sv = s.get("success_vs")
    if sv:
        for lab, e in sv["labels"].items():
            lines.append(f"{lab}: success below 95 % from {sv['x']} = "
                         f"{'-' if e['success_below_95_from'] is None else e['success_below_95_from']}")
    for k, v in s["conclusions"].items():
        lines.append(f"{k}: {'yes' if v else 'NO'}")
    return "\n".join(lines)


def plot_all(rows: list[dict], tracks: list[dict], spec, out: Path, summary: dict) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    paths = []
    labels = [lab for lab, _c, _p in spec.labels()]
    # mission-time ECDF
    fig, ax = plt.subplots(figsize=(7, 4.5))
    first = spec.mission_files[0][0]
    which = first if any(r.get("mission") == first for r in rows) else None     # one mission: comparable times
    for lab in labels:
        t = np.sort([float(r["mission_time_s"]) for r in rows if r.get("label") == lab and int(r["success"])
                     and (which is None or r.get("mission") == which) and r.get("mission_time_s") not in (None, "")])
        if len(t):
            ax.step(t, np.arange(1, len(t) + 1) / len(t), where="post", label=f"{lab} ({len(t)} runs)")
    ax.set_xlabel(f"mission time, {which or 'every mission'}, successful runs (s)")
    ax.set_ylabel("fraction of runs")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    ax.set_title(f"{spec.name}: mission-time ECDF")
    p = out / "mission_time_ecdf.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    # success against the largest perturbation
    sv = summary.get("success_vs")
    if sv:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for i, lab in enumerate(labels):
            bins = sv["labels"][lab]["bins"]
            xs = [(b["from"] + b["to"]) / 2 + (i - len(labels) / 2) * 0.002 for b in bins if b["runs"]]
            ys = [b["success_rate"] for b in bins if b["runs"]]
            lo = [b["success_rate"] - b["success_ci95"][0] for b in bins if b["runs"]]
            hi = [b["success_ci95"][1] - b["success_rate"] for b in bins if b["runs"]]
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=lab)
        ax.axhline(SUCCESS_FLOOR, color="grey", ls="--", lw=1)
        ax.set_xlabel(sv["x"])
        ax.set_ylabel("success rate (95 % Wilson interval)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
        p = out / f"success_vs_{sv['x'].replace('.', '_')}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    # all tracks of the first mission file over its waypoints (plan and depth)
    name, mission = spec.mission_files[0]
    wps = np.asarray(mission.local_points(), float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    colours = {lab: f"C{i}" for i, lab in enumerate(labels)}
    ends = []
    for tr in tracks:
        if tr["mission"] != name or not tr["xyz"]:
            continue
        xyz = np.asarray(tr["xyz"], float)
        c = colours.get(tr["label"], "k")
        a1.plot(xyz[:, 1], xyz[:, 0], color=c, lw=0.4, alpha=0.35)
        a2.plot(np.arange(len(xyz)) * 0.02 * 25, xyz[:, 2], color=c, lw=0.4, alpha=0.35)
        if not tr["success"]:
            ends.append(xyz[-1])
    a1.plot(wps[:, 1], wps[:, 0], "ks--", ms=6, lw=1, label="waypoints")
    for lab in labels:
        a1.plot([], [], color=colours[lab], label=lab)
    if ends:
        e = np.asarray(ends)
        a1.plot(e[:, 1], e[:, 0], "kx", ms=3, alpha=0.6, label="end of a failed run")
    a1.set_xlabel("east (m)")
    a1.set_ylabel("north (m)")
    a1.set_aspect("equal", adjustable="datalim")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    a1.set_title(f"{name}: every run's track (plan)")
    for z in wps[:, 2]:
        a2.axhline(z, color="k", ls=":", lw=0.8)
    a2.invert_yaxis()
    a2.set_xlabel("time (s)")
    a2.set_ylabel("depth (m)")
    a2.grid(alpha=0.3)
    a2.set_title("depth (waypoint depths dotted)")
    p = out / "tracks.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def write_summary(s: dict, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(s, indent=2) + "\n")
    tmp.replace(path)
