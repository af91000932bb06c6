"""MAVLink FTP over real UDP, in process: every request is refused at once with a NAK (``firmware_py/link/ftp.py``)."""
from __future__ import annotations

import struct

import pytest

from firmware_py.link.ftp import ERR_FILE_NOT_FOUND, ERR_UNKNOWN_COMMAND, OP_NAK
from firmware_py.link.gcs import CAPABILITIES
from tests.link.gcs_harness import GCS_COMPID, GCS_SYSID, LinkBench, mavlink

HEADER = struct.Struct("<HBBBBBBI")
OPEN_FILE_RO, READ_FILE, TERMINATE_SESSION, LIST_DIRECTORY, BURST_READ = 4, 5, 1, 3, 15


def request(seq: int, opcode: int, data: bytes = b"", session: int = 0, offset: int = 0) -> list[int]:
    out = bytearray(251)
    HEADER.pack_into(out, 0, seq, session, opcode, len(data), 0, 0, 0, offset)
    out[12:12 + len(data)] = data
    return list(out)


def send_ftp(b: LinkBench, payload: list[int], target_system: int = 1, target_component: int = 1) -> None:
    b.gcs.mav.file_transfer_protocol_send(0, target_system, target_component, payload)


def nak_fields(m):
    seq, session, opcode, size, req_opcode, burst, _pad, offset = HEADER.unpack_from(bytes(m.payload[:12]))
    return {"seq": seq, "session": session, "opcode": opcode, "size": size, "req_opcode": req_opcode,
            "burst_complete": burst, "offset": offset, "error": m.payload[12]}


@pytest.mark.parametrize("opcode, data, error", [
    (OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1", ERR_FILE_NOT_FOUND),   # MAVProxy's param fetch
    (LIST_DIRECTORY, b"/", ERR_FILE_NOT_FOUND),
    (BURST_READ, b"", ERR_UNKNOWN_COMMAND),
    (TERMINATE_SESSION, b"", ERR_UNKNOWN_COMMAND),
    (200, b"", ERR_UNKNOWN_COMMAND),                                         # no such opcode
])
def test_every_ftp_request_gets_a_nak_at_once(bench, opcode, data, error):
    bench.flush()
    send_ftp(bench, request(41, opcode, data, session=3))
    m = bench.expect("FILE_TRANSFER_PROTOCOL", max_steps=5)      # within a few link updates, not a timeout
    assert (m.target_network, m.target_system, m.target_component) == (0, GCS_SYSID, GCS_COMPID)
    assert len(m.payload) == 251
    assert nak_fields(m) == {"seq": 42, "session": 3, "opcode": OP_NAK, "size": 1, "req_opcode": opcode,
                             "burst_complete": 0, "offset": 0, "error": error}
    assert not any(m.get_type() == "FILE_TRANSFER_PROTOCOL" for m in bench.take())   # exactly one answer


def test_sequence_wraps_and_broadcast_target_is_answered(bench):
    bench.flush()
    send_ftp(bench, request(0xFFFF, OPEN_FILE_RO, b"x"), target_system=0, target_component=0)
    m = bench.expect("FILE_TRANSFER_PROTOCOL", max_steps=5)
    assert nak_fields(m)["seq"] == 0


def test_replies_and_other_targets_get_no_answer(bench):
    bench.flush()
    unexpected = bench.link.stats.rx_unexpected
    send_ftp(bench, request(7, OPEN_FILE_RO, b"x"), target_system=2)          # another vehicle's
    send_ftp(bench, request(7, OPEN_FILE_RO, b"x"), target_component=mavlink.MAV_COMP_ID_CAMERA)
    send_ftp(bench, request(7, OP_NAK, b"\x07"))                              # a reply, not a request
    send_ftp(bench, request(9, OPEN_FILE_RO, b"y"))                           # then one that is ours
    m = bench.expect("FILE_TRANSFER_PROTOCOL", max_steps=10)
    assert nak_fields(m)["seq"] == 10
    bench.step(5)
    assert not any(m.get_type() == "FILE_TRANSFER_PROTOCOL" for m in bench.take())
    assert bench.link.stats.rx_unexpected == unexpected + 3


def test_ftp_is_not_advertised():
    assert not CAPABILITIES & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
