"""Byte transports of the ground-station links: UDP out/in, TCP server and client, serial. None ever blocks.

Each transport reads chunks (a datagram, or what a byte stream has) and hands each with the parser of the byte
stream it belongs to (a TCP server has one per client), and writes a framed message to every peer it has. What a
peer cannot take now is queued up to a bound and then dropped whole (``stats.tx_dropped``); a peer that goes away
(a TCP client disconnecting, a UDP peer falling silent) is forgotten without touching any other link.

| URL | transport |
|---|---|
| ``udpout:HOST:PORT`` (also ``udpbcast:``) | sends to HOST:PORT from an ephemeral port; answers come back to it |
| ``udpin:HOST:PORT`` (also ``udp:``) | listens; every peer that sent in the last ``UDP_PEER_TIMEOUT_S`` gets everything |
| ``tcpin:HOST:PORT`` | TCP server: up to ``TCP_MAX_CLIENTS`` clients at once, each its own byte stream |
| ``tcp:HOST:PORT`` | TCP client: connects without blocking, reconnects every ``TCP_RECONNECT_S`` when refused or dropped |
| ``/dev/ttyX[,BAUD]`` | serial device (pyserial, opened through pymavlink), written without blocking |
"""
from __future__ import annotations

import errno
import os
import select
import socket
import time

__all__ = ["open_transport", "TransportError", "UDP_PEER_TIMEOUT_S", "UDP_MAX_PEERS", "TCP_MAX_CLIENTS",
           "TCP_TX_BUFFER", "TCP_RECONNECT_S", "SERIAL_TX_BUFFER"]

UDP_RCVBUF = 1 << 20            # bytes asked for the UDP receive buffer (room for a burst of requests)
UDP_PEER_TIMEOUT_S = 30.0       # udpin: a peer silent this long is forgotten (the last one is kept)
UDP_MAX_PEERS = 8               # udpin: peers kept at once (the stalest makes room for a new one)
TCP_MAX_CLIENTS = 4             # tcpin: clients at once; one more is refused (closed at once)
TCP_TX_BUFFER = 64 * 1024       # bytes held back for a TCP peer that is not reading (then messages are dropped)
TCP_SNDBUF = 64 * 1024          # the kernel's send buffer per TCP peer: telemetry seconds old is worth nothing
TCP_RECONNECT_S = 1.0           # tcp: time between connection attempts
SERIAL_TX_BUFFER = 64 * 1024    # bytes held back when a serial device is full (then whole messages are dropped)
_READ = 4096


class TransportError(ValueError):
    """The transport cannot be opened; one line."""


def _host_port(url: str) -> tuple[str, int]:
    rest = url.split(":", 1)[1]
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise TransportError(f"{url!r} is not PREFIX:HOST:PORT with a port in 1..65535")
    return host, int(port)


def open_transport(url: str, make_parser, stats, sysid: int, compid: int):
    """The transport for connection string ``url``; ``make_parser()`` gives a fresh MAVLink parser per stream."""
    if url.startswith(("udpout:", "udpbcast:")):
        return UdpOut(url, make_parser, stats, broadcast=url.startswith("udpbcast:"))
    if url.startswith(("udpin:", "udp:")):
        return UdpIn(url, make_parser, stats)
    if url.startswith("tcpin:"):
        return TcpServer(url, make_parser, stats)
    if url.startswith("tcp:"):
        return TcpClient(url, make_parser, stats)
    return Serial(url, make_parser, stats, sysid, compid)


class _Transport:
    datagram = False
    kind = ""

    def __init__(self, url: str, make_parser, stats):
        self.url = url
        self.make_parser = make_parser
        self.stats = stats
        self._poller = select.poll()

    def readable(self) -> bool:
        return bool(self._poller.poll(0))

    def has_pending(self) -> bool:
        return False

    def flush(self) -> None:
        pass

    def peers(self) -> int:
        return 1

    def learn(self) -> None:
        """The chunk last read held a message that passed every check: its sender is a peer (``udpin``)."""

    def _error(self, what: str, e: OSError) -> None:
        self.stats.tx_errors += 1
        self.stats.last_error = f"{what}: {e.strerror or e}"


