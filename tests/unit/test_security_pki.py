"""swarmrt.security.pki: the CA, issued identities, key modes, SANs, chain of trust, ensure() and the CLI."""

from __future__ import annotations

import ipaddress
import stat

import pytest
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmrt.cli import main
from swarmrt.security import pki


def _cert(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_init_makes_a_self_signed_ca_with_a_private_key(tmp_path):
    ca = pki.init_ca(tmp_path / "p")
    assert _mode(ca.key) == 0o600 and ca.cert == tmp_path / "p" / "ca.pem"
    c = _cert(ca.cert)
    assert c.issuer == c.subject
    assert c.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is True
    c.verify_directly_issued_by(c)
    assert not list((tmp_path / "p").glob(".*tmp")), "a temporary file was left behind"


def test_init_refuses_to_overwrite_a_ca(tmp_path):
    pki.init_ca(tmp_path)
    before = (tmp_path / "ca.pem").read_bytes()
    with pytest.raises(pki.PkiError, match="already holds a CA"):
        pki.init_ca(tmp_path)
    assert (tmp_path / "ca.pem").read_bytes() == before
    pki.init_ca(tmp_path, force=True)
    assert (tmp_path / "ca.pem").read_bytes() != before


def test_issued_agent_cert_has_its_cn_role_and_is_signed_by_the_ca(tmp_path):
    pki.init_ca(tmp_path)
    ident = pki.issue(tmp_path, pki.agent_name(3), "agent")
    assert ident.name == "uav-03" and _mode(ident.key) == 0o600
    c, ca = _cert(ident.cert), _cert(tmp_path / "ca.pem")
    c.verify_directly_issued_by(ca)
    assert pki.common_name(ident.cert) == "uav-03"
    assert c.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)[0].value == "agent"
    assert c.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is False
    eku = c.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert {ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH} <= set(eku)
    assert c.not_valid_after_utc <= ca.not_valid_after_utc


def test_router_cert_names_loopback_and_extra_sans(tmp_path):
    pki.init_ca(tmp_path)
    c = _cert(pki.issue(tmp_path, "router", "router", sans=("192.168.1.10", "ground.lab")).cert)
    san = c.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"router", "localhost", "ground.lab"} <= set(san.get_values_for_type(x509.DNSName))
    ips = set(san.get_values_for_type(x509.IPAddress))
    assert {ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("192.168.1.10")} <= ips
    agent = _cert(pki.issue(tmp_path, "uav-00", "agent").cert)
    agent_san = agent.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert not agent_san.get_values_for_type(x509.IPAddress), "only the router is a server on loopback"


def test_a_cert_of_another_ca_does_not_verify(tmp_path):
    pki.init_ca(tmp_path / "a")
    pki.init_ca(tmp_path / "b")
    c = _cert(pki.issue(tmp_path / "b", "sim", "sim").cert)
    with pytest.raises((InvalidSignature, ValueError)):
        c.verify_directly_issued_by(_cert(tmp_path / "a" / "ca.pem"))


def test_keys_are_p256(tmp_path):
    from cryptography.hazmat.primitives import serialization

    pki.init_ca(tmp_path)
    key = serialization.load_pem_private_key(pki.issue(tmp_path, "sim", "sim").key.read_bytes(), None)
    assert isinstance(key, ec.EllipticCurvePrivateKey) and key.curve.name == "secp256r1"


@pytest.mark.parametrize(
    ("name", "role", "match"),
    [("UAV-1", "agent", "name"), ("a/b", "agent", "name"), ("ca", "agent", "name"), ("x", "pilot", "role")],
)
def test_bad_requests_name_the_problem(tmp_path, name, role, match):
    pki.init_ca(tmp_path)
    with pytest.raises(pki.PkiError, match=match):
        pki.issue(tmp_path, name, role)


def test_issue_without_a_ca_says_how_to_make_one(tmp_path):
    with pytest.raises(pki.PkiError, match="swarmrt pki init"):
        pki.issue(tmp_path, "sim", "sim")


def test_ensure_makes_what_is_missing_and_keeps_what_exists(tmp_path):
    d = tmp_path / "new"
    out = pki.ensure(d, {"sim": "sim", "uav-00": "agent"})
    assert set(out) == {"sim", "uav-00"} and (d / "ca.pem").is_file()
    sim_before = (d / "sim.pem").read_bytes()
    pki.ensure(d, {"sim": "sim", "uav-01": "agent"})
    assert (d / "sim.pem").read_bytes() == sim_before and (d / "uav-01.pem").is_file()
    (d / "ca.key").unlink()
    with pytest.raises(pki.PkiError, match="ca.key"):
        pki.ensure(d, {"sim": "sim"})


def test_cli_init_and_issue(tmp_path, capsys):
    d = tmp_path / "cli"
    assert main(["pki", "init", str(d)]) == 0
    assert main(["pki", "issue", str(d), "uav-07", "--role", "agent"]) == 0
    assert pki.common_name(d / "uav-07.pem") == "uav-07" and _mode(d / "uav-07.key") == 0o600
    assert main(["pki", "init", str(d)]) == 2
    assert main(["pki", "issue", str(d), "Bad Name", "--role", "agent"]) == 2
    assert "not a valid identity" in capsys.readouterr().err
