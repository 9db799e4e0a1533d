"""Secure mode without a network: certificates, the policy against the registry, options.

The router enforcing it over real links is tests/test_secure_netns.py.
"""

from __future__ import annotations

import stat
import subprocess

import pytest
import yaml
from conftest import RAGNO, REPO
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ragno.config import ConfigError
from ragno.launch.acl_log import DenialLog
from ragno.msgs.access import POLICY, ROLES
from ragno.runtime import secure
from ragno.runtime.certs import InitError, init
from ragno.runtime.options import NodeOptions

COMMANDERS = {"operator", "console", "planner", "foxglove", "run"}


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("sec") / "certs"
    init(d, ["10.1.2.3", "robot.lan"])
    return d


def _cert(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_init_writes_a_ca_and_a_certificate_per_role(certs):
    ca = _cert(certs / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for role in ROLES:
        cert = _cert(certs / f"{role}.pem")
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == role
        assert cert.issuer == ca.subject
        ca.verify_directly_issued_by(ca)
        cert.verify_directly_issued_by(ca)
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.CLIENT_AUTH in eku
        assert (ExtendedKeyUsageOID.SERVER_AUTH in eku) == (role == "router")
        usage = cert.extensions.get_extension_for_class(x509.KeyUsage).value
        assert usage.digital_signature and not usage.key_cert_sign
        mode = stat.S_IMODE((certs / f"{role}.key").stat().st_mode)
        assert mode == 0o600, (role, oct(mode))
    assert stat.S_IMODE((certs / "ca.key").stat().st_mode) == 0o600
    sans = _cert(certs / "router.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName
    )
    names = [str(n) for n in sans.value.get_values_for_type(x509.DNSName)]
    addrs = [str(a) for a in sans.value.get_values_for_type(x509.IPAddress)]
    assert {"localhost", "router", "robot.lan"} <= set(names)
    assert {"127.0.0.1", "10.1.2.3"} <= set(addrs)


def test_init_refuses_to_overwrite(certs, tmp_path):
    before = (certs / "gait.key").read_bytes()
    with pytest.raises(InitError, match="not overwriting"):
        init(certs)
    assert (certs / "gait.key").read_bytes() == before
    r = subprocess.run([RAGNO, "secure", "init", str(certs)], capture_output=True, text=True)
    assert r.returncode == 1 and "not overwriting" in r.stderr
    r = subprocess.run([RAGNO, "secure", "init", str(tmp_path / "new")], capture_output=True)
    assert r.returncode == 0 and (tmp_path / "new" / "zenohd.json5").is_file()


def test_a_key_others_can_read_is_refused(certs, tmp_path):
    secure.check_dir(str(certs), "gait")
    with pytest.raises(ConfigError, match="is missing"):
        secure.check_dir(str(tmp_path), "gait")
    with pytest.raises(ConfigError, match="not one of"):
        secure.check_dir(str(certs), "intruder")
    key = certs / "vision.key"
    key.chmod(0o644)
    try:
        with pytest.raises(ConfigError, match="readable by others"):
            secure.check_dir(str(certs), "vision")
    finally:
        key.chmod(0o600)


def test_secure_options_are_tls_clients_of_the_router(certs):
    env = {"RAGNO_SECURE_DIR": str(certs), "RAGNO_ZENOH_CONNECT": "tcp/10.0.0.2:7447"}
    opts = NodeOptions.from_env(env)
    assert opts.mode == "client" and opts.connect == ["tls/10.0.0.2:7447"]
    assert not opts.multicast
    assert NodeOptions.from_env({"RAGNO_SECURE_DIR": str(certs)}).connect == [
        secure.DEFAULT_CONNECT
    ]
    with pytest.raises(ConfigError, match="not tls/"):
        NodeOptions.from_env({**env, "RAGNO_ZENOH_CONNECT": "udp/10.0.0.2:7447"})
    with pytest.raises(ConfigError, match="only the router listens"):
        NodeOptions.from_env({**env, "RAGNO_ZENOH_LISTEN": "tcp/0.0.0.0:7448"})
    opts.role = "gait"
    conf = opts.zenoh_config_obj()  # the certificate files, checked
    assert '"tls"' in conf.get_json("transport/link/protocols")
    assert conf.get_json("transport/link/tls/enable_mtls") == "true"
    assert conf.get_json("scouting/gossip/enabled") == "false"


def _ingress(acl: dict, role: str, message: str) -> list[str]:
    """Key expressions `role` may send `message` on, read back from the Zenoh section."""
    rules = {r["id"]: r for r in acl["rules"]}
    out: list[str] = []
    for pol in acl["policies"]:
        if role not in pol["subjects"]:
            continue
        for rid in pol["rules"]:
            r = rules[rid]
            if "ingress" in r["flows"] and message in r["messages"]:
                out += r["key_exprs"]
    return out


def test_the_policy_says_what_the_issue_asks():
    acl = secure.access_control()
    assert acl["enabled"] and acl["default_permission"] == "deny"
    clients = [r for r in ROLES if r != "router"]
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]} == {r: [r] for r in clients}
    for role in clients:
        puts = _ingress(acl, role, "put")
        assert ("ragno/*/cmd/joints" in puts) == (role == "gait"), role
        for k in ("state/joints", "state/contacts", "state/imu"):
            assert (f"ragno/*/{k}" in puts) == (role in {"sim", "bridge", "hil"}), (role, k)
        for k in ("cmd/velocity", "cmd/gait", "cmd/path"):
            assert (f"ragno/*/{k}" in puts) == (role in COMMANDERS), (role, k)
        assert f"ragno/*/health/{role}" in puts and "ragno/*/health/*" not in puts
        queries = _ingress(acl, role, "query")
        assert ("ragno/*/params/*" in queries) == (role in {"operator", "console"}), role
        assert "ragno/*/params/gait" not in queries or role == "gait"
        assert _ingress(acl, role, "declare_subscriber") == ["ragno/*/**"]  # telemetry
        assert _ingress(acl, role, "liveliness_token") == [f"ragno/*/alive/{role}"]
        assert "delete" not in str([r["messages"] for r in acl["rules"] if "ingress" in r["flows"]])


