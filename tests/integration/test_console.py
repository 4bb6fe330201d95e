"""The console commands over real processes, the lab's way: ``swarmrt router``, then ``swarmrt supervisor`` and
``swarmrt sim`` (ground-client zenoh file), ``swarmrt agent --drone-file`` (each drone's endpoint from the
per-drone overlay), then the operator's ``swarmrt status``, ``swarmrt mode`` and ``swarmrt estop``.

Loopback only (free ports, multicast scouting off); every process is killed and reaped in ``finally``.
"""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmrt.evaluation.faults.procs import reap
from swarmrt.run.launch import free_ports

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "deploy" / "configs" / "lab_wifi.yaml"
SWARMRT = [sys.executable, "-m", "swarmrt.cli"]


def _popen(args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as fh:
        return subprocess.Popen([*SWARMRT, *args], cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)  # fmt: skip


def _console(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([*SWARMRT, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _wait_for(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = pred()
        if got:
            return got
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}")


def _host_clocks(path: Path) -> dict | None:
    try:
        h = json.loads(path.read_text()).get("host_clocks")
    except (OSError, ValueError):
        return None
    return h if h and len(h["per_uav"]) == 3 else None


def _modes(bus: list[str], want: dict[str, str]) -> dict | None:
    """``swarmrt status --json`` once every agent in ``want`` reports its mode there, else None."""
    rep = json.loads(_console("status", *bus, "--json").stdout)
    return rep if all(rep["agents"].get(n, {}).get("mode") == m for n, m in want.items()) else None


@pytest.mark.integration
def test_console_bring_up_status_mode_and_estop(tmp_path: Path) -> None:
    (port,) = free_ports(1)
    endpoint = f"tcp/127.0.0.1:{port}"
    ground = tmp_path / "ground-client.json5"
    ground.write_text(
        (ROOT / "deploy/zenoh/ground-client.json5").read_text().replace("tcp/127.0.0.1:7447", endpoint)
    )
    drones = tmp_path / "drones.yaml"
    drones.write_text("swarm: lab\ndrones:\n" + "".join(
        f"  - {{id: {i}, hostname: uav-0{i}, connect: {endpoint}}}\n" for i in range(3)))  # fmt: skip
    common = ["--config", str(LAB), "--set", "duration_s=60", "--set", "sim.startup_timeout_s=60"]
    bus = ["--swarm", "lab", "--mode", "client", "--connect", endpoint]
    procs: dict[str, subprocess.Popen] = {}
    logs = {n: tmp_path / f"{n}.log" for n in ("router", "supervisor", "sim", "agent0", "agent1", "agent2")}
    try:
        router = subprocess.Popen([*SWARMRT, "router", "--listen", endpoint, "--swarm", "lab"], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)  # fmt: skip
        procs["router"] = router
        assert select.select([router.stdout], [], [], 30)[0], "router silent"
        assert "swarmrt router up" in router.stdout.readline().decode()
        procs["supervisor"] = _popen(["supervisor", *common, "--zenoh-config", str(ground),
                                      "--out", str(tmp_path / "run")], logs["supervisor"])  # fmt: skip
        for i in range(3):
            procs[f"agent{i}"] = _popen(["agent", "--id", str(i), *common, "--drone-file", str(drones)],
                                        logs[f"agent{i}"])  # fmt: skip
        procs["sim"] = _popen(["sim", *common, "--zenoh-config", str(ground)], logs["sim"])

        def flying():
            r = _console("status", *bus, "--json", "--wait", "1.5")
            rep = json.loads(r.stdout) if r.returncode == 0 else None
            return (
                rep
                if rep and len(rep["agents"]) == 3 and all(a["k"] > 20 for a in rep["agents"].values())
                else None
            )

        rep = _wait_for(flying, 60, "three agents flying")  # fmt: skip
        assert {"router", "sim", "supervisor"} <= set(rep["alive"]), rep
        for i in range(3):
            assert {"agent", "ready", "commanding"} <= set(rep["alive"][f"uav{i}"]), rep
            a = rep["agents"][f"uav{i}"]
            assert a["mode"] == "fly" and not a["vehicle_lost"] and a["plans_per_s"] > 10, a  # 2 nbrs x 20 Hz
            assert a["clock_offset_ms"] is not None and abs(a["clock_offset_ms"]) < 5, a  # one host: ~0
        assert rep["clock"]["here"] is not None and abs(rep["clock"]["here"]["offset_ms"]) < 5, rep["clock"]
        host = _wait_for(
            lambda: _host_clocks(tmp_path / "run" / "metrics.json"), 20, "host clocks in metrics"
        )
        assert set(host["per_uav"]) == {"uav0", "uav1", "uav2"} and host["worst_abs_offset_ms"] < 5, host
        conf = rep["config"]
        assert conf["reference"] and conf["differ"] == []
        assert set(conf["fingerprints"]) == {"supervisor", "sim", "uav0", "uav1", "uav2"}
        table = _console("status", *bus)
        assert table.returncode == 0 and "uav1" in table.stdout and "fly" in table.stdout, table

        r = _console("mode", "hold", "--uav", "1", *bus)
        assert r.returncode == 0, r.stderr
        rep = _wait_for(lambda: _modes(bus, {"uav1": "hold"}), 20, "uav1 in hold")
        assert rep["agents"]["uav0"]["mode"] == "fly" and rep["agents"]["uav2"]["mode"] == "fly"

        r = _console("estop", "--reason", "test", *bus)
        assert r.returncode == 0, r.stderr
        _wait_for(lambda: _modes(bus, dict.fromkeys(["uav0", "uav1", "uav2"], "estop")), 20, "estop")
        assert "EStop" in logs["agent0"].read_text()
    finally:
        reap(procs.values())


@pytest.mark.integration
def test_status_and_estop_with_nobody_there() -> None:
    (port,) = free_ports(1)
    r = _console("status", "--swarm", "nobody", "--connect", f"tcp/127.0.0.1:{port}", "--wait", "0.5")
    assert r.returncode == 1 and "nothing of swarm 'nobody' heard" in r.stderr
    r = _console("estop", "--swarm", "nobody", "--connect", f"tcp/127.0.0.1:{port}", "--wait", "0.5")
    assert r.returncode == 1 and "nobody subscribes" in r.stderr
    r = _console("status")
    assert r.returncode == 2 and "give --config RUN.yaml or --swarm ID" in r.stderr
