"""MAVLink FTP, refused: every FILE_TRANSFER_PROTOCOL request is answered at once with a NAK.

- The vehicle has no file system to serve (and does not advertise MAV_PROTOCOL_CAPABILITY_FTP), but ground stations
  try FTP anyway: MAVProxy's ``param fetch`` first asks for ``@PARAM/param.pck`` and, with no answer, waits out two
  timeouts ("FTP: request timed out") before it falls back to PARAM_REQUEST_LIST. A NAK makes it fall back at once.
- The NAK follows the FTP payload layout (https://mavlink.io/en/services/ftp.html): ``seq_number`` (uint16) = the
  request's + 1, ``session`` echoed, ``opcode`` = 129 (Nak), ``size`` = 1, ``req_opcode`` = the request's opcode,
  ``burst_complete`` = 0, ``offset`` = 0, ``data[0]`` = the error: FileNotFound (10) for an opcode that names a
  path, UnknownCommand (7) for the others (session operations: there is never a session).
- Replies (opcodes 128 Ack, 129 Nak) are not requests and get no answer, so two refusers never talk in a loop.
"""
from __future__ import annotations

import struct

__all__ = ["OP_ACK", "OP_NAK", "ERR_UNKNOWN_COMMAND", "ERR_FILE_NOT_FOUND", "PATH_OPCODES", "nak_payload",
           "HEADER"]

HEADER = struct.Struct("<HBBBBBBI")   # seq_number, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_LEN = 251                     # FILE_TRANSFER_PROTOCOL.payload: 12 header bytes + up to 239 data bytes
OP_ACK = 128
OP_NAK = 129
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10
# ListDirectory, OpenFileRO, CreateFile, RemoveFile, CreateDirectory, RemoveDirectory, OpenFileWO, TruncateFile,
# Rename, CalcFileCRC32: each names a path in data[]
PATH_OPCODES = frozenset((3, 4, 6, 8, 9, 10, 11, 12, 13, 14))


def nak_payload(request) -> list[int] | None:
    """The 251-byte NAK payload answering FTP request payload ``request`` (bytes or a list of ints), or None
    when there is nothing to answer (a reply, or fewer than the 12 header bytes)."""
    if len(request) < HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, _offset = HEADER.unpack_from(bytes(request[:HEADER.size]))
    if opcode == OP_ACK or opcode == OP_NAK:
        return None
    error = ERR_FILE_NOT_FOUND if opcode in PATH_OPCODES else ERR_UNKNOWN_COMMAND
    out = bytearray(PAYLOAD_LEN)
    HEADER.pack_into(out, 0, (seq + 1) & 0xFFFF, session, OP_NAK, 1, opcode, 0, 0, 0)
    out[HEADER.size] = error
    return list(out)
