"""The plant link over serial devices: plant and firmware each open a pseudo-terminal (pyserial, through the
pymavlink connection string ``/dev/pts/N,115200``), and the test joins the two master sides byte for byte.

A byte stream, unlike UDP, splits and joins frames anywhere: the framer must reassemble them. Lockstep must
advance exactly as over UDP: every state answered, none duplicated.
"""
from __future__ import annotations

import os
import re
import select
import threading
import tty

from tests.conftest import PYTHON, free_udp_port


class PtyBridge:
    """Two pseudo-terminal pairs whose master sides are joined by a thread: slave A <-> slave B."""

    def __init__(self):
        self.ma, self.sa = os.openpty()
        self.mb, self.sb = os.openpty()
        for fd in (self.sa, self.sb):
            tty.setraw(fd)
        self.path_a, self.path_b = os.ttyname(self.sa), os.ttyname(self.sb)
        self.bytes = 0
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        peer = {self.ma: self.mb, self.mb: self.ma}
        while not self._stop:
            ready, _, _ = select.select([self.ma, self.mb], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                self.bytes += len(data)
                view = memoryview(data)
                while view:
                    n = os.write(peer[fd], view)
                    view = view[n:]

    def close(self):
        self._stop = True
        self._thread.join(2)
        for fd in (self.ma, self.mb, self.sa, self.sb):
            os.close(fd)


def test_lockstep_over_serial_ptys(spawn):
    bridge = PtyBridge()
    try:
        plant = spawn([PYTHON, "-m", "sitl", "--listen", f"{bridge.path_a},115200", "--max-time", "10",
                       "--quiet"], name="sitl")
        fw = spawn([PYTHON, "-m", "firmware_py", "--sim", f"{bridge.path_b},115200",
                    "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--arm", "--mode", "ALT_HOLD"], name="fw")
        assert plant.popen.wait(60) == 0, plant.output() + fw.output()
        summary = plant.output()
        m = re.search(r"finished at t=([\d.]+) s, (\d+) steps, \d+ retries, bad: (\d+) crc, (\d+) garbage", summary)
        assert m, summary
        assert float(m.group(1)) == 10.0 and int(m.group(2)) == 500
        assert m.group(3) == "0" and m.group(4) == "0"
        assert fw.stop() == 0
        out = fw.log_path.read_text()
        rx = int(re.search(r"plant rx (\d+)", out).group(1))
        assert rx >= 501 and "bad 0" in out, out
        assert bridge.bytes > 500 * 200          # ODOMETRY (247 bytes a frame) and replies went through the ptys
    finally:
        bridge.close()