class _Udp(_Transport):
    datagram = True

    def __init__(self, url, make_parser, stats):
        super().__init__(url, make_parser, stats)
        self.host, self.port_no = _host_port(url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:                     # room for a burst (MAVProxy requests every mission item at once); capped by rmem_max
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF)
        except OSError:
            pass
        self.parser = make_parser()

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class UdpOut(_Udp):
    """``udpout:``: the vehicle sends to HOST:PORT (the ground station listens there) and takes its answers."""
    kind = "udpout"

    def __init__(self, url, make_parser, stats, broadcast: bool = False):
        super().__init__(url, make_parser, stats)
        try:
            self.dest = (socket.gethostbyname(self.host), self.port_no)
            if broadcast:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self.sock.bind(("0.0.0.0" if broadcast or self.dest[0] != "127.0.0.1" else "127.0.0.1", 0))
        except OSError as e:
            self.sock.close()
            raise TransportError(f"cannot open: {e.strerror or e}") from None
        self._poller.register(self.sock.fileno(), select.POLLIN)

    def recv_chunk(self):
        for _ in range(2):
            try:
                return self.sock.recv(65535), self.parser
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:       # ECONNREFUSED for an earlier datagram nobody took: the error is spent, read again
                continue
        return None

    def write(self, buf) -> None:
        try:
            self.sock.sendto(buf, self.dest)
        except (BlockingIOError, InterruptedError):
            self.stats.tx_dropped += 1          # the socket's send buffer is full: this message is lost
        except ConnectionRefusedError:
            pass                                # nobody listens there yet: like any lost datagram
        except OSError as e:
            self._error("udp send", e)


class UdpIn(_Udp):
    """``udpin:``: the vehicle listens; whoever sent within ``UDP_PEER_TIMEOUT_S`` gets what the link sends."""
    kind = "udpin"

    def __init__(self, url, make_parser, stats):
        super().__init__(url, make_parser, stats)
        try:
            self.sock.bind((self.host, self.port_no))
        except OSError as e:
            self.sock.close()
            raise TransportError(f"cannot open: {e.strerror or e}") from None
        self._poller.register(self.sock.fileno(), select.POLLIN)
        self.peer_seen: dict[tuple, float] = {}      # address -> monotonic time of its last good message
        self._last_addr = None
        self._addrs: tuple = ()
        self._next_expiry = 0.0

    def peers(self) -> int:
        return len(self._addrs)

    def recv_chunk(self):
        for _ in range(2):
            try:
                data, addr = self.sock.recvfrom(65535)
                break
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:       # ECONNREFUSED for an earlier datagram to a peer gone: read again
                continue
        else:
            return None
        self._last_addr = addr          # a peer only once a message from it passed every check (``learn``)
        return data, self.parser

    def learn(self) -> None:
        addr = self._last_addr
        now = time.monotonic()
        seen = self.peer_seen
        if addr not in seen:
            if len(seen) >= UDP_MAX_PEERS:
                del seen[min(seen, key=seen.get)]         # the stalest makes room
            seen[addr] = now
            self._addrs = tuple(seen)
        else:
            seen[addr] = now
        if now >= self._next_expiry:
            self._expire(now)

    def _expire(self, now: float) -> None:
        self._next_expiry = now + 1.0
        seen = self.peer_seen
        if len(seen) > 1:
            for addr in [a for a, t in seen.items() if now - t > UDP_PEER_TIMEOUT_S]:
                if len(seen) > 1:
                    del seen[addr]
            self._addrs = tuple(seen)

    def write(self, buf) -> None:
        for addr in self._addrs:
            try:
                self.sock.sendto(buf, addr)
            except (BlockingIOError, InterruptedError):
                self.stats.tx_dropped += 1
            except ConnectionRefusedError:
                pass
            except OSError as e:
                self._error("udp send", e)
        if self._addrs and time.monotonic() >= self._next_expiry:
            self._expire(time.monotonic())


class _Stream:
    """One TCP connection: its socket, parser and the bytes it has not taken yet."""
    __slots__ = ("sock", "fd", "parser", "tx", "addr")

    def __init__(self, sock: socket.socket, parser, addr):
        self.sock = sock
        self.fd = sock.fileno()
        self.parser = parser
        self.tx = bytearray()
        self.addr = addr


