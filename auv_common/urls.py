"""Connection strings: refuse, with one line, what pymavlink would misread (no pymavlink import here).

- ``check_url(url, what)``: ``udpin:``/``udpout:``/``udp:``/``udpbcast:``/``tcp:``/``tcpin:`` + HOST:PORT, or an
  existing serial (character) device with an optional ``,BAUD``. pymavlink would open any other existing file as a
  log and any other name as a serial port; both are refused here.
- ``check_port_free(url, what)`` before opening a listening UDP URL (``udpin:``, ``udp:``), ``exclusive(sock)``
  after: pymavlink binds with SO_REUSEADDR, with which Linux lets a second UDP socket bind the same port, and the
  datagrams then go to one of them only (a logger beside a ground station got nothing). A port already taken is
  refused in one line, and the port we hold refuses the next program that asks for it.
"""
from __future__ import annotations

import errno
import os
import socket
import stat

__all__ = ["LinkOpenError", "check_url", "check_port_free", "exclusive", "DEFAULT_SIM_URL"]

DEFAULT_SIM_URL = "udpout:127.0.0.1:4560"     # the plant (python -m sitl listens on udpin:127.0.0.1:4560)

_NET_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


class LinkOpenError(ValueError):
    """A connection string that cannot be opened; the message is one line."""


def check_url(url: str, what: str = "link") -> None:
    """Refuse what pymavlink would misread (a log file, a missing device); one-line ``LinkOpenError``."""
    if not isinstance(url, str) or not url:
        raise LinkOpenError(f"{what}: empty connection string")
    if url.startswith(_NET_PREFIXES):
        rest = url.split(":", 1)[1]
        host, sep, port = rest.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkOpenError(f"{what}: {url!r} is not PREFIX:HOST:PORT with a port in 1..65535")
        return
    device, _, baud = url.partition(",")
    if baud and not (baud.isdigit() and int(baud) > 0):
        raise LinkOpenError(f"{what}: {url!r}: baud rate {baud!r} is not a positive integer")
    try:
        st = os.stat(device)
    except OSError:
        raise LinkOpenError(f"{what}: {url!r} is neither udpin:/udpout:/tcp:HOST:PORT nor an existing serial "
                            f"device") from None
    if not stat.S_ISCHR(st.st_mode):
        raise LinkOpenError(f"{what}: {device!r} is not a serial (character) device")




_LISTEN_PREFIXES = ("udpin:", "udp:")


def check_port_free(url: str, what: str = "link") -> None:
    """``LinkOpenError`` when ``url`` listens on a UDP port (``udpin:``/``udp:``) that another socket holds.

    A probe bound without SO_REUSEADDR fails with EADDRINUSE whenever any socket is bound to the port, also one
    that set SO_REUSEADDR (pymavlink's, MAVProxy's, QGroundControl's). A host that cannot be resolved or bound
    for another reason is left to the opener, which names it."""
    if not isinstance(url, str) or not url.startswith(_LISTEN_PREFIXES):
        return
    host, _, port = url.split(":", 1)[1].rpartition(":")
    if not port.isdigit():
        return
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, int(port)))
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise LinkOpenError(f"{what}: {url}: UDP port {port} is already in use (another ground station, "
                                f"logger or vehicle listens there)") from None
    finally:
        probe.close()


def exclusive(sock) -> None:
    """Clear SO_REUSEADDR on a bound socket: a later bind of the same port without our consent fails (EADDRINUSE)
    instead of silently sharing our datagrams."""
    if isinstance(sock, socket.socket):
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
        except OSError:
            pass
