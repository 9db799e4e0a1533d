"""The stack part of `make demo`: walk the demo's scenarios on the sim, record MCAP and Rerun."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ragno import REPO
from ragno.experiment.runner import Progress, run_scenario
from ragno.launch.launcher import find_compose_file
from ragno.scenario import load_scenario


def _size(path: Path) -> str:
    if not path.exists():
        return "missing"
    n = path.stat().st_size
    return f"{n / 1e6:.1f} MB" if n > 1e5 else f"{n / 1e3:.1f} kB"


# The demo's parts: (scenario file, stem of its recording, log and view), in order.
PARTS = (("demo.yaml", "session"), ("demo-step-up.yaml", "step-up"))


def run_demo(out_dir: str | None = None, parts=PARTS) -> int:
    """Each part on the stack in lockstep, one after the other; 0 when every part is whole."""
    out = Path(out_dir or REPO / "runs" / time.strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    ok = True
    for number, (file, stem) in enumerate(parts, start=2):
        ok = _run_part(number, REPO / "scenarios" / file, out, stem) and ok
    if not ok:
        print("demo: something is missing or the robot fell; see the log above", file=sys.stderr)
    return 0 if ok else 1


def _run_part(number: int, scenario: Path, out: Path, stem: str) -> bool:
    """One scenario on the stack, recorded; prints its summary and files; True when whole."""
    from ragno.record import mcap_io

    mcap, rrd = out / f"{stem}.mcap", out / f"{stem}.rrd"
    log_path = out / ("services.log" if stem == "session" else f"{stem}.log")
    sc = load_scenario(scenario)
    print(
        f"\n== {number}. the stack on the simulator: {sc.name} ({sc.duration:g} s sim, lockstep)",
        flush=True,
    )
    print(f"   {sc.description}" if sc.description else "", flush=True)
    print(f"   services' output: {log_path}", flush=True)
    with open(log_path, "w") as log:
        metrics = run_scenario(
            sc,
            lockstep=True,
            compose_file=str(find_compose_file()),
            log=log,
            extra_services={
                "recorder": ["ragno", "record", "--out", str(mcap)],
                "viewer": ["ragno", "view", "--save", str(rrd)],
            },
            progress=Progress(every=3.0, stream=sys.stdout),
        )
    summary = mcap_io.summary(mcap)
    rows = _summary_rows(metrics, summary)
    width = max(len(k) for k, _ in rows)
    print(f"\n== summary of {sc.name}")
    for k, v in rows:
        print(f"   {k:<{width}}  {v}")
    print("\n== files")
    print(f"   MCAP recording  {mcap}  ({_size(mcap)})  - Foxglove, or `rerun {mcap.name}`")
    print(f"   Rerun view      {rrd}  ({_size(rrd)})  - `rerun {rrd}`")
    print(f"   services' log   {log_path}")
    return summary is not None and rrd.exists() and not metrics["fell"]


def _summary_rows(metrics: dict, summary) -> list[tuple[str, str]]:
    """(label, value) of the run's figures and the recording's size."""
    fp = metrics["final_pose"]
    clear = metrics.get("min_body_clearance_m")
    speeds = f"{metrics['mean_speed_mps']:.3f} / {metrics['steady_speed_mps']:.3f} m/s"
    recorded = (
        f"{summary.messages} on {len(summary.per_topic)} channels"
        if summary
        else "file not finished"
    )
    return [
        ("distance walked", f"{metrics['distance_m']:.3f} m"),
        ("mean / steady speed", speeds),
        ("final pose", f"x {fp['x']:+.3f} m, y {fp['y']:+.3f} m, yaw {fp['yaw_deg']:+.1f} deg"),
        ("max body tilt", f"{metrics['max_tilt_deg']:.1f} deg"),
        ("min stability margin", f"{metrics['min_stability_margin_m']} m"),
        ("fell", str(metrics["fell"])),
        ("body's least clearance", "-" if clear is None else f"{clear * 1000:.1f} mm"),
        ("gait switches", f"{metrics['gait_switches']} (final {metrics['final_gait']})"),
        ("supply current (est.)", f"{metrics['supply_current_a']} A"),
        ("real-time factor", f"{metrics['rtf']:.2f}"),
        ("recorded messages", recorded),
    ]
