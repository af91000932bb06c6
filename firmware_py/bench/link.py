"""Cost of the ground-station link inside the loop process: ``python -m firmware_py.bench.link [--json]``.

- ``idle_update_us``: one ``GcsLink.update`` with nothing received and nothing due (the common case at the loop
  rate), median of 9 batches (``idle_update_us_min``: the fastest batch, what the code costs on an idle CPU)
- ``update_50hz_us``: mean cost of an update at 50 Hz in vehicle time with the default telemetry (about 72
  messages per vehicle second); ``per_message_us`` the same per message sent
- ``download_item_us``: answering one MISSION_REQUEST_INT of a 200-item mission

Everything runs in this process over loopback UDP to a socket nobody reads (the datagrams are simply dropped by
the kernel when its buffer is full, as they are when no ground station listens).
"""
from __future__ import annotations

import json
import socket
import statistics
import sys
import time

from firmware_py.flight.core import AutopilotCore
from firmware_py.config.gains import load_gains
from firmware_py.link.gcs import GcsLink
from firmware_py.config.params import build_default_table
from firmware_py.runtime.perf import Perf
from firmware_py.flight.topics import Health

from auv_common.cli import Parser, parse

__all__ = ["run", "main"]


def _link() -> tuple[GcsLink, socket.socket]:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    gains = load_gains()
    params = build_default_table(gains)
    core = AutopilotCore(params, gains)
    core.state.valid = True
    health = Health()
    health.plant_ok = True
    link = GcsLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}", core, params, health, Perf(50.0), 38.40, -9.30)
    return link, sink


def _drain(sink: socket.socket) -> None:
    sink.setblocking(False)
    try:
        while True:
            sink.recv(4096)
    except BlockingIOError:
        pass


def run(n_idle: int = 20000, seconds: int = 60) -> dict:
    link, sink = _link()
    try:
        t_us, wall = 1_000_000, 1000.0
        link.update(t_us, wall)
        batches = []
        for _ in range(9):
            t0 = time.perf_counter()
            for _ in range(n_idle // 9):
                link.update(t_us, wall)
            batches.append((time.perf_counter() - t0) / (n_idle // 9) * 1e6)
        idle, idle_min = statistics.median(batches), min(batches)
        mav = link.channels[0].mav
        sent0 = mav.total_packets_sent
        steps = seconds * 50
        t0 = time.perf_counter()
        for i in range(steps):
            t_us += 20_000
            wall += 0.02
            link.update(t_us, wall)
            if i % 25 == 0:
                _drain(sink)
        busy = time.perf_counter() - t0
        sent = mav.total_packets_sent - sent0
        # a download of a 200-item mission: cost of answering one request
        from firmware_py.mission.store import MissionStore
        store: MissionStore = link.missions.store
        items = [store.home] + [store.decode(k, 1, 16, (0, 0, 0, 0), k * 10_000, 0, 1.0, is_int=True)
                                for k in range(1, 201)]
        store.replace(items)
        fields = [store.item_fields(k, is_int=True) for k in range(201)]
        t0 = time.perf_counter()
        for f in fields * 5:
            mav.mission_item_int_send(255, 190, f["seq"], f["frame"], f["command"], 0, 1, f["param1"], f["param2"],
                                      f["param3"], f["param4"], f["x"], f["y"], f["z"], 0)
        dl = (time.perf_counter() - t0) / (len(fields) * 5) * 1e6
        return {"idle_update_us": round(idle, 2), "idle_update_us_min": round(idle_min, 2), "update_50hz_us": round(busy / steps * 1e6, 1),
                "messages_per_vehicle_s": round(sent / seconds, 1),
                "per_message_us": round(busy / max(sent, 1) * 1e6, 1), "download_item_us": round(dl, 1)}
    finally:
        link.close()
        sink.close()


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="python -m firmware_py.bench.link", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = parse(p, argv)
    r = run()
    if args.json:
        print(json.dumps(r))
    else:
        for k, v in r.items():
            print(f"{k:>24}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