def test_the_generated_policy_matches_the_registry():
    """ragno/msgs/access.py and docs/security.md's table are what codegen makes now."""
    import codegen

    path = REPO / "schemas" / "keys.yaml"
    assert (REPO / "ragno" / "msgs" / "access.py").read_text() == codegen.render_access(path)
    assert (REPO / "docs" / "security.md").read_text() == codegen.security_doc_text(path)
    keys_yaml = yaml.safe_load(path.read_text())["keys"]
    assert set(POLICY) == set(keys_yaml)


def test_the_denial_log_reads_zenohs_records(capfd):
    log = DenialLog("ragno.launch.router")
    log._out = 1
    t = "2026-12-17T10:00:00Z TRACE rx-0 ThreadId(08) zenoh::net::routing::interceptor"
    zid = "c247ecc8968a098066afa191bdcbd853"
    who = f"{zid} on Interface(lo)+CertCommonName(vision)+Transport(Tls)+{zid}"
    log.line(f"{t}::access_control: ACL (ingress): caching permissions for `ragno/r/x` ...")
    for what in ("Query", "Reply", "Put", "Delete", "Declare/Undeclare Subscriber"):
        log.line(f"{t}::access_control: {who} is unauthorized to {what} (ingress) on ragno/r/x")
    for _ in range(4):
        log.line(f"{t}::access_control: {who} is authorized to Liveliness Query (ingress) on y")
    assert log.denials == {}  # the permissions being cached, not messages
    log.line(f"{t}::access_control: Using cached result: {zid} is unauthorized to Put ")
    cached = f"{t}::access_control: Using cached result: {zid}"
    log.line(f"{cached} is unauthorized to Put (ingress) on ragno/r/cmd/joints")
    log.line(
        f"{t}::access_control: {who} is unauthorized to Query (ingress) on ragno/r/params/gait"
    )
    log.line("10:00:00.000 INFO  ragno.launch.router: an ordinary line")
    out = capfd.readouterr().out
    assert "role 'vision' may not put on ragno/r/cmd/joints (1 so far)" in out
    assert "role 'vision' may not query on ragno/r/params/gait" in out
    assert "an ordinary line" in out and "caching" not in out
    assert sum(log.denials.values()) == 2


