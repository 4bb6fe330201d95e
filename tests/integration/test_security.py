"""mTLS and the router's ACL with the real processes: router, sim, 3 agents and supervisor on loopback.

One realtime run (every process a client of the TLS router; free ports; no multicast scouting) is attacked
while it flies, from this process:

* a client that trusts our CA but has no certificate, and one whose certificate comes from another CA,
  cannot open a session;
* a session with agent 1's real certificate publishes UAV 0's command (a 30 N sideways push), UAV 0's plan
  and UAV 0's state, and a forged ``RunControl(done)``; an operator's certificate forges ``done`` too.

Checked: none of it reaches anyone (spies with the sim's and agent 2's certificates see the real traffic and
0 forged messages), the sim rejected 0 commands of UAV 0 (none arrived), UAV 0 tracks its reference, the run
ends complete with every tick (only the run's own sim and supervisor end it), and ``metrics.json`` reports
``security`` with refused links and denied messages from the router's log.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import pytest

from bus_schemas import Command, DroneState, Header, PlanBroadcast, RunControl, keys
from swarmrt.bus import Bus, BusConfig, ZError, loopback_config
from swarmrt.config import load_config
from swarmrt.evaluation.faults.procs import wait_for
from swarmrt.run.launch import Launcher, free_ports
from swarmrt.security import pki
from swarmrt.security.launching import finish_security
from swarmrt.security.tls import client_config, write_config

from .conftest import BASE, children_alive

pytestmark = pytest.mark.integration
PUSH = (30.0, 0.0, 0.0)  # the attacker's force [N]: would throw UAV 0 metres off its slot
DURATION_S = 14.0


def _cfg_file(tmp: Path, name: str, tree: dict) -> BusConfig:
    return BusConfig(config_file=str(write_config(tmp / "attack" / f"{name}.json5", tree)))


def _client(pki_dir: Path, name: str, connect: str, tmp: Path) -> BusConfig:
    tree = client_config(pki_dir, name, connect)
    tree["connect"]["timeout_ms"] = 3000  # a refused client gives up after 3 s
    return _cfg_file(tmp, f"{name}-{pki_dir.name}", tree)


def _no_cert(pki_dir: Path, connect: str, tmp: Path) -> BusConfig:
    tree = client_config(pki_dir, "sim", connect)
    tls = tree["transport"]["link"]["tls"]
    # trusts our CA, shows no certificate (with enable_mtls but no certificate, zenoh 1.10 refuses the config
    # locally and never reaches the router: that would test nothing)
    del tls["connect_certificate"], tls["connect_private_key"], tls["enable_mtls"]
    tree["connect"]["timeout_ms"] = 3000
    return _cfg_file(tmp, "no-cert", tree)


def _refused(cfg: BusConfig) -> bool:
    try:
        with Bus(cfg):
            return False
    except ZError:
        return True


def _rows(out: Path) -> list[dict]:
    try:
        with open(out / "ticks.csv", newline="") as fh:
            return list(csv.DictReader(fh))
    except OSError:
        return []


def _forged_done(src: str, pid: int) -> RunControl:
    return RunControl(header=Header(src=src, seq=1, stamp=0.5), event="done", k=1, t=0.05, pid=pid)


def test_secure_run_refuses_outsiders_and_forgeries(tmp_path):
    pki_dir, out = tmp_path / "pki", tmp_path / "run"
    listen = f"tls/127.0.0.1:{free_ports(1)[0]}"
    cfg = load_config(
        None,
        [*BASE, "clock=realtime", f"duration_s={DURATION_S}", "security.enabled=true",
         f"security.pki_dir={pki_dir}", f"security.router_listen={listen}"],
    )  # fmt: skip
    launcher = Launcher(cfg, out)
    try:
        launcher.start()
        assert (pki_dir / "ca.pem").is_file() and (pki_dir / "uav-01.key").stat().st_mode & 0o077 == 0
        wait_for(lambda: len(_rows(out)) > 20, 60.0, "the secure run to fly (ticks.csv rows)")
        sim_pid = next(c.proc.pid for c in launcher.children if c.role == "sim")

        other = tmp_path / "other-ca"
        pki.init_ca(other)
        pki.issue(other, "uav-01", "agent")
        assert _refused(_no_cert(pki_dir, listen, tmp_path)), "a client without a certificate connected"
        bad = client_config(other, "uav-01", listen)
        bad["transport"]["link"]["tls"]["root_ca_certificate"] = str((pki_dir / "ca.pem").resolve())
        bad["connect"]["timeout_ms"] = 3000
        assert _refused(_cfg_file(tmp_path, "other-ca", bad)), "a certificate of another CA connected"

        sw = cfg.swarm
        with (
            Bus(_client(pki_dir, "sim", listen, tmp_path)) as spy_sim,
            Bus(_client(pki_dir, "uav-02", listen, tmp_path)) as spy_agent,
            Bus(_client(pki_dir, "uav-01", listen, tmp_path)) as attacker,
            Bus(_client(pki_dir, "operator", listen, tmp_path)) as operator,
        ):
            cmds = spy_sim.subscribe(keys.cmd(sw, 0), Command, capacity=4096)
            plans = spy_agent.subscribe(keys.plan(sw, 0), PlanBroadcast, capacity=4096)
            ctrl = spy_agent.subscribe(keys.control(sw), RunControl, capacity=64)
            time.sleep(0.5)
            cmd_pub = attacker.publisher(keys.cmd(sw, 0))
            plan_pub = attacker.publisher(keys.plan(sw, 0))
            state_pub = attacker.publisher(keys.state(sw, 0))
            ctrl_pubs = [attacker.publisher(keys.control(sw)), operator.publisher(keys.control(sw))]
            real = [m for _, m, _ in cmds.drain()]
            assert real, "the spy sees no real command of UAV 0: the check below would prove nothing"
            k0 = real[-1].k
            for n in range(40):  # 2 s at 20 Hz
                k = k0 + n
                h = Header(src="uav0", seq=k, stamp=k * 0.05)
                cmd_pub.put(Command(header=h, uav=0, k=k, t=k * 0.05, force=PUSH, status="ok", solve_ms=0.0))
                plan_pub.put(
                    PlanBroadcast(header=h, uav=0, t0=k * 0.05, dt=0.05, pos=[(40.0, 0.0, 2.0)] * 2,
                                  vel=[(0.0, 0.0, 0.0)] * 2)
                )  # fmt: skip
                state_pub.put(
                    DroneState(header=Header(src="sim", seq=k, stamp=k * 0.05), uav=0, k=k, t=k * 0.05,
                               pos=(0.0, 0.0, 33.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0))
                )  # fmt: skip
                for p in ctrl_pubs:
                    p.put(_forged_done("sim", sim_pid))
                time.sleep(0.05)
            time.sleep(0.5)
            got_cmds = [m for _, m, _ in cmds.drain()]
            got_plans = [m for _, m, _ in plans.drain()]
            got_ctrl = [m for _, m, _ in ctrl.drain()]
        assert got_cmds and got_plans, "the spies stopped seeing UAV 0's real traffic"
        assert not [c for c in got_cmds if tuple(c.force) == PUSH], (
            "agent 1's certificate sent UAV 0 a command"
        )
        assert not [p for p in got_plans if p.pos[0][0] == 40.0], "agent 1's certificate sent UAV 0's plan"
        assert not [c for c in got_ctrl if c.k == 1], "a forged RunControl(done) was delivered"

        rc = launcher.wait()
        sec = finish_security(out)
    finally:
        launcher.stop(grace_s=3.0)
        assert not children_alive(launcher), "orphan processes after the test"
    assert rc == 0, f"launcher rc {rc}"
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "complete" and m["ticks_recorded"] == m["ticks_expected"], "the run was ended early"
    assert m["sim"]["per_uav"]["0"]["commands"]["rejected"] == 0  # no forged command even reached the sim
    worst = max(float(r["uav0_track_err"]) for r in _rows(out))
    assert worst < 0.5, f"UAV 0 was pushed {worst:.2f} m off its reference"
    assert sec is not None and sec == m["security"]
    assert sec["tls"] is True and sec["acl"] is True
    log = (out / "logs" / "router.log").read_text()
    assert "peer sent no certificates" in log and "invalid peer certificate" in log  # both reached the router
    assert sec["refused_links"] >= 2, sec  # the no-certificate and the other-CA attempts
    assert sec["denied_messages"] >= 40, sec  # at least the 40 forged commands, each dropped at the router
    assert sec["src_mismatch_dropped"] == 0, sec  # nothing forged got past the router to be checked


def test_receivers_drop_and_count_a_src_that_does_not_match_the_key(launch):
    """Without TLS (plain peers on loopback) an outside session claims to be agent 1 on UAV 0's keys and on
    ``control``: the sim, the agents and the supervisor drop every such message (none is applied, the run is
    not ended) and ``metrics.json``'s ``security.src_mismatch_dropped`` counts them."""
    launcher, cfg, out = launch("clock=realtime", "duration_s=8")
    wait_for(lambda: len(_rows(out)) > 20, 60.0, "the run to fly (ticks.csv rows)")
    sw, n = cfg.swarm, 20
    peers = [launcher.ports[c] for c in ("supervisor", "sim", "agent0", "agent1", "agent2")]
    with Bus(loopback_config(free_ports(1)[0], peers)) as intruder:
        cmd_pub = intruder.publisher(keys.cmd(sw, 0), wait_matching=5.0)
        plan_pub = intruder.publisher(keys.plan(sw, 0), wait_matching=5.0)
        ctrl_pub = intruder.publisher(keys.control(sw), wait_matching=5.0)
        time.sleep(0.3)
        for k in range(n):
            h = Header(src="uav1", seq=k, stamp=0.0)
            cmd_pub.put(Command(header=h, uav=0, k=0, t=0.0, force=PUSH, status="ok", solve_ms=0.0))
            plan_pub.put(PlanBroadcast(header=h, uav=0, t0=0.0, dt=0.05, pos=[(40.0, 0.0, 2.0)] * 2,
                                       vel=[(0.0, 0.0, 0.0)] * 2))  # fmt: skip
            ctrl_pub.put(_forged_done("uav1", 1))
            time.sleep(0.05)
    assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "complete" and m["ticks_recorded"] == m["ticks_expected"]
    assert m["control_rejected"] == 0  # dropped before the RunControl check ever saw them
    dropped = m["security"]["src_mismatch_dropped"]
    # if all arrive: 20 commands at the sim, 20 plans at each of agents 1 and 2, 20 controls at 3 agents and
    # the supervisor = 140; the first puts of a fresh session can be lost
    assert 100 <= dropped <= 140, m["security"]
    assert m["security"]["tls"] is False and "refused_links" not in m["security"]
    assert max(float(r["uav0_track_err"]) for r in _rows(out)) < 0.5
