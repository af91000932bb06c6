"""Parameter protocol over real UDP, in process: list, read by name and index, set, refusals."""
from __future__ import annotations

import pytest

from firmware_py.link import param_protocol as pp
from tests.link.gcs_harness import LinkBench, mavlink


def _value(b: LinkBench, name: str | None = None):
    return b.expect("PARAM_VALUE", (lambda m: m.param_id == name) if name else None)


def test_list_has_every_parameter_once_with_consistent_count_and_index(bench):
    table = bench.params
    n = len(table)
    assert n > 30 and "FS_GCS_ACTION" in table and "MIS_MAX_DEPTH" in table     # the link declared its own
    bench.flush()
    bench.gcs.mav.param_request_list_send(1, 1)
    bench.step()
    first = [m for m in bench.take() if m.get_type() == "PARAM_VALUE"]
    assert len(first) == pp.PARAMS_PER_UPDATE               # paced: the loop never stalls on a long list
    got = {m.param_index: m for m in first}
    while len(got) < n:
        m = _value(bench)
        got[m.param_index] = m
    assert sorted(got) == list(range(n))
    for i, m in got.items():
        assert m.param_count == n
        assert m.param_id == table.name_at(i)
        assert m.param_value == pytest.approx(table.get(m.param_id), rel=1e-6)
        d = table.defs(m.param_id)
        assert m.param_type == (mavlink.MAV_PARAM_TYPE_INT32 if d.integer else mavlink.MAV_PARAM_TYPE_REAL32)
    bench.flush()
    assert not [m for m in bench.collect(5) if m.get_type() == "PARAM_VALUE"]   # the list ended


def test_read_by_name_and_by_index(bench):
    t = bench.params
    bench.gcs.mav.param_request_read_send(1, 1, b"WP_KU", -1)
    m = _value(bench, "WP_KU")
    assert (m.param_index, m.param_count) == (t.index("WP_KU"), len(t))
    assert m.param_value == pytest.approx(t.get("WP_KU"))
    i = t.index("FS_GCS_TIMEOUT")
    bench.gcs.mav.param_request_read_send(1, 1, b"", i)
    m = _value(bench)
    assert (m.param_id, m.param_index) == ("FS_GCS_TIMEOUT", i)
    # a 16-character name has no terminating NUL on the wire
    long = [nm for nm in t.names() if len(nm) == 16]
    if long:
        bench.gcs.mav.param_request_read_send(1, 1, long[0].encode(), -1)
        assert _value(bench, long[0]).param_index == t.index(long[0])


def test_read_of_an_unknown_parameter_gets_no_answer(bench):
    bench.flush()
    before = bench.link.stats.rx_unexpected
    bench.gcs.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    bench.gcs.mav.param_request_read_send(1, 1, b"", 10000)
    assert not [m for m in bench.collect(5) if m.get_type() == "PARAM_VALUE"]
    assert bench.link.stats.rx_unexpected == before + 2


def test_set_takes_effect_and_is_answered_with_the_new_value(bench):
    t = bench.params
    bench.gcs.mav.param_set_send(1, 1, b"WP_KU", 1.25, mavlink.MAV_PARAM_TYPE_REAL32)
    m = _value(bench, "WP_KU")
    assert m.param_value == 1.25 and m.param_index == t.index("WP_KU") and m.param_count == len(t)
    assert t.get("WP_KU") == 1.25 and bench.core.guidance.k_u == 1.25     # reached the core (slow path)


def test_set_of_an_integer_parameter_c_cast_switches_the_controller(bench):
    assert bench.core.controller == "pid"
    bench.gcs.mav.param_set_send(1, 1, b"CTL_TYPE", 1.0, mavlink.MAV_PARAM_TYPE_INT32)
    m = _value(bench, "CTL_TYPE")
    assert (m.param_value, m.param_type) == (1.0, mavlink.MAV_PARAM_TYPE_INT32)
    assert bench.core.controller == "lqr"


def test_link_parameters_act_on_the_link(bench):
    bench.gcs.mav.param_set_send(1, 1, b"GCS_ARDUPILOT", 0.0, mavlink.MAV_PARAM_TYPE_INT32)
    _value(bench, "GCS_ARDUPILOT")
    bench.flush()
    assert bench.expect("HEARTBEAT").autopilot == mavlink.MAV_AUTOPILOT_GENERIC


@pytest.mark.parametrize("name, value, why", [
    ("WP_KU", 99.0, "out of range"),
    ("WP_KU", float("nan"), "not finite"),
    ("CTL_TYPE", 0.5, "not an integer"),
    ("FS_GCS_ACTION", 3.0, "out of range"),
])
def test_refused_set_answers_the_unchanged_value_and_says_why(bench, name, value, why):
    t = bench.params
    old = t.get(name)
    bench.flush()
    bench.gcs.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    m = _value(bench, name)
    assert m.param_value == pytest.approx(old, rel=1e-7) and t.get(name) == old and m.param_index == t.index(name)
    severity, text = bench.expect_text(lambda x: x.startswith("PARAM_SET refused"))
    assert severity == mavlink.MAV_SEVERITY_WARNING and why in text and name in text
    assert bench.link.param_protocol.sets_refused == 1


def test_set_of_an_unknown_parameter_gets_only_a_statustext(bench):
    bench.flush()
    bench.gcs.mav.param_set_send(1, 1, b"NOPE_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    severity, text = bench.expect_text(lambda x: x.startswith("PARAM_SET refused"))
    assert text == "PARAM_SET refused: unknown parameter 'NOPE_PARAM'"
    bench.step(5)
    bench.drain()
    assert not [m for m in bench.inbox if m.get_type() == "PARAM_VALUE"]


def test_a_set_for_another_vehicle_is_ignored(bench):
    old = bench.params.get("WP_KU")
    bench.flush()
    bench.gcs.mav.param_set_send(3, 1, b"WP_KU", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert not [m for m in bench.collect(5) if m.get_type() == "PARAM_VALUE"]
    assert bench.params.get("WP_KU") == old


def test_pymavlink_param_fetch_all_sees_every_parameter(bench):
    """pymavlink's own parameter fetch (what MAVProxy does) fills its table from our PARAM_VALUEs."""
    bench.gcs.param_fetch_all()
    end = len(bench.params)
    for _ in range(200):
        bench.step()
        bench.drain()
        if len(bench.gcs.params) == end:
            break
    assert set(bench.gcs.params) == set(bench.params.names())
