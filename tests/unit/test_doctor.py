"""``swarmrt doctor``'s checks on real files, sockets and a real clock exchange (loopback only)."""

from __future__ import annotations

import socket
from pathlib import Path

from swarmrt.bus import Bus, loopback_config
from swarmrt.cli import main
from swarmrt.config import load_config
from swarmrt.run.doctor import check_bus_clock, check_certs, check_connect, check_listen, check_models
from swarmrt.run.launch import free_ports
from swarmrt.security.pki import init_ca, issue
from swarmrt.timesync import TimeServer

LAB = "deploy/configs/lab_wifi.yaml"


def _states(checks):
    return {name: state for name, state, _ in checks}


def test_certificates(tmp_path: Path):
    good, other = tmp_path / "pki", tmp_path / "other"
    init_ca(good)
    init_ca(other)
    issue(good, "uav-00", "agent")
    issue(good, "sim", "sim")
    issue(other, "uav-01", "agent")
    (good / "sim.key").chmod(0o644)
    pairs = [(good / "uav-00.pem", good / "uav-00.key"), (good / "sim.pem", good / "sim.key"),
             (other / "uav-01.pem", other / "uav-01.key"), (good / "uav-00.pem", other / "uav-01.key")]  # fmt: skip
    checks = check_certs(good / "ca.pem", pairs)
    assert [s for _, s, _ in checks] == ["ok", "ok", "FAIL", "FAIL", "FAIL"], checks
    details = " | ".join(d for _, _, d in checks)
    assert "sim.key is readable by others" in details and "InvalidSignature" in details
    assert "uav-01.key is not this certificate's key" in details
    assert check_certs(tmp_path / "nope.pem", [])[0][1] == "FAIL"


def test_ports_on_loopback():
    (port,) = free_ports(1)
    assert check_listen(f"tls/127.0.0.1:{port}")[1] == "ok"
    assert check_connect(f"tcp/127.0.0.1:{port}")[1] == "FAIL"  # nobody listens
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        assert check_connect(f"tls/127.0.0.1:{port}")[1] == "ok"
        name, state, detail = check_listen(f"tls/127.0.0.1:{port}")
        assert state == "ok" and "in use, something answers" in detail


def test_models_and_checkpoints(tmp_path: Path):
    assert _states(check_models(load_config(LAB))) == {"torch": "ok"}
    cfg = load_config(LAB, ["agent.residual=gp", f"agent.residual_ckpt={tmp_path / 'gp.pt'}"])
    states = _states(check_models(cfg))
    assert states["checkpoint gp.pt"] == "FAIL"
    (tmp_path / "gp.pt").write_bytes(b"x")
    assert _states(check_models(cfg))["checkpoint gp.pt"] == "ok"


def test_clock_against_a_supervisor_over_the_bus():
    a, b = free_ports(2)
    with Bus(loopback_config(a)) as ref:
        server = TimeServer(ref, "lab")
        try:
            name, state, detail = check_bus_clock(loopback_config(b, [a]), "lab")
        finally:
            server.close()
    assert state == "ok" and "5/5 answers" in detail, detail
    (c,) = free_ports(1)
    assert check_bus_clock(loopback_config(c), "lab")[1] == "FAIL"  # no supervisor


def test_command_exit_codes(tmp_path: Path, capsys):
    pki = tmp_path / "pki"
    init_ca(pki)
    issue(pki, "sim", "sim")
    assert main(["doctor", "--config", LAB, "--pki-dir", str(pki)]) == 0
    (pki / "sim.key").chmod(0o644)
    assert main(["doctor", "--config", LAB, "--pki-dir", str(pki), "--json"]) == 1
    assert '"state": "FAIL"' in capsys.readouterr().out
    assert main(["doctor", "--config", LAB, "--drone-file", "deploy/drones.yaml"]) == 2
