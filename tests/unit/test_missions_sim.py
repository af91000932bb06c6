"""``auv-sim``'s choices before it starts anything: the pace and the CPU of the plant and the autopilot."""
from __future__ import annotations

import pytest

from gcs import sim


def _args(*argv: str):
    a = sim.build_parser().parse_args(list(argv))
    sim._validate(a)
    return a


def _pace(*argv: str) -> tuple[list, list]:
    a = _args(*argv)
    return sim.vehicle_args(a, None if a.no_mission else sim.RunSpec("pid", "pid", []), 40000,
                            "udpout:127.0.0.1:14550", None)


def _opt(args: list, name: str):
    return args[args.index(name) + 1] if name in args else None


def test_no_mission_runs_lockstep_at_real_time_pace_by_default():
    sitl, fw = _pace("--no-mission")
    assert float(_opt(sitl, "--speedup")) == 1.0 and "--realtime" not in sitl + fw


def test_a_mission_runs_lockstep_as_fast_as_possible_by_default():
    sitl, _fw = _pace()
    assert float(_opt(sitl, "--speedup")) == 0.0


@pytest.mark.parametrize("argv, speedup", [(("--no-mission", "--speedup", "0"), 0.0),
                                           (("--no-mission", "--speedup", "4"), 4.0),
                                           (("--speedup", "1"), 1.0)])
def test_an_explicit_speedup_wins(argv, speedup):
    sitl, _fw = _pace(*argv)
    assert float(_opt(sitl, "--speedup")) == speedup


def test_an_explicit_realtime_wins():
    sitl, fw = _pace("--no-mission", "--realtime")
    assert "--realtime" in sitl and "--realtime" in fw and "--speedup" not in sitl
