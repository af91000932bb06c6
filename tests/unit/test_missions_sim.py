"""``auv-sim``'s choices before it starts anything: the pace and the CPU of the plant and the autopilot
(``auv_common.cpu``, shared with the loop benchmark)."""
from __future__ import annotations

import time

import pytest

from auv_common.cpu import allowed_cpus, idle_ticks, idlest_of
from gcs import sim
from tests.conftest import PYTHON, wait_until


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


STAT = """cpu  5000 10 2000 90000 300 0 50 0 0 0
cpu0 2500 5 1000 45000 100 0 25 0 0 0
cpu1 2500 5 1000 45000 200 0 25 0 0 0
intr 123456 0 0
ctxt 987654
"""


def test_idle_ticks_are_idle_plus_iowait_per_cpu_without_the_total_line():
    assert idle_ticks(STAT) == {0: 45100, 1: 45200}
    assert idle_ticks("") == {}


def test_the_idlest_of_the_allowed_cpus_is_the_one_whose_idle_counter_grew_most():
    before = {0: 100, 1: 100, 2: 100}
    after = {0: 190, 1: 110, 2: 200}
    assert idlest_of([0, 1, 2], before, after) == 2
    assert idlest_of([0, 1], before, after) == 0                 # CPU 2 is not allowed
    assert idlest_of([0, 1], before, {0: 150, 1: 150}) == 0      # a tie: the lowest
    assert idlest_of([3, 5], before, after) == 3                 # unknown to /proc/stat: the first allowed
    assert idlest_of([], before, after) is None


def test_auv_sim_pins_to_an_idle_cpu_not_to_a_busy_last_one(spawn):
    cpus = allowed_cpus()
    if len(cpus) < 2:
        pytest.skip("needs 2 CPUs")
    busy = cpus[-1]                       # the CPU auv-sim used to pick whatever its load
    p = spawn([PYTHON, "-c", f"import os; os.sched_setaffinity(0, {{{busy}}}); print('spinning', flush=True)\n"
                             "while True: pass"], name="spinner")
    assert wait_until(lambda: "spinning" in p.output(), 10), p.output()
    a0 = idle_ticks(open("/proc/stat").read())
    time.sleep(0.3)                       # a sampling interval, not a wait for an event
    a1 = idle_ticks(open("/proc/stat").read())
    if max(a1[c] - a0[c] for c in cpus if c != busy) < 5:
        pytest.skip("every other CPU is saturated by other load")
    assert a1[busy] - a0[busy] <= 3, "the spinner did not keep its CPU busy"
    assert sim._cpu(_args()) != busy
    assert sim._cpu(_args("--cpu", str(busy))) == busy and sim._cpu(_args("--no-pin")) is None


@pytest.mark.parametrize("extra", [(), ("--no-mission",)])
def test_an_output_directory_that_cannot_be_made_is_a_one_line_usage_error(tmp_path, capsys, extra):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert sim.main(["--out", str(blocker / "sub"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"auv-sim: error: cannot create {blocker / 'sub'}: Not a directory"]


def test_the_stores_reach_the_autopilot_only_without_a_mission(tmp_path, capsys):
    _sitl, fw = _pace("--no-mission", "--param-store", "p.toml", "--mission-store", "m.toml")
    assert _opt(fw, "--param-store") == "p.toml" and _opt(fw, "--mission-store") == "m.toml"
    _sitl, fw = _pace("--no-mission")
    assert "--param-store" not in fw and "--mission-store" not in fw
    for opt in ("--param-store", "--mission-store"):
        assert sim.main([opt, str(tmp_path / "x.toml"), "--out", str(tmp_path / "run")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"auv-sim: error: {opt}: only with --no-mission")


def test_no_mission_opens_udp_and_tcp_and_each_out_link():
    a = _args("--no-mission", "--out", "somedir", "--out", "udpout:127.0.0.1:14551", "--out", "tcp:10.0.0.2:5762")
    assert a.out == "somedir" and a.out_links == ["udpout:127.0.0.1:14551", "tcp:10.0.0.2:5762"]
    assert sim.gcs_urls(a) == ["udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760", "udpout:127.0.0.1:14551",
                               "tcp:10.0.0.2:5762"]
    _sitl, fw = sim.vehicle_args(a, None, 40000, sim.gcs_urls(a), None)
    assert [fw[i + 1] for i, x in enumerate(fw) if x == "--gcs"] == sim.gcs_urls(a)
    a = _args("--no-mission", "--gcs-port", "14600", "--tcp-port", "0")
    assert sim.gcs_urls(a) == ["udpout:127.0.0.1:14600"] and a.out is None


@pytest.mark.parametrize("argv, text", [
    (["--out", "udpout:127.0.0.1:14551"], "only for --no-mission"),
    (["--no-mission", "--out", "a", "--out", "b"], "two output directories"),
    (["--no-mission", "--out", "udpout:127.0.0.1:0"], "--out"),
    (["--no-mission", "--tcp-port", "70000"], "--tcp-port"),
])
def test_bad_out_links_are_refused_before_anything_starts(argv, text, capsys):
    assert sim.main(argv) == 2
    err = capsys.readouterr().err
    assert text in err and len(err.strip().splitlines()) == 1, err


def test_no_mission_passes_the_signing_options_on(tmp_path, capsys):
    a = _args("--no-mission", "--signing-passphrase", "seatrial")
    _sitl, fw = sim.vehicle_args(a, None, 40000, sim.gcs_urls(a), None)
    assert _opt(fw, "--signing-passphrase") == "seatrial" and "--signing-key" not in fw
    key = tmp_path / "k.hex"
    key.write_text("ab" * 32)
    a = _args("--no-mission", "--signing-key", str(key))
    _sitl, fw = sim.vehicle_args(a, None, 40000, sim.gcs_urls(a), None)
    assert _opt(fw, "--signing-key") == str(key)
    assert sim.main(["--signing-passphrase", "x"]) == 2          # a flown mission: not with signing options
    assert sim.main(["--no-mission", "--signing-key", str(tmp_path / "none")]) == 2     # checked before the start
    assert "--signing-key" in capsys.readouterr().err