def _tcp_setup(sock: socket.socket) -> None:
    sock.setblocking(False)
    try:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, TCP_SNDBUF)
    except OSError:
        pass


class _TcpBase(_Transport):
    """Reading and writing TCP streams; a stream that breaks is closed and forgotten."""

    def __init__(self, url, make_parser, stats):
        super().__init__(url, make_parser, stats)
        self.streams: dict[int, _Stream] = {}
        self._ready: list[int] = []

    def peers(self) -> int:
        return len(self.streams)

    def _add(self, sock: socket.socket, addr) -> None:
        _tcp_setup(sock)
        s = _Stream(sock, self.make_parser(), addr)
        self.streams[s.fd] = s
        self._poller.register(s.fd, select.POLLIN)

    def _drop(self, s: _Stream) -> None:
        if self.streams.pop(s.fd, None) is None:
            return
        try:
            self._poller.unregister(s.fd)
        except (KeyError, ValueError):
            pass
        try:
            s.sock.close()
        except OSError:
            pass
        self._dropped(s)

    def _dropped(self, s: _Stream) -> None:
        pass

    def _read_stream(self, s: _Stream):
        try:
            data = s.sock.recv(_READ)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:                         # reset by the peer
            self._drop(s)
            return None
        if not data:                            # EOF: the peer closed
            self._drop(s)
            return None
        return data, s.parser

    def _recv_streams(self):
        """The next chunk of any stream that poll says is readable (or has hung up)."""
        while True:
            if not self._ready:
                self._ready = [fd for fd, _ in self._poller.poll(0)]
                if not self._ready:
                    return None
                self._ready.reverse()
                self._before_streams()
            fd = self._ready.pop()
            s = self.streams.get(fd)
            if s is None:
                self._other_fd(fd)
                continue
            chunk = self._read_stream(s)
            if chunk is not None:
                return chunk

    def _before_streams(self) -> None:
        pass

    def _other_fd(self, fd: int) -> None:
        pass

    def write(self, buf) -> None:
        for s in tuple(self.streams.values()):
            self._send(s, buf)

    def _send(self, s: _Stream, buf) -> None:
        if s.tx:
            if len(s.tx) + len(buf) > TCP_TX_BUFFER:
                self.stats.tx_dropped += 1
                return
            s.tx += buf
            self._flush_stream(s)
            return
        try:
            n = s.sock.send(buf)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            self._drop(s)
            return
        if n < len(buf):
            s.tx += buf[n:]

    def _flush_stream(self, s: _Stream) -> None:
        try:
            n = s.sock.send(s.tx)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(s)
            return
        del s.tx[:n]

    def has_pending(self) -> bool:
        for s in self.streams.values():
            if s.tx:
                return True
        return False

    def flush(self) -> None:
        for s in tuple(self.streams.values()):
            if s.tx:
                self._flush_stream(s)

    def close(self) -> None:
        for s in tuple(self.streams.values()):
            self._flush_stream(s)
            self._drop(s)


class TcpServer(_TcpBase):
    """``tcpin:``: listens; each client is a stream of its own, and everything the link sends goes to all."""
    kind = "tcpin"

    def __init__(self, url, make_parser, stats):
        super().__init__(url, make_parser, stats)
        host, port = _host_port(url)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listener.bind((host, port))
            self.listener.listen(TCP_MAX_CLIENTS)
        except OSError as e:
            self.listener.close()
            raise TransportError(f"cannot open: {e.strerror or e}") from None
        self.listener.setblocking(False)
        self._poller.register(self.listener.fileno(), select.POLLIN)
        self.accepted = 0
        self.refused = 0

    def fileno(self) -> int:
        return self.listener.fileno()

    def _other_fd(self, fd: int) -> None:
        if fd != self.listener.fileno():
            return
        while True:
            try:
                sock, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(self.streams) >= TCP_MAX_CLIENTS:
                self.refused += 1
                sock.close()
                continue
            self.accepted += 1
            self._add(sock, addr)

    recv_chunk = _TcpBase._recv_streams

    def close(self) -> None:
        super().close()
        self.listener.close()


