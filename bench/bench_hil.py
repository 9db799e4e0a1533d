"""HIL figures: simulated seconds per wall second of the seven cores, and order-to-pulse latency.

Speed (rtf = simulated s / wall s, the harness unpaced):
  rtf_7cores_idle      master + six legs, no serial traffic (the firmware idles);
  rtf_7cores_traffic   the same with a SET_REFS and a STATE_REQUEST every 20 ms, as
                       the bridge sends them (the master relays, the legs pulse);
  rtf_master_only      the master alone (no legs wired), same traffic;
  rtf_quantum_<q>us    7 cores with traffic at lockstep quantum q (default 5 us);
  rtf_coupled          7 cores with traffic + the MuJoCo physics (services/hil/coupling.py
                       Coupling, 2 ms sync), i.e. what `ragno hil` runs.
Latency (simulated time): a SET_REFS changes all 18 references by 200 us, at a random
phase of the leg controllers' 20 ms servo frames; figure = end of the last changed pulse
on the leg pins minus the time the frame's last byte arrived at the master's UART
(latency_ms_*); add the frame's 4.25 ms on the wire for "from the first byte".
jitter_us_max: the largest deviation of a steady pulse from its reference.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import serial  # noqa: E402
from ragno.services.hil import harness as hh  # noqa: E402

from ragno.link import protocol as sp  # noqa: E402


class Host:
    """The bridge's side of the pty, stepped with the harness."""

    def __init__(self, h: hh.Harness):
        self.h = h
        self.port = serial.Serial(h.pty, sp.BAUD, timeout=0)
        self.seq = 0

    def send(self, frame_cls, **fields) -> None:
        self.seq = (self.seq + 1) & 0xFF
        self.port.write(frame_cls(seq=self.seq, **fields).encode())

    def drain(self) -> None:
        self.port.read(65536)

    def refs(self, pulses) -> None:
        self.send(sp.SetRefs, pulses_us=[int(p) for p in pulses], modes=[0] * 6)


LEG_ELF = hh.LEG_ELF


def run_speed(
    seconds: float, legs: int = 6, quantum_us: int = 10, traffic: bool = True, sync_us: int = 10000
) -> float:
    inputs = hh.Inputs()
    with hh.Harness(legs=legs, quantum_us=quantum_us, sync_us=sync_us, leg_elf=LEG_ELF) as h:
        host = Host(h)
        every = max(1, int(round(0.02 / h.sync_s)))
        n = int(round(seconds / h.sync_s))
        t0 = time.perf_counter()
        for k in range(n):
            if traffic and k % every == 0:
                host.refs(1500 + 100 * np.sin(k * 0.05 + np.arange(18)))
                host.send(sp.StateRequest)
            h.step(inputs)
            host.drain()
        wall = time.perf_counter() - t0
        return seconds / wall


def run_coupled(seconds: float) -> float:
    from ragno.services.hil.coupling import Coupling
    from ragno.services.hil.settings import HilSettings

    from ragno.scenario import parse_scenario
    from ragno.twin.settings import DEFAULT_SCENARIO

    tmp = tempfile.TemporaryDirectory(prefix="bench-hil-")
    c = Coupling(
        HilSettings(realtime_factor=0.0, run_dir=tmp.name),
        parse_scenario(DEFAULT_SCENARIO, "<flat>"),
    )
    c.start()
    try:
        host = Host(c.harness)
        from ragno.robot import kinematics

        stand = kinematics.angles_to_pulses_us(kinematics.standing_joints())
        every = int(round(0.02 / c.sync_s))
        n = int(round(seconds / c.sync_s))
        t0 = time.perf_counter()
        for k in range(n):
            if k % every == 0:
                host.refs(stand)
                host.send(sp.StateRequest)
            c.step()
            host.drain()
        return seconds / (time.perf_counter() - t0)
    finally:
        c.close()
        tmp.cleanup()


def run_latency(trials: int, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    inputs = hh.Inputs()
    lat, jitter = [], 0.0
    with hh.Harness(sync_us=500, leg_elf=LEG_ELF) as h:
        host = Host(h)
        a = np.full(18, 1400.0)
        b = a + 200.0
        cur = a
        host.refs(cur)
        h.run_for(0.1, inputs)
        for i in range(trials):
            h.run_for(float(rng.uniform(0.0, 0.02)) + 0.02, inputs)  # random frame phase
            jitter = max(jitter, float(np.max(np.abs(h.report.widths_us - cur))))
            cur = b if i % 2 == 0 else a
            before = h.report.changed_t.copy()
            host.refs(cur)
            end = h.report.t + 0.1
            while h.report.t < end:
                r = h.step(inputs)
                done = np.all(np.abs(r.widths_us - cur) < 20) and np.all(r.changed_t != before)
                if done:
                    break
            else:
                raise RuntimeError(f"trial {i}: the pulses did not follow ({r.widths_us})")
            lat.append(float(np.max(r.changed_t) - r.rx_t))
            host.drain()
    ms = np.array(lat) * 1000.0
    return {
        "latency_ms_min": round(float(ms.min()), 2),
        "latency_ms_median": round(float(np.median(ms)), 2),
        "latency_ms_p95": round(float(np.percentile(ms, 95)), 2),
        "latency_ms_max": round(float(ms.max()), 2),
        "frame_on_wire_ms": round(sp.SetRefs.SIZE * 10 / sp.BAUD * 1000, 2),
        "latency_trials": trials,
        "jitter_us_max": round(jitter, 3),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_hil", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated s per speed figure")
    ap.add_argument("--trials", type=int, default=40, help="latency trials")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--no-physics", action="store_true", help="skip rtf_coupled (MuJoCo)")
    ap.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="speed figures: the median of this many runs (a shared machine)",
    )
    ap.add_argument("--leg-elf", help="another ATmega8 image (default firmware/build/leg.elf)")
    ap.add_argument("--latency-only", action="store_true", help="only the latency figures")
    args = ap.parse_args(argv)
    global LEG_ELF
    if args.leg_elf:
        LEG_ELF = Path(args.leg_elf)
    if hh.tools_missing():
        print(f"bench_hil: {hh.SKIP_REASON}", file=sys.stderr)
        return 2
    hh.build()
    s = args.seconds
    out: dict = {"cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2)}

    def median(fn, *a, **kw) -> float:
        return round(float(np.median([fn(*a, **kw) for _ in range(max(1, args.repeat))])), 3)

    if not args.latency_only:
        out["rtf_7cores_idle"] = median(run_speed, s, traffic=False)
        out["rtf_7cores_traffic"] = median(run_speed, s)
        out["rtf_master_only"] = median(run_speed, s, legs=0)
        for q in (2, 10, 20, 50):
            out[f"rtf_quantum_{q}us"] = median(run_speed, s, quantum_us=q)
        if not args.no_physics:
            out["rtf_coupled"] = median(run_coupled, s)
    out.update(run_latency(args.trials))
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:24} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
