"""The per-drone overlay (swarmrt.config.drones) and how an agent takes its bus from it (swarmrt.droneargs)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
import zenoh

from swarmrt.bus import BusConfig
from swarmrt.config import ConfigError, load_config
from swarmrt.config.drones import load_drones
from swarmrt.droneargs import apply, drone_bus
from swarmrt.procargs import ProcessArgs
from swarmrt.security.pki import init_ca, issue

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "deploy" / "configs" / "lab_wifi.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "drones.yaml"
    p.write_text(text)
    return p


def test_the_shipped_file_is_the_lab_swarm():
    df = load_drones(ROOT / "deploy" / "drones.yaml")
    cfg = load_config(LAB)
    df.check_swarm(cfg.swarm, cfg.n_uav)
    assert [d.id for d in df.drones] == list(range(cfg.n_uav))
    assert df.entry(1).hostname == "uav-01" and df.entry(1).origin == (1.90, -0.35, 0.0)
    assert df.tls_paths(df.entry(2)) == ("/etc/swarmrt/pki/ca.pem", "/etc/swarmrt/pki/uav-02.pem",
                                         "/etc/swarmrt/pki/uav-02.key")  # fmt: skip


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("drones: [{id: 0, hostname: a, mavlnk: x}]", "drones.0.mavlnk: Extra inputs are not permitted"),
        ("drones: [{id: 0, hostname: a}, {id: 0, hostname: b}]", "id 0 listed more than once"),
        ("drones: [{id: 0, hostname: a, connect: 192.168.1.10}]", "drones.0.connect"),
        ("drones: [{id: 0, hostname: a, origin: [1, 2]}]", "drones.0.origin"),
        ("swarm: lab\nbogus: 1\ndrones: [{id: 0, hostname: a}]", "bogus: Extra inputs are not permitted"),
        ("drones: []", "drones: List should have at least 1 item"),
    ],
)
def test_bad_files_name_the_key(tmp_path, text, named):
    with pytest.raises(ConfigError, match=named.replace("[", r"\[").replace(".", r"\.")):
        load_drones(_write(tmp_path, text))


def test_entries_and_swarm_are_checked(tmp_path):
    df = load_drones(_write(tmp_path, "swarm: other\ndrones: [{id: 0, hostname: a}, {id: 7, hostname: b}]"))
    with pytest.raises(ConfigError, match="drones: no entry with id 3"):
        df.entry(3)
    with pytest.raises(ConfigError, match="swarm 'other' is not the run config's swarm 'lab'"):
        df.check_swarm("lab", 3)
    df = load_drones(_write(tmp_path, "drones: [{id: 0, hostname: a}, {id: 7, hostname: b}]"))
    with pytest.raises(ConfigError, match="drones: id 7 not in this swarm of 3 UAVs"):
        df.check_swarm("lab", 3)


def test_tls_endpoint_gives_an_mtls_client_config(tmp_path, monkeypatch):
    pki = tmp_path / "pki"
    init_ca(pki)
    issue(pki, "uav-01", "agent")
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    df = load_drones(
        _write(tmp_path, f"pki_dir: {pki}\ndrones: [{{id: 1, hostname: a, connect: tls/10.0.0.1:7448}}]")
    )
    bus = drone_bus(df, df.entry(1))
    assert bus is not None and bus.config_file is not None
    zc = json.loads(Path(bus.config_file).read_text())
    assert zc["mode"] == "client" and zc["connect"]["endpoints"] == ["tls/10.0.0.1:7448"]
    assert zc["transport"]["link"]["tls"]["connect_certificate"] == str(pki / "uav-01.pem")
    assert Path(bus.config_file).stat().st_mode & 0o777 == 0o600
    zenoh.Config.from_file(bus.config_file)  # zenoh reads it
    df = load_drones(_write(tmp_path, f"pki_dir: {pki}\ndrones: [{{id: 2, hostname: a, connect: tls/h:1}}]"))
    with pytest.raises(ConfigError, match="drones.2.cert: no such file"):
        drone_bus(df, df.entry(2))


def test_command_line_endpoints_win_over_the_file(tmp_path):
    path = _write(
        tmp_path, "swarm: lab\ndrones: [{id: 0, hostname: a, connect: tcp/10.0.0.1:7447, mavlink: x}]"
    )
    cfg = load_config(LAB, ["bus.zenoh_config="])
    base = ProcessArgs(cfg, BusConfig(mode="peer"))
    ns = argparse.Namespace(drone_file=str(path), zenoh_config=None, connect=[], listen=None)
    pa, d = apply(base, ns, 0)
    assert pa.bus.mode == "client" and pa.bus.connect == ["tcp/10.0.0.1:7447"] and d.mavlink == "x"
    ns.connect = ["tcp/127.0.0.1:9"]
    pa, d = apply(base, ns, 0)
    assert pa.bus is base.bus and d.mavlink == "x"
    with pytest.raises(SystemExit) as exc:
        apply(base, argparse.Namespace(drone_file=str(path), zenoh_config=None, connect=[], listen=None), 4)
    assert exc.value.code == 2


def test_deploy_client_writes_a_tls_client_config(tmp_path, capsys):
    from swarmrt.cli import main

    pki = tmp_path / "pki"
    init_ca(pki)
    issue(pki, "operator", "operator")
    out = tmp_path / "operator.json5"
    assert main(["deploy", "client", "operator", "--pki-dir", str(pki), "--connect", "tls/127.0.0.1:7448",
                 "--out", str(out)]) == 0  # fmt: skip
    zc = json.loads(out.read_text())
    assert zc["connect"]["endpoints"] == ["tls/127.0.0.1:7448"] and zc["mode"] == "client"
    assert zc["transport"]["link"]["tls"]["connect_private_key"] == str(pki / "operator.key")
    zenoh.Config.from_file(str(out))
    assert (
        main(["deploy", "client", "sim", "--pki-dir", str(pki), "--connect", "tls/h:1", "--out", str(out)])
        == 2
    )
    assert "sim.pem: no such file" in capsys.readouterr().err