def test_the_docker_override_covers_every_service():
    """compose.secure.yaml: valid Compose, zenohd on the generated configuration, every
    ragno service of compose.yaml with the directory and RAGNO_SECURE_DIR."""
    import json

    import jsonschema
    from test_compose import SHARED

    from ragno.cli.secure import ZENOHD_CONFIG, ZENOHD_DIR, zenohd_config

    override = yaml.safe_load((REPO / "compose.secure.yaml").read_text())
    schema = json.loads((SHARED / "data" / "compose-spec.json").read_text())
    errors = list(jsonschema.Draft7Validator(schema).iter_errors(override))
    assert not errors, [e.message for e in errors]
    base = yaml.safe_load((REPO / "compose.yaml").read_text())["services"]
    assert set(override["services"]) == set(base)
    mount = f"${{RAGNO_SECURE_DIR:?set RAGNO_SECURE_DIR}}:{ZENOHD_DIR}:ro"
    for name, svc in override["services"].items():
        assert svc["volumes"] == [mount], name
        if name != "router":
            assert svc["environment"] == {secure.ENV_DIR: ZENOHD_DIR}, name
    assert override["services"]["router"]["command"][:2] == [
        "--config",
        f"{ZENOHD_DIR}/{ZENOHD_CONFIG}",
    ]
    conf = zenohd_config("unused")
    assert conf["transport"]["link"]["protocols"] == ["tls"]
    assert conf["access_control"] == secure.access_control()


def test_ragno_up_refuses_a_directory_without_certificates(tmp_path):
    r = subprocess.run(
        [RAGNO, "up", "--secure", str(tmp_path), "--dry-run"], capture_output=True, text=True
    )
    assert r.returncode == 2 and "ca.pem is missing" in r.stderr, r.stderr


@pytest.mark.slow
def test_ragno_up_secure_runs_healthy_services(certs, robot_name):
    """`ragno up --secure` through the launcher's API: the router in secure mode, reflex
    healthy (its check presents reflex's certificate), the operator reads its parameters
    and an unauthenticated client does not."""
    import io
    import socket

    from ragno.cli.up import secure_env
    from ragno.launch.launcher import Stack

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {
        **secure_env(str(certs)),
        "RAGNO_ROBOT": robot_name,
        "RAGNO_ZENOH_PORT": str(port),
        "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}",
    }
    out = io.StringIO()
    with Stack(REPO / "compose.yaml", services=["reflex"], env=env, out=out):
        base = {**__import__("os").environ, **env}
        base["RAGNO_ZENOH_CONNECT"] = f"tcp/127.0.0.1:{port}"
        ok = subprocess.run(
            [RAGNO, "params", "reflex", "--timeout", "5"], env=base, capture_output=True
        )
        assert ok.returncode == 0 and b"missed_grace_s" in ok.stdout, ok.stderr
        plain = {k: v for k, v in base.items() if k != secure.ENV_DIR}
        plain["RAGNO_ZENOH_MODE"], plain["RAGNO_ZENOH_WAIT"] = "client", "1"
        no = subprocess.run(
            [RAGNO, "params", "reflex", "--timeout", "2"], env=plain, capture_output=True
        )
        assert no.returncode != 0
    assert "secure mode: mutual TLS only" in out.getvalue()


def test_ragno_secure_policy_prints_the_routers_section():
    import json

    r = subprocess.run([RAGNO, "secure", "policy"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == secure.access_control()
