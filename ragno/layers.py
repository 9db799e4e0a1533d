"""The direction of dependencies, declared once: a module imports only from its own package,
from packages of lower layers, and (services) never from another service.

tests/test_layers.py reads the imports of every module under ragno/ and services/ and
fails on an upward or sideways import; docs/overview.md shows this table.
"""

from __future__ import annotations

# Lowest first. Packages in one layer do not import each other.
LAYERS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    (
        "contracts",
        ("ragno", "ragno.config", "ragno.msgs", "ragno.scenario"),
        "typed settings, generated messages and the key registry, the scenario format",
    ),
    ("model", ("ragno.robot",), "robot geometry, kinematics, stability, ground-plane geometry"),
    (
        "runtime",
        ("ragno.runtime", "ragno.link"),
        "the node runtime on Zenoh; the serial link's frames and their messages",
    ),
    (
        "engines",
        ("ragno.gait", "ragno.twin", "ragno.record", "ragno.view", "ragno.nav"),
        "the gait engine, the MuJoCo robot, MCAP recording, the live views (Rerun, Foxglove), "
        "navigation (visual odometry, fusion; the map and path search)",
    ),
    ("launch", ("ragno.launch",), "compose.yaml as local processes, a Zenoh router"),
    (
        "experiment",
        ("ragno.experiment", "ragno.bringup"),
        "scenarios run on the stack, their metrics, the demo; the robot's bring-up",
    ),
    (
        "services",
        ("ragno.services",),
        "one process each; a service imports the library, never another service",
    ),
    ("cli", ("ragno.cli",), "the `ragno` command (services are named, not imported)"),
)


def package_of(module: str) -> str | None:
    """The LAYERS package a module belongs to (the longest matching prefix)."""
    best = None
    for _, packages, _ in LAYERS:
        for p in packages:
            if (module == p or module.startswith(p + ".")) and (best is None or len(p) > len(best)):
                best = p
    return best


def layer_of(package: str) -> int:
    for i, (_, packages, _) in enumerate(LAYERS):
        if package in packages:
            return i
    raise KeyError(package)
