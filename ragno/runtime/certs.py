"""`ragno secure init DIR`: a certificate authority and one certificate per role, for mTLS.

Written with the `cryptography` package rather than the openssl command: the key usages
are set in code the same way on every machine (no openssl.cnf, no version differences in
`-addext` and `-copy_extensions`), each key file is created with mode 0600 from the start
(no window in which it is world-readable), and a missing tool is an import error at
install time, not a half-written directory.

Each role's certificate has CN = the role (the subject Zenoh's access control matches,
`cert_common_names`), an ECDSA P-256 key, `digitalSignature` and extended key usage
`clientAuth` (every process connects to the router as a TLS client); the router's adds
`serverAuth` and the host names and addresses it is reached by (verified by the clients).
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import socket
from pathlib import Path

from ragno.msgs.access import ROLES
from ragno.runtime.secure import CA_CERT, CA_KEY, ROUTER_ROLE, cert_path, key_path

CA_DAYS = 3650
LEAF_DAYS = 825  # the longest validity TLS clients commonly accept for a leaf
KEY_MODE = 0o600
DEFAULT_ROUTER_HOSTS = ("localhost", "127.0.0.1", "::1", "router")


class InitError(Exception):
    """The directory cannot be initialised (it has keys already, or is not writable)."""


def _names(hosts: list[str]):
    from cryptography import x509

    out = []
    for h in dict.fromkeys(hosts):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def _write_key(path: Path, key) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _write_cert(path: Path, cert) -> None:
    from cryptography.hazmat.primitives import serialization

    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(cert.public_bytes(serialization.Encoding.PEM))


def _usage(ca: bool):
    from cryptography import x509

    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def _ca(name: str):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=CA_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _leaf(role: str, ca_key, ca_cert, hosts: list[str]):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    server = role == ROUTER_ROLE
    usages = [
        ExtendedKeyUsageOID.CLIENT_AUTH,
        *([ExtendedKeyUsageOID.SERVER_AUTH] if server else []),
    ]
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, role)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=LEAF_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        .add_extension(
            x509.SubjectAlternativeName(_names([role, *(hosts if server else [])])), False
        )
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def init(directory: str | os.PathLike, router_hosts: list[str] = (), progress=None) -> list[Path]:
    """Write the CA and every role's certificate and key into `directory` (created if
    needed); refuses when any of those files exists. Returns the files written."""
    d = Path(directory)
    targets = [d / CA_CERT, d / CA_KEY]
    for role in ROLES:
        targets += [cert_path(d, role), key_path(d, role)]
    present = [p.name for p in targets if p.exists()]
    if present:
        raise InitError(
            f"{d} already holds {', '.join(present[:4])}{' ...' if len(present) > 4 else ''}: "
            "not overwriting keys (choose another directory, or remove them yourself)"
        )
    d.mkdir(parents=True, exist_ok=True, mode=0o700)
    hosts = [*DEFAULT_ROUTER_HOSTS, socket.gethostname(), *router_hosts]
    ca_key, ca_cert = _ca("ragno CA")
    _write_key(d / CA_KEY, ca_key)
    _write_cert(d / CA_CERT, ca_cert)
    for role in ROLES:
        key, cert = _leaf(role, ca_key, ca_cert, hosts)
        _write_key(key_path(d, role), key)
        _write_cert(cert_path(d, role), cert)
        if progress:
            progress(role)
    return targets
