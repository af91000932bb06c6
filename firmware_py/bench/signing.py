"""What MAVLink 2 signing costs: ``python -m firmware_py.bench --signing [--json] [--quick]`` (``run()`` returns
the figures as a dict).

- ``lockstep``: the Table 1 mission in lockstep (as the ``lockstep`` part: plant and autopilot processes on one
  CPU, telemetry on the ground-station link at the default rates), alternately without and with signing on the
  ground-station link (``--signing-passphrase``: every frame the vehicle sends is signed, the mission set-up
  from a signing ``auv-gcs`` client verified); ``cost_percent`` is 100 * (1 - signed / unsigned) of the median
  real-time factors, the target at most 10 %. Pairs alternate so that a change of the host's other load falls on
  both; on a shared host single runs vary by more than the cost itself, which is why the medians are compared,
  and why ``cpu_cost_percent`` is given too: the autopilot process's own CPU time per run, signed against
  unsigned (the plant's is the same in both, so this bounds what signing can cost the pair from above, and it
  depends far less on the host's other load than the pace does); the target is met when both are within 10 %.
  ``signing_share_percent``: the signatures' own time (frames per vehicle second times the extra framing time
  per frame) as a share of the wall time a vehicle second takes unsigned.
- ``per_frame_us``: in process, the cost of one frame: framing a telemetry message without and with its
  signature (``fastpack``), and judging a signed frame (``Signing.check``: SHA-256 and the stream table).
"""
from __future__ import annotations

import hashlib
import json
import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["run", "format_table", "lockstep_pair", "per_frame_us", "TARGET_PERCENT"]

TARGET_PERCENT = 10.0
PASSPHRASE = "bench-signing"


def _lockstep_once(signed: bool, sim_s: float, workdir: Path, cpu: int | None, tag: str) -> dict:
    """One Table 1 run in lockstep: the autopilot's real-time factor, the ground-station link task's mean time
    per run and the messages it sent per vehicle second."""
    from firmware_py.bench.loop import FORCE_ARM, PY, _Child, _free_port
    from gcs.client import VehicleClient
    from gcs.missions import load_mission, table1_path
    from gcs.missions.model import Home
    from pymavlink import mavutil
    mavlink = mavutil.mavlink

    plant_port, gcs_port = _free_port(), _free_port()
    pj = workdir / f"lockstep-{tag}.json"
    fw_args = [PY, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{plant_port}", "--gcs",
               f"udpout:127.0.0.1:{gcs_port}", "--controller", "pid", "--perf-json", str(pj)]
    if signed:
        fw_args += ["--signing-passphrase", PASSPHRASE]
    plant_args = [PY, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{plant_port}", "--max-time", str(sim_s), "--quiet"]
    if cpu is not None:
        fw_args += ["--cpu", str(cpu)]
        plant_args += ["--cpu", str(cpu)]
    key = hashlib.sha256(PASSPHRASE.encode()).digest() if signed else None
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}", signing_key=key)
    fw = _Child(fw_args, workdir, f"fw-{tag}")
    plant = None
    try:
        gcs.wait_heartbeat(timeout_s=30)
        mission = load_mission(table1_path())
        gcs.upload_mission(mission, mission.home or Home(38.40, -9.30))
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_ARM)
        gcs.set_mode("AUTO")
        gcs.close()
        plant = _Child(plant_args, workdir, f"sitl-{tag}")
        plant.popen.wait(sim_s + 120)
    finally:
        gcs.close()
        if plant is not None:
            plant.stop()
        fw.stop()
    d = json.loads(pj.read_text())
    if signed and not d["signing"]["active"]:
        raise RuntimeError("the signed run did not sign")
    vehicle_s = d["last_tick_t_s"] - d["first_tick_t_s"]
    return {"realtime_factor": float(d["realtime_factor"]), "gcs_link_avg_us": float(d["tasks"][1]["avg_us"]),
            "fw_cpu_s": float(d["cpu_s"]),
            "gcs_msgs_per_vehicle_s": d["gcs"]["tx_msgs"] / vehicle_s if vehicle_s > 0 else 0.0}


def lockstep_pair(sim_s: float, workdir: Path, cpu: int | None, k: int) -> tuple[dict, dict]:
    """(unsigned, signed) runs of one pair, in alternating order."""
    first_signed = k % 2 == 1
    a = _lockstep_once(first_signed, sim_s, workdir, cpu, f"{k}a")
    b = _lockstep_once(not first_signed, sim_s, workdir, cpu, f"{k}b")
    return (b, a) if first_signed else (a, b)


