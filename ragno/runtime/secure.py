"""Secure mode: mutual TLS to the router, and its access-control policy from the key registry.

`RAGNO_SECURE_DIR=DIR` (or `--secure DIR`) holds what `ragno secure init DIR` wrote: the
certificate authority (`ca.pem`) and one certificate and key per role (`<role>.pem`,
`<role>.key`; the certificate's common name is the role). In secure mode every process is a
client of the router over `tls/` with its role's certificate (mutual TLS: the router checks
it against the CA), the TLS link protocol only, multicast and gossip scouting off, and
nothing listens but the router. The router enforces Zenoh's `access_control` with
`default_permission: deny`, built here from `ragno.msgs.access` (generated from
schemas/keys.yaml): a role may publish, serve, declare or subscribe only where the registry
says. docs/security.md is the policy table and the known gaps.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from ragno.config import ConfigError
from ragno.msgs.access import POLICY, ROLES

ENV_DIR = "RAGNO_SECURE_DIR"
ENV_ROLE = "RAGNO_SECURE_ROLE"
CA_CERT = "ca.pem"
CA_KEY = "ca.key"
ROUTER_ROLE = "router"
# The one link protocol of secure mode; `tcp/` endpoints are taken as `tls/` on the same
# host and port, so compose.yaml and RAGNO_ZENOH_CONNECT work unchanged.
TLS = "tls"
DEFAULT_CONNECT = f"{TLS}/localhost:7447"
# Every robot name is one key segment: ragno/<robot>/...
PREFIX = "ragno/*/"
# What the router sends to an authenticated client. Safe to allow on everything: a
# client gets data only for the subscriptions, queries and tokens the ingress rules
# let it declare.
EGRESS_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
# What "may put" and "may subscribe" grant, per kind of key (ingress, at the router).
GRANTS = {
    "data": (("put",), ("declare_subscriber",)),
    "liveliness": (("liveliness_token",), ("declare_liveliness_subscriber", "liveliness_query")),
    "queryable": (("declare_queryable", "reply"), ("query",)),
}


def cert_path(directory: str | os.PathLike, role: str) -> Path:
    return Path(directory) / f"{role}.pem"


def key_path(directory: str | os.PathLike, role: str) -> Path:
    return Path(directory) / f"{role}.key"


def check_dir(directory: str, role: str) -> None:
    """A clear error unless `directory` holds the CA and `role`'s certificate and key,
    the key readable by its owner only."""
    hint = f"(create them with `ragno secure init {directory}`)"
    if role not in ROLES:
        raise ConfigError(
            f"secure mode: role {role!r} is not one of {', '.join(ROLES)} "
            f"({ENV_ROLE}, or the service's name)"
        )
    if not Path(directory).is_dir():
        raise ConfigError(f"secure mode: {directory} is not a directory {hint}")
    for path in (Path(directory) / CA_CERT, cert_path(directory, role), key_path(directory, role)):
        if not path.is_file():
            raise ConfigError(f"secure mode: {path} is missing {hint}")
    mode = key_path(directory, role).stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            f"secure mode: {key_path(directory, role)} is readable by others "
            f"(mode {stat.S_IMODE(mode):o}; chmod 600 it)"
        )


def tls_endpoint(endpoint: str) -> str:
    """`tcp/h:p` -> `tls/h:p`; `tls/...` as is; any other protocol is an error."""
    proto, _, rest = endpoint.partition("/")
    if proto in ("tcp", TLS):
        return f"{TLS}/{rest}"
    raise ConfigError(f"secure mode: endpoint {endpoint!r} is not tls/ (the only link allowed)")


def normalize(opts) -> None:
    """A NodeOptions in secure mode: every endpoint tls/, peers become clients of the
    router (nothing but the router listens), `tls/localhost:7447` when none is given."""
    opts.connect = [tls_endpoint(e) for e in opts.connect]
    opts.listen = [tls_endpoint(e) for e in opts.listen]
    opts.multicast = False
    if opts.mode == "router":
        return
    if opts.listen:
        raise ConfigError(
            f"secure mode: only the router listens (listen={opts.listen}); "
            "connect to it with RAGNO_ZENOH_CONNECT=tls/host:7447"
        )
    opts.mode = "client"
    opts.connect = opts.connect or [DEFAULT_CONNECT]


def _insert(conf, path: str, value: Any) -> None:
    conf.insert_json5(path, json.dumps(value))


def apply(conf, directory: str, role: str, router: bool) -> None:
    """Make a zenoh.Config secure for `role`: TLS only, mutual, no scouting; on the router
    also its listening certificate and the access-control policy."""
    d = Path(directory).resolve()
    tls = {
        "root_ca_certificate": str(d / CA_CERT),
        "enable_mtls": True,
        "connect_private_key": str(key_path(d, role)),
        "connect_certificate": str(cert_path(d, role)),
        "verify_name_on_connect": True,
    }
    if router:
        tls["listen_private_key"] = str(key_path(d, role))
        tls["listen_certificate"] = str(cert_path(d, role))
    _insert(conf, "transport/link/tls", tls)
    _insert(conf, "transport/link/protocols", [TLS])
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "scouting/gossip/enabled", False)
    if router:
        _insert(conf, "access_control", access_control())


def _exprs(template: str, role: str) -> str:
    """A registry key template as the key expression one role's rule names."""
    return PREFIX + template.replace("{service}", role)


def grants(role: str) -> dict[str, list[str]]:
    """message -> key expressions `role` may send it on (ingress at the router)."""
    out: dict[str, list[str]] = {}
    data_subs = [n for n, (_, kind, _, sub) in POLICY.items() if kind == "data" and role in sub]
    everything = len(data_subs) == sum(1 for p in POLICY.values() if p[1] == "data")
    for template, kind, put, sub in POLICY.values():
        may_put, may_sub = GRANTS[kind]
        for who, messages in ((put, may_put), (sub, may_sub)):
            if role in who:
                expr = _exprs(template, "*")
            elif "self" in who:
                expr = _exprs(template, role)
            else:
                continue
            for m in messages:
                out.setdefault(m, []).append(expr)
    if everything:
        # The recorder and the views subscribe to ragno/<robot>/** at once: a wildcard
        # declaration is allowed only when one rule's key expression includes it.
        out["declare_subscriber"] = [PREFIX + "**"]
    return {m: sorted(set(e)) for m, e in out.items()}


def access_control() -> dict:
    """Zenoh's `access_control` section for the router, default deny, from POLICY."""
    clients = [r for r in ROLES if r != ROUTER_ROLE]
    rules: list[dict] = [
        {
            "id": "to-clients",
            "messages": list(EGRESS_MESSAGES),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["ragno/**"],
        }
    ]
    subjects = [{"id": r, "cert_common_names": [r], "link_protocols": [TLS]} for r in clients]
    policies = [{"id": "clients", "rules": ["to-clients"], "subjects": clients}]
    for role in clients:
        ids = []
        for message, exprs in grants(role).items():
            rule_id = f"{role}-{message}"
            rules.append(
                {
                    "id": rule_id,
                    "messages": [message],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": exprs,
                }
            )
            ids.append(rule_id)
        if ids:
            policies.append({"id": role, "rules": ids, "subjects": [role]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
