"""The lockstep exchange loop allocates nothing (tracemalloc), with the real model and a real UDP peer.

The server runs in this process so tracemalloc can see it; the peer is a raw socket with preallocated
buffers whose reply frame is patched in place (stamp and CRC), so it adds no allocations of its own.
"""
from __future__ import annotations

import socket
import struct
import tracemalloc

from fastcrc import crc16

from sitl.hil import HilConfig, HilServer, open_link
from sitl.vehicle import load_vehicle
from tests.sitl.test_hil_support import mavlink

_ODOMETRY, _HEARTBEAT = 331, 0


class RawPeer:
    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.server = ("127.0.0.1", port)
        self.rx = bytearray(2048)
        mav = mavlink.MAVLink(None, 1, 1)
        self.reply = bytearray(mavlink.MAVLink_hil_actuator_controls_message(
            0, [0.7, 0.4, 0.3, -0.2] + [0.0] * 12, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 1).pack(mav))
        self.view = memoryview(self.reply)
        self.crc_region = self.view[1:len(self.reply) - 2]
        self.extra = bytes((mavlink.MAVLink_hil_actuator_controls_message.crc_extra,))
        self.stamp = struct.Struct("<Q")
        self.hello = mavlink.MAVLink_heartbeat_message(12, 0, 0, 0, 4, 3).pack(mav)
        self.heartbeat_seen = False

    def next_state(self, after_us: int = -1) -> int:
        """Receive until ODOMETRY stamped after ``after_us`` arrives (re-offers skipped); notes HEARTBEATs."""
        while True:
            n = self.sock.recv_into(self.rx)
            msg_id = self.rx[7] | (self.rx[8] << 8) | (self.rx[9] << 16)
            if n >= 20 and msg_id == _ODOMETRY:
                t_us = self.stamp.unpack_from(self.rx, 10)[0]
                if t_us > after_us:
                    return t_us
            elif msg_id == _HEARTBEAT:
                self.heartbeat_seen = True

    def answer(self, t_us: int) -> None:
        self.stamp.pack_into(self.reply, 10, t_us)
        crc = crc16.mcrf4xx(self.extra, crc16.mcrf4xx(self.crc_region, 0xFFFF))
        self.reply[-2] = crc & 0xFF
        self.reply[-1] = crc >> 8
        self.sock.sendto(self.reply, self.server)


def _fill_float_free_list() -> None:
    """Fill CPython's float free list with traced objects, so its refills do not look like allocations."""
    floats = [i + 0.5 for i in range(400)]
    del floats


def test_lockstep_exchange_allocates_nothing(udp_port):
    # 200 Hz: one RK4 step per exchange (the same loop; tracemalloc slows the model's float arithmetic ~100x)
    server = HilServer(load_vehicle(), open_link(f"udpin:127.0.0.1:{udp_port}"),
                       HilConfig(rate_hz=200.0, quiet=True))
    peer = RawPeer(udp_port)
    try:
        peer.sock.sendto(peer.hello, peer.server)
        t_us = None
        while t_us is None:                       # the plant learns the peer and offers state 0
            server.poll(0.5)
            try:
                peer.sock.settimeout(0.05)
                t_us = peer.next_state()
            except socket.timeout:
                continue
        peer.sock.settimeout(5.0)

        def exchange(t):
            peer.answer(t)
            server.poll(1.0)                      # reply in -> RK4 over the period -> next state out
            return peer.next_state(t)

        for _ in range(100):                      # warm-up (caches, first-use allocations)
            t_us = exchange(t_us)
        peer.heartbeat_seen = False
        while not peer.heartbeat_seen:            # start right after a 1 Hz HEARTBEAT: the window holds none
            t_us = exchange(t_us)
        peer.heartbeat_seen = False

        tracemalloc.start()
        try:
            for _ in range(30):                   # traced warm-up
                t_us = exchange(t_us)
            _fill_float_free_list()
            peer.heartbeat_seen = False
            before, _ = tracemalloc.get_traced_memory()
            tracemalloc.reset_peak()
            steps_before = server.counters.steps
            for _ in range(150):
                t_us = exchange(t_us)
            after, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert server.counters.steps - steps_before == 150
        assert after - before <= 256, after - before        # nothing kept
        if not peer.heartbeat_seen:                         # (a slow machine may let the 1 Hz work in)
            assert peak - before <= 1024, peak - before     # only the odd transient int or address tuple
        assert server.counters.bad_total() == 0
    finally:
        peer.sock.close()
        server.link.close()
