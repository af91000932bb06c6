"""Connection strings: refuse, with one line, what pymavlink would misread (no pymavlink import here).

- ``check_url(url, what)``: ``udpin:``/``udpout:``/``udp:``/``udpbcast:``/``tcp:``/``tcpin:`` + HOST:PORT, or an
  existing serial (character) device with an optional ``,BAUD``. pymavlink would open any other existing file as a
  log and any other name as a serial port; both are refused here.
"""
from __future__ import annotations

import os
import stat

__all__ = ["LinkOpenError", "check_url", "DEFAULT_SIM_URL"]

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


