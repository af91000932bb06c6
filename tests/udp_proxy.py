"""A loss-injecting UDP relay between the autopilot and the plant (a test utility, run as its own process).

    python tests/udp_proxy.py --listen 127.0.0.1:A --to 127.0.0.1:B --loss 0.05 --seed 1

Datagrams arriving on A (from the autopilot, whose address is learned from its first datagram) are forwarded to
B from a second socket; datagrams coming back to that socket (from the plant) go to the autopilot. Each one is
dropped with probability ``--loss``, independently per direction, from a seeded generator. On SIGINT/SIGTERM it
prints one line of counters and exits 0.
"""
from __future__ import annotations

import argparse
import random
import select
import signal
import socket
import sys


def _addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="udp_proxy")
    ap.add_argument("--listen", required=True, help="HOST:PORT the autopilot sends to")
    ap.add_argument("--to", required=True, help="HOST:PORT of the plant")
    ap.add_argument("--loss", type=float, default=0.0, help="drop probability per datagram, each direction")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if not 0.0 <= args.loss < 1.0:
        print("udp_proxy: --loss must be in [0, 1)", file=sys.stderr)
        return 2
    rng_up = random.Random(args.seed)
    rng_down = random.Random(args.seed + 1000)
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(_addr(args.listen))
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    plant = _addr(args.to)
    autopilot = None
    counts = {"up": 0, "up_dropped": 0, "down": 0, "down_dropped": 0}
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print(f"udp_proxy: {args.listen} <-> {args.to}, loss {args.loss:g}", flush=True)
    while not stop:
        try:
            ready, _, _ = select.select([a, b], [], [], 0.1)
        except InterruptedError:
            continue
        for s in ready:
            try:
                data, src = s.recvfrom(65536)
            except (BlockingIOError, ConnectionRefusedError):
                continue
            if s is a:
                autopilot = src
                counts["up"] += 1
                if rng_up.random() < args.loss:
                    counts["up_dropped"] += 1
                    continue
                try:
                    b.sendto(data, plant)
                except ConnectionRefusedError:
                    pass
            else:
                counts["down"] += 1
                if autopilot is None or rng_down.random() < args.loss:
                    counts["down_dropped"] += 1
                    continue
                try:
                    a.sendto(data, autopilot)
                except ConnectionRefusedError:
                    pass
    print("udp_proxy: " + ", ".join(f"{k} {v}" for k, v in counts.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