def per_frame_us(n: int = 20000) -> dict:
    """Microseconds per frame: framing without and with signing, and verifying a signed frame."""
    from pymavlink.dialects.v20 import common as mavlink

    from firmware_py.link import fastpack as fp
    from auv_common.signing import Signing

    key = hashlib.sha256(PASSPHRASE.encode()).digest()

    class Sink:
        def __init__(self):
            self.mav = mavlink.MAVLink(None, 1, 1)

        def write(self, buf):
            pass

    plain, signed = Sink(), Sink()
    sg = Signing(key)
    sg.arm_sender(signed.mav, 0)
    out = {}
    for name, sink in (("frame_unsigned_us", plain), ("frame_signed_us", signed)):
        fs = fp.FastSender(sink)
        fs.pack(fp.ATTITUDE, 1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
        t0 = time.perf_counter()
        for i in range(n):
            fs.pack(fp.ATTITUDE, i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
        out[name] = (time.perf_counter() - t0) / n * 1e6
    tx = mavlink.MAVLink(None, 255, 190)
    sg.arm_sender(tx, 0)
    frames = [tx.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(tx) for _ in range(n)]
    rx = Signing(key)
    t0 = time.perf_counter()
    for f in frames:
        rx.check(f, 0)
    out["verify_us"] = (time.perf_counter() - t0) / n * 1e6
    assert rx.accepted == n
    return {k: round(v, 2) for k, v in out.items()}


def run(quick: bool = False, sim_s: float | None = None, pairs: int | None = None) -> dict:
    from auv_common.cpu import idlest_cpu
    sim_s = sim_s if sim_s is not None else (60.0 if quick else 600.0)
    pairs = pairs if pairs is not None else (1 if quick else 4)
    unsigned, signed = [], []
    with tempfile.TemporaryDirectory(prefix="fwbench-signing-") as tmp:
        cpu = idlest_cpu(0.5)
        for k in range(pairs):
            u, s = lockstep_pair(sim_s, Path(tmp), cpu, k)
            unsigned.append(u)
            signed.append(s)
    mu = statistics.median(r["realtime_factor"] for r in unsigned)
    ms = statistics.median(r["realtime_factor"] for r in signed)
    cost = 100.0 * (1.0 - ms / mu) if mu > 0 else 0.0
    cu = statistics.median(r["fw_cpu_s"] for r in unsigned)
    cs = statistics.median(r["fw_cpu_s"] for r in signed)
    cpu_cost = 100.0 * (cs / cu - 1.0) if cu > 0 else 0.0
    lu = statistics.median(r["gcs_link_avg_us"] for r in unsigned)
    ls = statistics.median(r["gcs_link_avg_us"] for r in signed)
    frames = per_frame_us(5000 if quick else 20000)
    msgs = statistics.median(r["gcs_msgs_per_vehicle_s"] for r in signed)
    # what the signatures alone add per vehicle second, against the wall time a vehicle second takes unsigned
    sign_us_per_vehicle_s = msgs * (frames["frame_signed_us"] - frames["frame_unsigned_us"])
    return {"sim_s": sim_s, "pairs": pairs, "cpu": cpu,
            "realtime_factor_unsigned": [round(r["realtime_factor"], 2) for r in unsigned],
            "realtime_factor_signed": [round(r["realtime_factor"], 2) for r in signed],
            "median_unsigned": round(mu, 2), "median_signed": round(ms, 2), "cost_percent": round(cost, 2),
            "fw_cpu_s_unsigned": [round(r["fw_cpu_s"], 3) for r in unsigned],
            "fw_cpu_s_signed": [round(r["fw_cpu_s"], 3) for r in signed],
            "cpu_cost_percent": round(cpu_cost, 2),
            "target_percent": TARGET_PERCENT, "target_met": cost <= TARGET_PERCENT and cpu_cost <= TARGET_PERCENT,
            "gcs_link_avg_us_unsigned": round(lu, 1), "gcs_link_avg_us_signed": round(ls, 1),
            "gcs_msgs_per_vehicle_s": round(msgs, 1),
            "signing_share_percent": round(100.0 * sign_us_per_vehicle_s * mu / 1e6, 2),
            "per_frame_us": frames}


def format_table(r: dict) -> str:
    f = r["per_frame_us"]
    return "\n".join([
        f"signing: lockstep Table 1, {r['pairs']} pair(s) of {r['sim_s']:g} s simulated, CPU {r['cpu']}",
        f"  real-time factor unsigned {r['realtime_factor_unsigned']} (median {r['median_unsigned']})",
        f"  real-time factor signed   {r['realtime_factor_signed']} (median {r['median_signed']})",
        f"  autopilot CPU per run unsigned {r['fw_cpu_s_unsigned']} s, signed {r['fw_cpu_s_signed']} s "
        f"(median +{r['cpu_cost_percent']:.1f} %)",
        f"  cost {r['cost_percent']:.1f} % of the pace, {r['cpu_cost_percent']:.1f} % of the autopilot's CPU time "
        f"(target <= {r['target_percent']:g} %, both: {'met' if r['target_met'] else 'NOT met'})",
        f"  GCS link task {r['gcs_link_avg_us_unsigned']} us unsigned, {r['gcs_link_avg_us_signed']} us signed "
        f"per run; {r['gcs_msgs_per_vehicle_s']} messages per vehicle second",
        f"  per frame: framing {f['frame_unsigned_us']} us unsigned, {f['frame_signed_us']} us signed; "
        f"verifying {f['verify_us']} us; the signatures alone: {r['signing_share_percent']} % of the unsigned "
        f"lockstep's wall time"])
