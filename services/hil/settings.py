"""The hil service's settings: the shared physics plus the harness, the firmware and the bridge."""

from __future__ import annotations

from dataclasses import dataclass

from ragno.config import param
from ragno.twin.settings import PhysicsSettings


@dataclass
class HilSettings(PhysicsSettings):
    """`ragno hil`: the shared physics settings, the harness, the firmware images, the bridge."""

    sync_ms: float = param(
        2.0, min=1.0, max=100.0, help="harness <-> physics exchange period (simulated ms)"
    )
    quantum_us: int = param(5, min=1, max=50, help="lockstep quantum of the seven cores, us")
    lockstep_repeat: float = param(
        0.1,
        min=0.01,
        max=60.0,
        help="lockstep: once the gait has answered, republish an unanswered clock this "
        "often (wall s; before: lockstep_resend)",
    )
    run_dir: str = param(
        "",
        help="folder of this run: the pty link DIR/tty and the harness "
        "log (empty: /tmp/ragno-hil-<robot>)",
    )
    master_elf: str = param("", help="ATmega128 image (empty: firmware/build/master.elf)")
    leg_elf: str = param("", help="ATmega8 image (empty: firmware/build/leg.elf)")
    board: str = param("", help="board file: pins and ADC channels (empty: hil/board.conf)")
    build: bool = param(True, help="make -C hil and the firmware images first")
    bridge: bool = param(
        True,
        help="run `ragno bridge --device DIR/tty` as a child, so the "
        "robot contract (state/*, cmd/joints) is served over the pty "
        "(--no-bridge: a separate bridge service opens the pty)",
    )
    bridge_calibration: str = param(
        "", help="the child bridge's calibration file (empty: the bridge's defaults)"
    )
    bridge_poll_hz: float = param(
        50.0, min=1.0, max=500.0, help="the child bridge's STATE_REQUEST rate (wall Hz)"
    )
    bridge_timeout_ms: float = param(
        500.0,
        min=10.0,
        max=5000.0,
        help="the child bridge's reply timeout (wall ms): the "
        "simulated link is slower than real time and pauses",
    )
    boot_wait_s: float = param(
        30.0,
        min=0.0,
        max=600.0,
        help="power-on: run the firmware (physics still) until the "
        "bridge has configured it, at most this long (wall s; 0: no "
        "wait); sim time starts after it",
    )
    # Faults for bring-up tests (ragno doctor, ragno calibrate; docs/hardware.md).
    horn_offsets_us: list[float] = param(
        [],
        help="fault: 18 servo horn offsets, us (servo 3*leg+joint; the joint sits where a "
        "pulse that much shorter would put it); empty: none",
    )
    reversed_servos: list[int] = param([], help="fault: servos (0..17) mounted reversed")
    swap_cs: list[int] = param(
        [], help="fault: two legs (0..5) wired to each other's chip select, e.g. 0,3"
    )
    dead_legs: list[int] = param([], help="fault: legs (0..5) whose controller never answers")
    serial_link_down: bool = param(
        False,
        help="fault, settable while running: the serial cable pulled (the pty closes under "
        "the bridge; false again: a fresh pty at the same path)",
    )
