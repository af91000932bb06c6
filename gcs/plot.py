"""The paper's Fig. 7 from flight logs: several runs overlaid and labelled.

Layout (as in the paper): top left the vertical plane (north against depth, depth growing downwards), top
right the horizontal plane (east against north, a map), bottom left east over time, bottom right depth
over time. Waypoints are marked and numbered; circles of acceptance are drawn in the horizontal plane and
the depth tolerance (+-1 m, eq. 6) as bars in the vertical plane. Time runs from MISSION_START.
The first run is drawn with a full line, the second dashed, then dotted (the paper: LQR full, PID dashed).
A gap in a log (no position sample for longer than ``gap_threshold_s``: a link lost, a logger that received
nothing) is drawn as a gap, never as a straight line across it.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")      # files only: no display needed (CI, ssh)
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from gcs.summary import Flight, load_flight  # noqa: E402

import numpy as np  # noqa: E402

__all__ = ["plot_flights", "plot_tlogs", "gaps", "gap_threshold_s", "GAP_MIN_S", "GAP_MEDIANS"]

_STYLES = ("-", "--", ":", "-.")
GAP_MIN_S = 1.0        # a spacing of samples above both this and GAP_MEDIANS times the median spacing is a gap
GAP_MEDIANS = 5.0


def gap_threshold_s(t: np.ndarray) -> float:
    """The spacing of samples (vehicle s) above which ``t`` has a gap: GAP_MEDIANS x the median, >= GAP_MIN_S."""
    if len(t) < 2:
        return GAP_MIN_S
    return max(GAP_MIN_S, GAP_MEDIANS * float(np.median(np.diff(t))))


def gaps(t: np.ndarray) -> list[tuple[float, float]]:
    """(last sample before, first sample after) of every gap in the sample times ``t`` (``gap_threshold_s``)."""
    if len(t) < 2:
        return []
    dt = np.diff(t)
    return [(float(t[i]), float(t[i + 1])) for i in np.flatnonzero(dt > gap_threshold_s(t))]


def _broken(t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t`` and the rows of ``p`` with a NaN row inserted in each gap: matplotlib ends the line there."""
    if len(t) < 2:
        return t, p
    at = np.flatnonzero(np.diff(t) > gap_threshold_s(t)) + 1
    if not len(at):
        return t, p
    return np.insert(t, at, np.nan), np.insert(p, at, np.nan, axis=0)


def plot_tlogs(paths, out: str | Path, labels=None, title: str | None = None, mission=None) -> Path:
    flights = [load_flight(p) for p in paths]
    return plot_flights(flights, out, labels=labels, title=title, mission=mission)


def plot_flights(flights: list[Flight], out: str | Path, labels=None, title: str | None = None,
                 mission=None) -> Path:
    """Fig. 7 of ``flights``; waypoints from the first log that holds an upload, or from ``mission`` (a
    gcs.missions.Mission, placed about its own home or the log's HOME_POSITION) when given."""
    if not flights:
        raise ValueError("no flights to plot")
    labels = list(labels) if labels else [f.label for f in flights]
    if len(labels) != len(flights):
        raise ValueError(f"{len(labels)} labels for {len(flights)} logs")
    fig, axs = plt.subplots(2, 2, figsize=(11, 8.5))
    ax_v, ax_h, ax_e, ax_d = axs[0, 0], axs[0, 1], axs[1, 0], axs[1, 1]
    wps = next((f.waypoints for f in flights if f.waypoints), [])
    if mission is not None:
        home = mission.home
        if home is None and not mission.is_local:
            h = next((f.home for f in flights if f.home), None)
            if h is None:
                raise ValueError("a global mission needs a home: the logs hold no HOME_POSITION")
            from gcs.missions import Home
            home = Home(*h)
        wps = [(n, e, d, it.radius_m, it.hold_s) for (n, e, d), it in zip(mission.local_points(home), mission.items)]
    radius_default = next((f.default_radius_m() for f in flights if f.waypoints), 4.8)
    for k, (n, e, d, rad, _hold) in enumerate(wps, start=1):
        r = rad if rad > 0 else radius_default
        ax_h.add_patch(Circle((e, n), r, fill=False, color="0.6", lw=0.8, ls="--"))
        ax_h.plot(e, n, "kx")
        ax_h.annotate(f"WP{k}", (e, n), textcoords="offset points", xytext=(5, 5), fontsize=8)
        ax_v.errorbar(n, d, yerr=1.0, fmt="kx", capsize=3, lw=0.8)
        ax_v.annotate(f"WP{k}", (n, d), textcoords="offset points", xytext=(5, 5), fontsize=8)
        ax_e.axhline(e, color="0.8", lw=0.6, ls=":")
        ax_d.axhline(d, color="0.8", lw=0.6, ls=":")
    for i, (f, label) in enumerate(zip(flights, labels)):
        if not len(f.t):
            continue
        ls = _STYLES[i % len(_STYLES)]
        t0 = f.start_s if f.start_s == f.start_s else f.t[0]
        keep = f.t >= t0
        t, p = _broken(f.t[keep] - t0, f.pos[keep])
        line, = ax_v.plot(p[:, 0], p[:, 2], ls, lw=1.3, label=label)
        c = line.get_color()
        ax_h.plot(p[:, 1], p[:, 0], ls, color=c, lw=1.3, label=label)
        if f.est_pos is not None:      # flown on the filter: pos is the truth, the estimate thin beside it
            q = f.est_pos[keep]
            ax_h.plot(q[:, 1], q[:, 0], ":", color=c, lw=0.8, label=f"{label} (estimate)")
        ax_e.plot(t, p[:, 1], ls, color=c, lw=1.3, label=label)
        ax_d.plot(t, p[:, 2], ls, color=c, lw=1.3, label=label)
        for seq, tr in f.reached:
            if tr == tr and tr >= t0:
                ax_d.axvline(tr - t0, color=c, lw=0.5, ls=ls, alpha=0.5)
    ax_v.set(xlabel="North [m]", ylabel="Down [m]", title="Vertical plane")
    ax_v.invert_yaxis()
    ax_h.set(xlabel="East [m]", ylabel="North [m]", title="Horizontal plane")
    ax_h.set_aspect("equal", adjustable="datalim")
    ax_e.set(xlabel="Time [s]", ylabel="East [m]", title="East")
    ax_d.set(xlabel="Time [s]", ylabel="Down [m]", title="Down")
    ax_d.invert_yaxis()
    for ax in axs.flat:
        ax.grid(True, lw=0.3)
    ax_h.legend(loc="best", fontsize=8)
    fig.suptitle(title or "Waypoint following and station keeping (cf. Fig. 7)")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