class TcpClient(_TcpBase):
    """``tcp:``: connects to a TCP server without blocking; when refused or dropped, tries again later."""
    kind = "tcp"

    def __init__(self, url, make_parser, stats):
        super().__init__(url, make_parser, stats)
        host, port = _host_port(url)
        try:
            self.addr = (socket.gethostbyname(host), port)
        except OSError as e:
            raise TransportError(f"cannot resolve {host!r}: {e.strerror or e}") from None
        self._connecting: socket.socket | None = None
        self._next_try = 0.0
        self.connects = 0
        self._try_connect()

    def fileno(self) -> int:
        for s in self.streams.values():
            return s.fd
        return -1

    def _try_connect(self) -> None:
        now = time.monotonic()
        if self._connecting is not None:
            sock = self._connecting
            if not select.select([], [sock], [], 0)[1]:
                if now < self._next_try + 5.0:
                    return                      # still connecting (at most 5 s)
                err = errno.ETIMEDOUT
            else:
                err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            self._connecting = None
            if err == 0:
                self.connects += 1
                self._add(sock, self.addr)
                return
            sock.close()
            self.stats.last_error = f"tcp connect {self.addr[0]}:{self.addr[1]}: {os.strerror(err)}"
            self._next_try = now + TCP_RECONNECT_S
            return
        if now < self._next_try:
            return
        self._next_try = now
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        err = sock.connect_ex(self.addr)
        if err in (0, errno.EINPROGRESS, errno.EAGAIN, errno.EWOULDBLOCK):
            self._connecting = sock
            if err == 0:
                self._try_connect()
        else:
            sock.close()
            self.stats.last_error = f"tcp connect {self.addr[0]}:{self.addr[1]}: {os.strerror(err)}"
            self._next_try = now + TCP_RECONNECT_S

    def _dropped(self, s: _Stream) -> None:
        self._next_try = time.monotonic() + TCP_RECONNECT_S

    def readable(self) -> bool:
        if not self.streams:
            self._try_connect()
            return False
        return bool(self._poller.poll(0))

    recv_chunk = _TcpBase._recv_streams

    def close(self) -> None:
        super().close()
        if self._connecting is not None:
            self._connecting.close()
            self._connecting = None


class Serial(_Transport):
    """A serial device (pyserial through pymavlink, which sets the baud rate); never blocks the loop."""
    kind = "serial"

    def __init__(self, url, make_parser, stats, sysid: int, compid: int):
        super().__init__(url, make_parser, stats)
        from pymavlink import mavutil
        try:
            conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid, dialect="common",
                                              autoreconnect=False, retries=0)
        except Exception as e:      # serial and parse errors all mean "cannot open this"
            raise TransportError(f"cannot open: {e}".splitlines()[0]) from None
        if not isinstance(conn, mavutil.mavserial):
            try:
                conn.close()
            except Exception:
                pass
            raise TransportError("not a link (a log file?)")
        self.conn = conn
        self.fd = conn.port.fileno()
        os.set_blocking(self.fd, False)
        self._poller.register(self.fd, select.POLLIN)
        self.parser = make_parser()
        self.tx = bytearray()

    def fileno(self) -> int:
        return self.fd

    def recv_chunk(self):
        try:
            data = os.read(self.fd, _READ)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as e:
            self.stats.last_error = f"serial read: {e.strerror or e}"
            return None
        if not data:
            return None
        return data, self.parser

    def write(self, buf) -> None:
        """Whole messages are queued, never partly dropped."""
        if len(self.tx) + len(buf) > SERIAL_TX_BUFFER:
            self.stats.tx_dropped += 1
        else:
            self.tx += buf
        self.flush()

    def has_pending(self) -> bool:
        return bool(self.tx)

    def flush(self) -> None:
        pending = self.tx
        while pending:
            try:
                n = os.write(self.fd, pending)
            except BlockingIOError:
                return
            except OSError as e:       # the device went away: drop what is queued, keep the vehicle flying
                self._error("serial write", e)
                pending.clear()
                return
            if n <= 0:
                return
            del pending[:n]

    def close(self) -> None:
        self.flush()
        try:
            self.conn.close()
        except Exception:
            pass
