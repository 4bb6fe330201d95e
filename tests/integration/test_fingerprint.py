"""One swarm config: an agent started with one key changed is refused before the first tick, naming the key.

Real processes on loopback (peer sessions, explicit endpoints, multicast scouting off, free ports), started by
hand as on the ground station and the drones; every process is killed and reaped in ``finally``.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarmrt.configgate import EXIT_REFUSED
from swarmrt.evaluation.faults.procs import reap
from swarmrt.run.launch import free_ports, free_udp_range

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "deploy" / "configs" / "local_sim.yaml"
COMMON = [
    "--set",
    "duration_s=2",
    "--set",
    "sim.startup_timeout_s=30",
    "--set",
    "supervisor.final_timeout_s=2",
]


def _start(module: str, args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", module, "--config", str(CONFIG), *COMMON, *args],
            cwd=ROOT,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )


def _swarm(tmp_path: Path, agent_extra: dict[int, list[str]]) -> tuple[dict[str, subprocess.Popen], dict]:
    """Supervisor, 3 agents, sim as peers (each listening on its own port, connecting to the earlier ones)."""
    ports = dict(zip(["supervisor", "agent0", "agent1", "agent2", "sim"], free_ports(5), strict=True))
    procs: dict[str, subprocess.Popen] = {}
    logs = {n: tmp_path / f"{n}.log" for n in ports}
    for name, port in ports.items():
        args = ["--listen", f"tcp/127.0.0.1:{port}"]
        for other in procs:
            args += ["--connect", f"tcp/127.0.0.1:{ports[other]}"]
        if name == "supervisor":
            procs[name] = _start(
                "swarmrt.run.supervisor", [*args, "--out", str(tmp_path / "run")], logs[name]
            )
        elif name == "sim":
            procs[name] = _start("sim", args, logs[name])
        else:
            i = int(name[-1])
            procs[name] = _start("agents", [*args, "--id", str(i), *agent_extra.get(i, [])], logs[name])
    return procs, logs


def _reap(procs: dict[str, subprocess.Popen]) -> None:
    reap(procs.values())


@pytest.mark.integration
def test_drifted_agent_is_refused_before_take_off(tmp_path: Path) -> None:
    procs, logs = _swarm(tmp_path, {1: ["--set", "nmpc.d_min=0.3"]})
    try:
        assert procs["agent1"].wait(timeout=60) == EXIT_REFUSED, logs["agent1"].read_text()
        assert procs["sim"].wait(timeout=60) == EXIT_REFUSED, logs["sim"].read_text()
        agent1, sim = logs["agent1"].read_text(), logs["sim"].read_text()
        assert "refused" in agent1 and "nmpc.d_min (uav1 0.3, supervisor 0.5)" in agent1, agent1
        assert "refused to start the run" in sim and "nmpc.d_min (uav1 0.3, supervisor 0.5)" in sim, sim
        assert "run started" not in sim  # no tick 0
        assert procs["supervisor"].wait(timeout=60) == 4  # aborted: the sim went without a start
        m = json.loads((tmp_path / "run" / "metrics.json").read_text())
        assert m["status"] == "aborted" and m["verdict"] == "incomplete"
        assert (
            list(m["config_mismatches"]) == ["uav1"]
            and m["config_mismatches"]["uav1"] != m["config_fingerprint"]
        )
        assert "uav1 loaded another config" in logs["supervisor"].read_text()
        for i in (0, 2):  # the others are still waiting (for uav1, or for a first state)
            assert procs[f"agent{i}"].poll() is None
    finally:
        _reap(procs)
    for i in (0, 2):  # and never flew a tick
        text = logs[f"agent{i}"].read_text()
        assert all(n == "0" for n in re.findall(r"after (\d+) ticks", text)), text


@pytest.mark.integration
def test_same_config_flies(tmp_path: Path) -> None:
    """The control: the same processes with one config run to the end (an override of a per-process key,
    ``agent.torch_threads``, is not a drift)."""
    procs, logs = _swarm(tmp_path, {2: ["--set", "agent.torch_threads=2"]})
    try:
        rcs = {n: p.wait(timeout=90) for n, p in procs.items()}
        assert rcs == dict.fromkeys(procs, 0), {n: logs[n].read_text()[-800:] for n in procs}
        m = json.loads((tmp_path / "run" / "metrics.json").read_text())
        assert m["status"] == "complete" and len(m["config_fingerprint"]) == 16
    finally:
        _reap(procs)


@pytest.mark.integration
def test_mavlink_vehicle_takes_url_and_origin_from_the_drone_file(tmp_path: Path) -> None:
    """Every process is given a dead ``vehicle.url`` (a per-process key: not a drift); each agent's drone entry
    has its autopilot's real URL and LOCAL_NED origin, so the run flies only if the overlay is used. uav1's
    origin is 1 m off (x): uav1 believes itself 1 m from where it is, so its pairs are off by about that much,
    while the pair of the two right origins keeps its formation (one run; two cost 28 s of suite)."""
    from swarmrt.config import load_config
    from swarmrt.metrics import formation_errors
    from swarmrt.run.runlog import read_ticks_csv

    shift_m = 1.0

    base = free_udp_range(3)
    sets = [
        "duration_s=6",
        f"vehicle.remote_base={base}",
        "vehicle.bind_base=0",
        "vehicle.url=udpin:127.0.0.1:9",
    ]
    cfg = load_config(ROOT / "deploy/configs/mavlink-px4.yaml", sets)
    homes = cfg.vehicle.homes(cfg.build_scenario().x0())
    lines = []
    for i, h in enumerate(homes):
        x = h[0] + (shift_m if i == 1 else 0.0)
        lines.append(f"  - {{id: {i}, hostname: uav-0{i}, mavlink: 'udpin:127.0.0.1:{base + i}', "
                     f"origin: [{x}, {h[1]}, {h[2]}]}}\n")  # fmt: skip
    drones = tmp_path / "drones.yaml"
    drones.write_text(f"swarm: {cfg.swarm}\ndrones:\n" + "".join(lines))
    over = [a for s in sets for a in ("--set", s)]
    names = ["supervisor", "agent0", "agent1", "agent2", "sim"]
    ports = dict(zip(names, free_ports(5), strict=True))
    procs: dict[str, subprocess.Popen] = {}
    try:
        for name in names:
            args = ["--config", str(ROOT / "deploy/configs/mavlink-px4.yaml"), *over,
                    "--listen", f"tcp/127.0.0.1:{ports[name]}"]  # fmt: skip
            for other in procs:
                args += ["--connect", f"tcp/127.0.0.1:{ports[other]}"]
            if name == "supervisor":
                cmd = ["swarmrt.run.supervisor", *args, "--out", str(tmp_path / "run")]
            elif name == "sim":
                cmd = ["sim", *args]
            else:
                cmd = ["agents", *args, "--id", name[-1], "--drone-file", str(drones)]
            with open(tmp_path / f"{name}.log", "wb") as fh:
                procs[name] = subprocess.Popen([sys.executable, "-m", *cmd], cwd=ROOT, stdout=fh,
                                               stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)  # fmt: skip
        rcs = {n: p.wait(timeout=120) for n, p in procs.items()}
        assert rcs == dict.fromkeys(names, 0), {n: (tmp_path / f"{n}.log").read_text()[-1500:] for n in names}
        m = json.loads((tmp_path / "run" / "metrics.json").read_text())
        ticks = read_ticks_csv(tmp_path / "run" / "ticks.csv")
        pos, d_ref = ticks.pos[ticks.t >= 1.0], cfg.build_scenario().reference.d_ref()
        rmse = {pair: float(np.sqrt(np.nanmean(formation_errors(pos, [pair], d_ref) ** 2)))
                for pair in [(0, 2), (0, 1), (1, 2)]}  # fmt: skip
        assert rmse[(0, 2)] <= 0.10 and min(rmse[(0, 1)], rmse[(1, 2)]) > 0.3, rmse
        assert m["min_separation_m"] >= cfg.nmpc.d_min, m["verdict_reason"]
    finally:
        _reap(procs)
