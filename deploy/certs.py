"""A private certificate authority and one TLS certificate per node (``comets certs``).

The secure deployment profile (docs/security.md) runs every Zenoh link over TLS with mutual
authentication: the router and every node hold a certificate signed by the mission's own CA,
and the router's access control names each node by its certificate's common name. This module
makes those files with the `cryptography` package (maintained by the Python Cryptographic
Authority, wheels for every platform; no ``openssl`` binary needed).

Layout of ``DIR`` (every private key readable by its owner only)::

    ca.pem  ca.key                 the CA (keep ca.key offline in a real deployment)
    <node>.pem  <node>.key         one per node process: router, launcher, sim-<uav>,
                                   aiip-<uav>-<cam>, dacle, control (+ any extra names)
    passwords.txt                  user:password lines for Zenoh's usrpwd (router side)
    <node>.password                one node's password (client side)

Keys are ECDSA P-256 (rustls, inside Zenoh, accepts PKCS#8 PEM); certificates are valid for
``days`` (default 825) from an hour before now. Every certificate carries subjectAltName
``DNS:localhost, IP:127.0.0.1`` plus the names given (the router's host names), and both the
server and client extended key usages, because one certificate serves both ends of a link.
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import os
import secrets
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

CA_NAME = "ca"
PASSWORDS = "passwords.txt"
DEFAULT_DAYS = 825
#: Names a node name may not take (they are files of the folder).
_RESERVED = {CA_NAME, "passwords"}


@dataclass(frozen=True)
class NodeFiles:
    """Where one node's credentials are, in a certificate folder."""

    name: str
    certificate: Path
    private_key: Path
    password_file: Path

    @property
    def password(self) -> str:
        return self.password_file.read_text().strip()


def node_files(folder: str | Path, name: str) -> NodeFiles:
    """The paths of ``name``'s certificate, key and password in ``folder`` (not checked)."""
    d = Path(folder)
    return NodeFiles(name, d / f"{name}.pem", d / f"{name}.key", d / f"{name}.password")


def ca_certificate(folder: str | Path) -> Path:
    return Path(folder) / f"{CA_NAME}.pem"


def _check_name(name: str) -> str:
    ok = name and all(c.isalnum() or c in "-_." for c in name) and not name.startswith(".")
    if not ok or name in _RESERVED:
        raise ValueError(f"certificate name must be a plain word ([A-Za-z0-9._-]), got {name!r}")
    return name


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` readable by the owner only (created 0600, never world-readable)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _key_pem(key: object) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _san(hosts: Iterable[str]) -> list[object]:
    from cryptography import x509

    out: list[object] = []
    seen: set[str] = set()
    for h in ("localhost", "127.0.0.1", *hosts):
        if h in seen:
            continue
        seen.add(h)
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def make_ca(folder: str | Path, *, name: str = "COMETS-PS mission CA", days: int = DEFAULT_DAYS):
    """A self-signed CA in ``folder`` (``ca.pem``, ``ca.key``); returns ``(cert, key)``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = _dt.datetime.now(_dt.timezone.utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - _dt.timedelta(hours=1))
        .not_valid_after(now + _dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    (d / f"{CA_NAME}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_private(d / f"{CA_NAME}.key", _key_pem(key))
    return cert, key


def load_ca(folder: str | Path):
    """The CA of ``folder`` as ``(cert, key)``; ValueError naming the file if unusable."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    d = Path(folder)
    cert_path, key_path = d / f"{CA_NAME}.pem", d / f"{CA_NAME}.key"
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except OSError as exc:
        raise ValueError(f"cannot read the CA in {d}: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"{d}: not a usable CA certificate and key ({exc})") from None
    return cert, key


def make_node_certificate(
    folder: str | Path,
    name: str,
    ca: tuple[object, object],
    *,
    hosts: Sequence[str] = (),
    days: int = DEFAULT_DAYS,
) -> NodeFiles:
    """``<name>.pem``/``<name>.key`` signed by ``ca`` (common name ``name``) and a random
    password ``<name>.password``; returns where they are."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    _check_name(name)
    ca_cert, ca_key = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = _dt.datetime.now(_dt.timezone.utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - _dt.timedelta(hours=1))
        .not_valid_after(now + _dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(_san(hosts)), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    files = node_files(folder, name)
    files.certificate.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_private(files.private_key, _key_pem(key))
    _write_private(files.password_file, (secrets.token_urlsafe(24) + "\n").encode())
    return files


def write_password_dictionary(folder: str | Path, names: Iterable[str]) -> Path:
    """``passwords.txt`` (Zenoh's ``usrpwd.dictionary_file``: ``user:password`` lines) from the
    ``<name>.password`` files of ``names``."""
    d = Path(folder)
    lines = [f"{n}:{node_files(d, n).password}" for n in names]
    path = d / PASSWORDS
    _write_private(path, ("\n".join(lines) + "\n").encode())
    return path


def make_certificates(
    folder: str | Path,
    names: Sequence[str],
    *,
    hosts: Sequence[str] = (),
    days: int = DEFAULT_DAYS,
    new_ca: bool | None = None,
) -> list[NodeFiles]:
    """A CA (kept if ``folder`` already has one, unless ``new_ca``) and one certificate and
    password per name; ``passwords.txt`` lists them all."""
    d = Path(folder)
    have_ca = (d / f"{CA_NAME}.pem").exists() and (d / f"{CA_NAME}.key").exists()
    if new_ca is None:
        new_ca = not have_ca
    ca = make_ca(d, days=days) if new_ca else load_ca(d)
    unique = list(dict.fromkeys(_check_name(n) for n in names))
    out = [make_node_certificate(d, n, ca, hosts=hosts, days=days) for n in unique]
    write_password_dictionary(d, unique)
    return out


def common_name(path: str | Path) -> str:
    """The subject common name of a PEM certificate."""
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    cert = x509.load_pem_x509_certificate(Path(path).read_bytes())
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)
