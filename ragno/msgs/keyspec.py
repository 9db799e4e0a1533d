"""Key-expression specs and QoS profiles: the types behind the generated ragno.msgs.keys."""

from __future__ import annotations

from dataclasses import dataclass, field

ROOT = "ragno"


@dataclass(frozen=True)
class QoS:
    reliability: str = "reliable"  # reliable | best_effort
    priority: str = "data"  # zenoh.Priority name, lower case
    express: bool = False
    congestion: str = "drop"  # drop | block


@dataclass(frozen=True)
class KeySpec:
    """One entry of schemas/keys.yaml."""

    name: str
    template: str  # relative to ragno/<robot>/
    type_name: str  # protobuf full name, or liveliness / queryable
    qos: QoS = field(default_factory=QoS)
    rate_hz: float = 0.0
    producer: str = ""
    consumers: tuple[str, ...] = ()
    max_bytes: int = 0  # the largest payload a receiver decodes (0: no bound)

    def expr(self, robot: str, service: str | None = None) -> str:
        """The concrete key expression for a robot (and service, for per-service keys)."""
        if not robot or "/" in robot or "*" in robot:
            raise ValueError(f"bad robot name {robot!r}: one path segment, no wildcards")
        rel = self.template
        if "{service}" in rel:
            if not service:
                raise ValueError(f"key {self.name} needs a service name")
            rel = rel.replace("{service}", service)
        return f"{ROOT}/{robot}/{rel}"

    def wildcard(self, robot: str) -> str:
        """Key expression matching this key for every service (e.g. health/*)."""
        return f"{ROOT}/{robot}/{self.template.replace('{service}', '*')}"

    @property
    def per_service(self) -> bool:
        return "{service}" in self.template


def all_keys(robot: str) -> str:
    """Everything one robot publishes (the recorder's subscription)."""
    return f"{ROOT}/{robot}/**"
