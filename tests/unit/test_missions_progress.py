"""The live progress of a mission run: a bar rewritten in place on a TTY, plain rate-limited lines otherwise."""
from __future__ import annotations

import io

from gcs.run import Progress


def _update(p: Progress, t_s: float, frac: float = 0.5) -> None:
    p.update(t_s, 2, 4, 12.5, 9.8, 0.74, (10.0, 11.0, -20.0, 30.5), "AUTO", frac)


def test_tty_draws_a_bar_in_place_and_events_on_their_own_line():
    buf = io.StringIO()
    p = Progress(buf, tty=True)
    _update(p, 1.0, frac=0.5)
    assert buf.getvalue().startswith("\r\x1b[K[##########----------] t=    1.0s wp 2/4 dist   12.5 m")
    assert "depth   9.8 m speed 0.74 m/s thrust [ +10.0  +11.0  -20.0  +30.5] N AUTO" in buf.getvalue()
    assert "\n" not in buf.getvalue()
    p.event("waypoint 2/4 reached")
    assert buf.getvalue().endswith("\r\x1b[Kwaypoint 2/4 reached\n")     # the bar is cleared first
    p.close()


def test_plain_lines_every_period_of_vehicle_time():
    buf = io.StringIO()
    p = Progress(buf, tty=False, line_period_s=10.0)
    for k in range(251):                  # 25 s of vehicle time at 10 Hz
        _update(p, k * 0.1)
    lines = buf.getvalue().splitlines()
    assert [ln.split("s")[0] for ln in lines] == ["t=    0.0", "t=   10.0", "t=   20.0"]
    assert "\r" not in buf.getvalue() and "[#" not in buf.getvalue()
    p.event("mission complete")
    assert buf.getvalue().endswith("mission complete\n")


def test_quiet_writes_nothing():
    buf = io.StringIO()
    p = Progress(buf, quiet=True)
    _update(p, 0.0)
    p.event("x")
    p.close()
    assert buf.getvalue() == ""
