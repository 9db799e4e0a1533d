"""`ragno secure init DIR`: the certificates of the secure mode (mutual TLS, access control)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ragno.msgs.access import ROLES

# Where compose.yaml mounts the secure directory into the zenohd container.
ZENOHD_DIR = "/etc/ragno/secure"
ZENOHD_CONFIG = "zenohd.json5"


def register(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Secure mode: `init DIR` writes a certificate authority and one certificate and key "
        f"per role ({', '.join(ROLES)}); then RAGNO_SECURE_DIR=DIR (or --secure DIR) makes "
        "every ragno process and `ragno up` use mutual TLS and the router enforce the access "
        "policy of schemas/keys.yaml (docs/security.md)."
    )
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    init = sub.add_parser("init", help="create the CA and the role certificates in DIR")
    init.add_argument("dir", metavar="DIR", help="a new or empty directory (mode 0700)")
    init.add_argument(
        "--router-host",
        action="append",
        default=[],
        metavar="NAME|IP",
        help="a host name or address the router is reached by (repeatable; localhost, "
        "127.0.0.1, ::1, router and this host's name are always in)",
    )
    policy = sub.add_parser("policy", help="print the router's access_control section (JSON)")
    policy.add_argument("--indent", type=int, default=2)


def zenohd_config(directory: str) -> dict:
    """A zenohd configuration: TLS only, mutual, no scouting, the access policy; paths as
    compose.yaml mounts `directory` (ZENOHD_DIR)."""
    from ragno.runtime.secure import CA_CERT, ROUTER_ROLE, TLS, access_control

    d = ZENOHD_DIR
    return {
        "mode": "router",
        "listen": {"endpoints": [f"{TLS}/0.0.0.0:7447"]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": [TLS],
                "tls": {
                    "root_ca_certificate": f"{d}/{CA_CERT}",
                    "listen_private_key": f"{d}/{ROUTER_ROLE}.key",
                    "listen_certificate": f"{d}/{ROUTER_ROLE}.pem",
                    "enable_mtls": True,
                },
            }
        },
        "access_control": access_control(),
    }


def _init(args: argparse.Namespace) -> int:
    from ragno.runtime.certs import InitError, init

    try:
        written = init(args.dir, args.router_host, progress=lambda r: print(f"  {r}"))
    except InitError as exc:
        print(f"ragno secure init: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"ragno secure init: cannot write {args.dir}: {exc}", file=sys.stderr)
        return 1
    (Path(args.dir) / ZENOHD_CONFIG).write_text(json.dumps(zenohd_config(args.dir), indent=2))
    print(
        f"wrote {len(written)} files to {args.dir} (keys mode 0600) and {ZENOHD_CONFIG}; "
        f"use it with RAGNO_SECURE_DIR={args.dir} (docs/security.md)"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    if args.action == "init":
        return _init(args)
    from ragno.runtime.secure import access_control

    print(json.dumps(access_control(), indent=args.indent))
    return 0
