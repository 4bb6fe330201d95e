"""A small private PKI for a swarm: one CA, one certificate per identity (``swarmrt pki init|issue``).

Layout of a PKI folder ``DIR`` (every file written atomically through :mod:`swarmrt.fileio`; private keys
are created ``0600`` before their content is written, so no key is ever readable by others, even briefly)::

    DIR/ca.pem  DIR/ca.key          the CA (self-signed, ``BasicConstraints(ca=True, path_length=0)``)
    DIR/<name>.pem  DIR/<name>.key  identity ``name`` (the certificate's CN), signed by the CA

Keys are ECDSA P-256 in PKCS#8 PEM (rustls, which zenoh 1.10 uses for ``tls/`` links, reads PKCS#8, SEC1 and
PKCS#1; P-256 is in its default provider). The CN is the identity that zenoh's access control matches with
``cert_common_names``; the role goes into the OU (informational). Every leaf carries a subjectAltName:
rustls/webpki ignores the CN for name checks, so a router reached as ``tls/127.0.0.1:PORT`` must list the
IP ``127.0.0.1`` (and ``localhost`` for ``tls/localhost:PORT``); without it a client refuses the router
(measured with zenoh 1.10.2: a router whose certificate names only ``DNS:nosan``, reached on
``tls/127.0.0.1``: the client times out, the router logs ``received fatal alert: BadCertificate``). A router
reached on a LAN address needs that address too (``--san``). Extended key usage is both
``serverAuth`` and ``clientAuth`` on every leaf, since a peer-mode process is both ends of a link.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmrt.fileio import atomic_write_bytes

ROLES = ("agent", "sim", "supervisor", "operator", "router")
NAME_RE = re.compile(r"[a-z0-9][a-z0-9\-]{0,62}")
"""An identity: lower-case letters, digits and '-' (a valid DNS label, so it can also be a SAN)."""
ROUTER_SANS = ("localhost", "127.0.0.1", "::1")
CA_DAYS, LEAF_DAYS = 3650, 365


class PkiError(ValueError):
    """A PKI folder or request that cannot be used; the message says what and where."""


@dataclass(frozen=True)
class Identity:
    """Paths of one issued identity: ``cert`` (PEM) and ``key`` (PKCS#8 PEM, mode 0600)."""

    name: str
    cert: Path
    key: Path


def agent_name(uav: int) -> str:
    """Identity (CN) of UAV ``uav``'s agent: ``uav-00``, ``uav-01``, ... (``uav-100`` beyond 99)."""
    return f"uav-{int(uav):02d}"


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )
    if not path.exists():  # atomic_write keeps an existing file's mode: make it 0600 first
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    os.chmod(path, 0o600)
    atomic_write_bytes(path, pem)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    atomic_write_bytes(path, cert.public_bytes(serialization.Encoding.PEM))


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)  # tolerate small clock skew


def init_ca(directory: str | Path, name: str = "swarmrt-ca", *, force: bool = False) -> Identity:
    """Create the CA in ``directory`` (made if missing); refuses to overwrite an existing CA unless ``force``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ca = Identity(name, d / "ca.pem", d / "ca.key")
    if not force and (ca.cert.exists() or ca.key.exists()):
        raise PkiError(f"{d}: already holds a CA (ca.pem / ca.key); refusing to overwrite it")
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    start = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=CA_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_key(ca.key, key)
    _write_cert(ca.cert, cert)
    return ca


def load_ca(directory: str | Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    """The CA certificate and key of ``directory``; PkiError naming the missing file."""
    d = Path(directory)
    for p in (d / "ca.pem", d / "ca.key"):
        if not p.is_file():
            raise PkiError(f"{p}: no such file (run `swarmrt pki init {d}` first)")
    cert = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    key = serialization.load_pem_private_key((d / "ca.key").read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise PkiError(f"{d / 'ca.key'}: not an EC private key")
    return cert, key


def _san(name: str, role: str, extra: tuple[str, ...]) -> x509.SubjectAlternativeName:
    names = [name, *(ROUTER_SANS if role == "router" else ()), *extra]
    out: list[x509.GeneralName] = []
    for n in dict.fromkeys(names):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            out.append(x509.DNSName(n))
    return x509.SubjectAlternativeName(out)


def issue(
    directory: str | Path, name: str, role: str, *, sans: tuple[str, ...] = (), days: int = LEAF_DAYS
) -> Identity:
    """Issue ``DIR/<name>.pem`` / ``.key`` signed by the CA in ``directory`` (replacing an older pair).

    ``name`` is the CN (see :data:`NAME_RE`); ``role`` one of :data:`ROLES`; ``sans`` extra DNS names or IP
    addresses (a router on a LAN address needs that address); ``days`` the validity.
    """
    if role not in ROLES:
        raise PkiError(f"role: {role!r} is not one of {', '.join(ROLES)}")
    if not NAME_RE.fullmatch(name) or name == "ca":
        raise PkiError(f"name: {name!r} is not a valid identity (lower-case letters, digits, '-'; not 'ca')")
    d = Path(directory)
    ca_cert, ca_key = load_ca(d)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name(
        [
            x509.NameAttribute(NameOID.COMMON_NAME, name),
            x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role),
        ]
    )
    start = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(min(start + dt.timedelta(days=days), ca_cert.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(True, False, False, False, False, False, False, False, False), critical=True
        )
        .add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .add_extension(_san(name, role, tuple(sans)), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    ident = Identity(name, d / f"{name}.pem", d / f"{name}.key")
    _write_key(ident.key, key)
    _write_cert(ident.cert, cert)
    return ident


def identity(directory: str | Path, name: str) -> Identity:
    """The issued identity ``name`` in ``directory``; PkiError if its files are missing."""
    d = Path(directory)
    ident = Identity(name, d / f"{name}.pem", d / f"{name}.key")
    for p in (ident.cert, ident.key):
        if not p.is_file():
            raise PkiError(f"{p}: no such file (run `swarmrt pki issue {d} {name} --role ...`)")
    return ident


def common_name(cert_path: str | Path) -> str:
    """The CN of a PEM certificate."""
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def ensure(directory: str | Path, wanted: dict[str, str]) -> dict[str, Identity]:
    """Use the PKI in ``directory``, making what is missing: the CA when the folder has none (empty or
    missing folder), and every identity ``name -> role`` of ``wanted`` without a cert+key pair. An existing
    identity is kept as it is (never re-issued silently)."""
    d = Path(directory)
    if not (d / "ca.pem").exists() and not (d / "ca.key").exists():
        init_ca(d)
    load_ca(d)
    out = {}
    for name, role in wanted.items():
        have = (d / f"{name}.pem").is_file() and (d / f"{name}.key").is_file()
        out[name] = identity(d, name) if have else issue(d, name, role)
    return out
