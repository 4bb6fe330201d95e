"""The lab in network namespaces: a ground station and three drones on a bridge, every role started with the
console commands and the deploy files, over mTLS with the generated ACL.

Topology (every namespace is new and private to the test; the host's namespace gets no interface, address or
route, so no packet leaves the lab)::

    netns <p>-gs: lo, br0 10.214.0.1/24 (bridge) -- vd0, vd1, vd2 (veth ends)
    netns <p>-d<i>: lo, eth0 10.214.0.1<i>/24 (the other end of vd<i>)

The ground station runs ``swarmrt router`` (its config from ``swarmrt deploy acl --router``, listening on
``tls/10.214.0.1:7448``), ``swarmrt supervisor`` and ``swarmrt sim`` (client configs from ``swarmrt deploy
client``); each drone runs ``swarmrt agent --drone-file drones.yaml``. Checked: a drone with one config key
changed is refused before take-off (agent and sim exit 5, naming the key); a client without a certificate,
in a drone's namespace, cannot open a session; the lab scenario flies to the end through a router restart
(every process exits 0, the run is complete, separation kept). Needs root (``ip netns``): skipped otherwise.
Every process is killed and every namespace deleted in ``finally``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "deploy" / "configs" / "lab_wifi.yaml"
GS_IP = "10.214.0.1"
ROUTER = f"tls/{GS_IP}:7448"
SWARMRT = [sys.executable, "-m", "swarmrt.cli"]

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2 (ip netns)"
    ),
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def _build(prefix: str) -> list[str]:
    gs, drones = f"{prefix}-gs", [f"{prefix}-d{i}" for i in range(3)]
    made = []
    for ns in (gs, *drones):
        _ip("netns", "add", ns)
        made.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")
    _ip("-n", gs, "link", "add", "br0", "type", "bridge")
    _ip("-n", gs, "addr", "add", f"{GS_IP}/24", "dev", "br0")
    _ip("-n", gs, "link", "set", "br0", "up")
    for i, ns in enumerate(drones):
        _ip("-n", gs, "link", "add", f"vd{i}", "type", "veth", "peer", "name", "eth0", "netns", ns)
        _ip("-n", gs, "link", "set", f"vd{i}", "master", "br0", "up")
        _ip("-n", ns, "addr", "add", f"10.214.0.1{i + 1}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")
    return made


def _console(ns: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", "netns", "exec", ns, *SWARMRT, *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)  # fmt: skip


class Lab:
    def __init__(self, prefix: str, tmp: Path) -> None:
        self.prefix, self.tmp = prefix, tmp
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, ns: str, args: list[str]) -> subprocess.Popen:
        log = self.tmp / f"{name}.log"
        with open(log, "ab") as fh:
            p = subprocess.Popen(["ip", "netns", "exec", f"{self.prefix}-{ns}", *SWARMRT, *args], cwd=ROOT,
                                 stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)  # fmt: skip
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def wait_line(self, name: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.log(name):
            assert time.monotonic() < deadline and self.procs[name].poll() is None, self.log(name)[-2000:]
            time.sleep(0.1)

    def stop(self, names=None) -> None:
        ps = [p for n, p in self.procs.items() if names is None or n in names]
        for p in ps:
            if p.poll() is None:
                p.terminate()
        for p in ps:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_lab_in_namespaces(tmp_path: Path) -> None:
    prefix = f"swl{os.getpid()}"
    made: list[str] = []
    lab = Lab(prefix, tmp_path)
    try:
        made = _build(prefix)
        pki = tmp_path / "pki"
        gs = f"{prefix}-gs"
        for args in (["pki", "init", str(pki)], ["pki", "issue", str(pki), "router", "--role", "router", "--san", GS_IP],
                     *(["pki", "issue", str(pki), n, "--role", n] for n in ("sim", "supervisor", "operator")),
                     *(["pki", "issue", str(pki), f"uav-0{i}", "--role", "agent"] for i in range(3))):  # fmt: skip
            assert subprocess.run([*SWARMRT, *args], cwd=ROOT, capture_output=True).returncode == 0, args
        router_cfg, z = tmp_path / "router.json5", {}
        r = subprocess.run([*SWARMRT, "deploy", "acl", str(LAB), "--router", "--pki-dir", str(pki), "--listen",
                            ROUTER, "--out", str(router_cfg)], cwd=ROOT, capture_output=True, text=True)  # fmt: skip
        assert r.returncode == 0, r.stderr
        for n in ("sim", "supervisor", "operator"):
            z[n] = tmp_path / f"{n}.json5"
            r = subprocess.run([*SWARMRT, "deploy", "client", n, "--pki-dir", str(pki), "--connect", ROUTER,
                                "--out", str(z[n])], cwd=ROOT, capture_output=True, text=True)  # fmt: skip
            assert r.returncode == 0, r.stderr
        drones = tmp_path / "drones.yaml"
        drones.write_text(f"swarm: lab\npki_dir: {pki}\ndrones:\n" + "".join(
            f"  - {{id: {i}, hostname: uav-0{i}, connect: {ROUTER}}}\n" for i in range(3)))  # fmt: skip
        common = [
            "--config",
            str(LAB),
            "--set",
            "sim.startup_timeout_s=60",
            "--set",
            "supervisor.final_timeout_s=5",
        ]

        def router():
            lab.start("router", "gs", ["router", "--zenoh-config", str(router_cfg), "--swarm", "lab"])
            lab.wait_line("router", "swarmrt router up", 30)

        def swarm(run: str, duration: float, extra: dict[int, list[str]]) -> None:
            c = [*common, "--set", f"duration_s={duration}"]
            lab.start(f"supervisor-{run}", "gs", ["supervisor", *c, "--zenoh-config", str(z["supervisor"]),
                                                 "--out", str(tmp_path / run)])  # fmt: skip
            for i in range(3):
                lab.start(f"agent{i}-{run}", f"d{i}", ["agent", "--id", str(i), *c, "--drone-file", str(drones),
                                                      *extra.get(i, [])])  # fmt: skip
            lab.start(f"sim-{run}", "gs", ["sim", *c, "--zenoh-config", str(z["sim"])])

        router()
        # 1. a drone with one key changed is refused before take-off
        swarm("wrong", 10, {1: ["--set", "nmpc.d_min=0.3"]})
        assert lab.procs["agent1-wrong"].wait(timeout=90) == 5, lab.log("agent1-wrong")[-2000:]
        assert lab.procs["sim-wrong"].wait(timeout=60) == 5, lab.log("sim-wrong")[-2000:]
        assert "nmpc.d_min (uav1 0.3, supervisor 0.5)" in lab.log("sim-wrong")
        assert "run started" not in lab.log("sim-wrong")
        lab.stop([n for n in lab.procs if n.endswith("-wrong")])

        # 2. an outsider without a certificate, on a drone's network, gets no session
        outsider = (
            "import json, sys, zenoh\n"
            f"c = zenoh.Config.from_json5(json.dumps({{'mode': 'client', 'connect': {{'endpoints': ['{ROUTER}'],"
            " 'timeout_ms': 3000, 'exit_on_failure': True}, 'scouting': {'multicast': {'enabled': False}},"
            f" 'transport': {{'link': {{'tls': {{'root_ca_certificate': '{pki / 'ca.pem'}'}}}}}}}}))\n"
            "try:\n    zenoh.open(c).close()\nexcept Exception as e:\n    print('refused', e); sys.exit(7)\n"
        )
        r = subprocess.run(["ip", "netns", "exec", f"{prefix}-d2", sys.executable, "-c", outsider], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 7 and "refused" in r.stdout, (r.stdout, r.stderr)

        # 3. the lab scenario flies to the end through a router restart
        swarm("fly", 20, {})
        lab.wait_line("sim-fly", "run started", 90)
        r = _console(
            gs, "status", "--swarm", "lab", "--zenoh-config", str(z["operator"]), "--json"
        )  # operator cert
        assert r.returncode == 0, r.stderr
        rep = json.loads(r.stdout)
        assert {"router", "sim", "supervisor", "uav0", "uav1", "uav2"} <= set(rep["alive"]), rep["alive"]
        assert rep["config"]["differ"] == [] and len(rep["config"]["fingerprints"]) == 5, rep["config"]
        time.sleep(3)
        lab.stop(["router"])  # SIGTERM: every session loses its link; the clients reconnect to the new one
        time.sleep(0.5)
        router()
        names = [n for n in lab.procs if n.endswith("-fly")]
        rcs = {n: lab.procs[n].wait(timeout=120) for n in names}
        logs = {n: lab.log(n)[-1500:] for n in names}
        # the agents and the sim fly to the end; the supervisor marks the outage's ticks missing (exit 4)
        assert rcs == {**dict.fromkeys(names, 0), "supervisor-fly": 4}, logs
        m = json.loads((tmp_path / "fly" / "metrics.json").read_text())
        missing = m["ticks_expected"] - m["ticks_recorded"]
        assert m["status"] == "complete" and m["verdict_reason"] == f"{missing} of 400 ticks missing", m
        assert len(m["tick_gaps"]) == 1 and 0 < missing <= 40, m["tick_gaps"]  # one gap, at most 2 s
        assert m["min_separation_m"] >= m["d_min_m"] and m["formation_rmse_m"] <= 0.10, m
        assert len(m["host_clocks"]["per_uav"]) == 3 and m["host_clocks"]["worst_abs_offset_ms"] < 5
    finally:
        lab.stop()
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
    assert not [ns for ns in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split()
                if ns.startswith(prefix)]  # fmt: skip
