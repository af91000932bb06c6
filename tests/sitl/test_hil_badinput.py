"""Bad input to ``python -m sitl``: counted by category, reported, never fatal, never reaching the model raw."""
from __future__ import annotations

import struct
import time

from fastcrc import crc16

from tests.sitl.test_hil_support import Autopilot, log_text, mavlink, sitl_args, stop_and_summary


def _v2_frame(msg_id: int, payload: bytes, crc_extra: int = 0, seq: int = 0) -> bytes:
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, 1, 1, msg_id & 0xFFFF, msg_id >> 16)
    crc = crc16.mcrf4xx(bytes([crc_extra]), crc16.mcrf4xx(head[1:] + payload, 0xFFFF))
    return head + payload + struct.pack("<H", crc)


def test_every_kind_of_bad_input_is_counted_reported_and_survived(spawn, udp_port):
    proc = spawn(sitl_args(udp_port), name="sitl")
    ap = Autopilot(udp_port)
    try:
        odo = ap.connect()
        ap.send_raw(b"hello world, no MAVLink here")                        # 1 garbage
        good = ap.controls_msg(odo.time_usec, [0.5, 0.5, 0.0, 0.0]).pack(ap.mav)
        corrupt = bytearray(good)
        corrupt[20] ^= 0x40
        ap.send_raw(bytes(corrupt))                                           # 1 crc
        ap.send_raw(_v2_frame(42424, b"\x01\x02\x03"))                        # 1 unknown message id
        ap.send_raw(good[:30])                                                # 2 garbage: truncated frame
        ap.send(mavlink.MAVLink_param_request_list_message(1, 158))           # 1 other message type
        ap.send_raw(b"\xfd\x05\x80" + bytes(20))                              # 3 garbage: bad incompat flags
        odo = ap.step(odo, [float("nan"), float("inf"), 0.0, 0.0])            # 2 nan (NaN and inf)
        odo = ap.step(odo, [3.0, -7.0, 1.0, -1.0])                            # 2 range (exactly +-1 is fine)
        odo = ap.step(odo, [0.2, 0.2, 0.0, 0.0])
        # a MAVLink 1 reply is understood as well
        ap.send(ap.controls_msg(odo.time_usec, [0.2, 0.2, 0.0, 0.0]), force_mavlink1=True)
        nxt = ap.recv_type("ODOMETRY", 5.0)
        while nxt.time_usec == odo.time_usec:
            nxt = ap.recv_type("ODOMETRY", 5.0)
        assert nxt.time_usec == odo.time_usec + 20_000
        # the last report (1 Hz, when a counter grew) carries the final counts, as one text or in chunks
        want = "sitl bad input: 1 crc, 3 garbage, 1 unknown, 2 nan, 2 range"
        texts = _statustexts(ap, until=lambda t: t == want, timeout_s=4.0)
        assert want in texts, texts
        assert all(t.startswith("sitl bad input: ") for t in texts)
        ap.fly(3, [0.2, 0.2, 0.0, 0.0], odo=nxt)                             # still serving
    finally:
        ap.close()
    line = stop_and_summary(proc)
    assert " 7 steps, " in line
    assert "bad: 1 crc, 3 garbage, 1 unknown, 2 nan, 2 range, 0 stale, 0 dup, 0 future; 1 other" in line, line
    assert "Traceback" not in log_text(proc)


def _statustexts(ap, until, timeout_s: float) -> list[str]:
    """STATUSTEXTs from the plant, MAVLink 2 chunks (same id, chunk_seq 0, 1, ...) joined, until one matches."""
    texts, chunks = [], {}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = ap.recv_type("STATUSTEXT", max(0.0, end - time.monotonic()))
        if msg is None:
            break
        assert msg.severity == mavlink.MAV_SEVERITY_WARNING
        if msg.id == 0:
            texts.append(msg.text)
        else:
            parts = chunks.setdefault(msg.id, [])
            assert msg.chunk_seq == len(parts)
            parts.append(msg.text)
            if len(msg.text) < 50:                  # a short (or empty) chunk ends the text
                texts.append("".join(chunks.pop(msg.id)))
        if texts and until(texts[-1]):
            break
    return texts


def _fly_log(spawn, port, log, segments):
    """Fly each (n, controls, armed) segment in turn with a logged plant; returns the log bytes."""
    proc = spawn(sitl_args(port, "--log-states", str(log)), name="sitl")
    ap = Autopilot(port)
    try:
        odo = ap.connect()
        for n, controls, armed in segments:
            odo = ap.fly(n, controls, armed=armed, odo=odo)[-1]
    finally:
        ap.close()
    line = stop_and_summary(proc)
    return log.read_bytes(), line


def test_nan_becomes_zero_and_out_of_range_is_clamped_before_the_model(spawn, udp_port, tmp_path):
    """Bit-identical trajectories: NaN/inf -> 0, |c| > 1 -> +-1, disarmed -> no thrust at all."""
    inf, nan = float("inf"), float("nan")
    bad, line = _fly_log(spawn, udp_port, tmp_path / "bad.bin", [
        (10, [nan, 1.0, -inf, 0.0], True),
        (10, [5.0, -3.0, 1e30, -2.0], True),
        (10, [1.0, 1.0, 1.0, 1.0], False),
    ])
    clean, _ = _fly_log(spawn, udp_port, tmp_path / "clean.bin", [
        (10, [0.0, 1.0, 0.0, 0.0], True),
        (10, [1.0, -1.0, 1.0, -1.0], True),
        (10, [0.0, 0.0, 0.0, 0.0], True),
    ])
    assert len(bad) == 31 * 104 and bad == clean
    assert "20 nan, 40 range" in line, line
