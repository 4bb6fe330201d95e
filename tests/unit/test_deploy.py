"""deploy/: every run config loads, every zenoh JSON5 parses, and the ground-station router works.

The router tests start ``python -m swarmrt.run.router`` with ``sys.executable`` on fresh loopback ports
(never the fixed 7447 of the deployment file) and kill and reap it in ``finally`` whatever happens.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
import zenoh

from bus_schemas import keys
from swarmrt.bus import Bus, BusConfig
from swarmrt.config import load_config
from swarmrt.run.router import router_config

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
CONFIGS = sorted((DEPLOY / "configs").glob("*.yaml"))
JSON5 = sorted((DEPLOY / "zenoh").glob("*.json5"))
SWARM = "deploytest"


def _readline(proc: subprocess.Popen, timeout: float) -> str:
    """One stdout line of ``proc`` (started with stderr=STDOUT) within ``timeout`` s (TimeoutError / EOFError
    otherwise)."""
    assert proc.stdout is not None
    fd, buf = proc.stdout.fileno(), b""
    deadline = time.monotonic() + timeout
    while not buf.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no line in {timeout} s (got {buf!r})")
        if select.select([fd], [], [], left)[0]:
            chunk = os.read(fd, 1)
            if not chunk:
                raise EOFError(f"process exited (rc={proc.poll()}) before printing a line")
            buf += chunk
    return buf.decode().strip()


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def test_deploy_has_configs_and_zenoh_files() -> None:
    names = {p.name for p in CONFIGS} | {p.name for p in JSON5}
    assert {"local_sim.yaml", "lab_wifi.yaml", "router.json5", "drone.json5"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_run_config_loads(path: Path) -> None:
    cfg = load_config(path)
    assert cfg.n_uav >= 1 and cfg.steps >= 1


def test_config_details() -> None:
    local = load_config(DEPLOY / "configs" / "local_sim.yaml")
    assert local.clock == "lockstep" and local.n_uav == 3 and local.links.default.is_identity
    assert local.bus.zenoh_config is None and not local.links.links and not local.links.kinds
    lab = load_config(DEPLOY / "configs" / "lab_wifi.yaml")
    assert lab.clock == "realtime" and lab.links.default.loss == pytest.approx(0.01)
    assert lab.bus.zenoh_config is not None and Path(lab.bus.zenoh_config).is_absolute()
    assert Path(lab.bus.zenoh_config).name == "drone.json5"
    # what the README tells people to do on one host
    assert load_config(DEPLOY / "configs" / "lab_wifi.yaml", ["bus.zenoh_config="]).bus.zenoh_config is None


def test_drones_table_matches_lab_config() -> None:
    table = yaml.safe_load((DEPLOY / "drones.yaml").read_text())
    ids = [d["id"] for d in table["drones"]]
    assert ids == list(range(load_config(DEPLOY / "configs" / "lab_wifi.yaml").n_uav))
    assert len({d["hostname"] for d in table["drones"]}) == len(ids)


@pytest.mark.parametrize("path", JSON5, ids=lambda p: p.name)
def test_zenoh_json5_parses(path: Path) -> None:
    cfg = zenoh.Config.from_file(str(path))
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert BusConfig(config_file=str(path)).to_zenoh() is not None


def test_zenoh_json5_roles() -> None:
    router = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "router.json5"))
    assert router.get_json("mode") == '"router"'
    assert router.get_json("listen/endpoints") == '["tcp/0.0.0.0:7447"]'
    drone = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "drone.json5"))
    assert drone.get_json("mode") == '"client"'
    assert drone.get_json("connect/endpoints") == '["tcp/192.168.1.10:7447"]'
    assert drone.get_json("transport/link/tx/lease") == "1000"


def test_router_config_choices() -> None:
    assert router_config(None, ["tcp/127.0.0.1:1"]).mode == "router"
    with_file = router_config("deploy/zenoh/router.json5", ["tcp/127.0.0.1:1"])
    assert with_file.model_fields_set == {"config_file", "listen"}  # the file keeps its mode
    with pytest.raises(ValueError):
        router_config(None, [])


@pytest.mark.parametrize("use_file", [False, True], ids=["listen", "file+listen"])
def test_router_process(free_port: Callable[[], int], use_file: bool) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "swarmrt.run.router", "--listen", endpoint, "--swarm", SWARM]
    if use_file:
        cmd += ["--zenoh-config", str(DEPLOY / "zenoh" / "router.json5")]
    proc = subprocess.Popen(  # the "router up" line is a log line, on stderr
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, bufsize=0
    )
    try:
        assert "router up" in _readline(proc, timeout=30)
        token = keys.alive(SWARM, "router", "router")
        with Bus(BusConfig(mode="client", connect=[endpoint])) as bus:
            live = bus.liveliness(keys.all_alive(SWARM))
            deadline = time.monotonic() + 10
            while token not in live.alive() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert token in live.alive()
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=15) == 0
            deadline = time.monotonic() + 10
            while token in live.alive() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert token not in live.alive()
    finally:
        _kill(proc)


@pytest.mark.integration
def test_lab_topology_through_router(free_port: Callable[[], int], tmp_path: Path) -> None:
    """The README's bring-up on one host: router, then sim/supervisor/agents as clients of it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    drone = tmp_path / "drone.json5"
    drone.write_text(
        (DEPLOY / "zenoh" / "drone.json5").read_text().replace("tcp/192.168.1.10:7447", endpoint)
    )
    ground = tmp_path / "ground-client.json5"
    ground.write_text(
        (DEPLOY / "zenoh" / "ground-client.json5").read_text().replace("tcp/127.0.0.1:7447", endpoint)
    )
    common = [
        "--config",
        str(DEPLOY / "configs" / "lab_wifi.yaml"),
        "--set",
        "duration_s=2",
        "--set",
        "sim.startup_timeout_s=60",
    ]
    router = subprocess.Popen(
        [sys.executable, "-m", "swarmrt.run.router", "--listen", endpoint, "--swarm", "lab"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        bufsize=0,
    )
    procs: list[subprocess.Popen] = []
    try:
        assert "router up" in _readline(router, timeout=30)
        runs = [["swarmrt.run.supervisor", "--zenoh-config", str(ground), "--out", str(tmp_path / "run")]]
        runs += [["agents", "--id", str(i), "--zenoh-config", str(drone)] for i in range(3)]
        runs += [["sim", "--zenoh-config", str(ground)]]
        for i, (module, *extra) in enumerate(runs):
            with open(tmp_path / f"p{i}.log", "wb") as log:
                procs.append(
                    subprocess.Popen(
                        [sys.executable, "-m", module, *common, *extra],
                        cwd=ROOT,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        stdin=subprocess.DEVNULL,
                    )
                )
        rcs = [p.wait(timeout=120) for p in procs]
        logs = "\n".join(
            (tmp_path / f"p{i}.log").read_text(errors="replace")[-500:] for i in range(len(runs))
        )
        assert rcs == [0] * len(runs), logs
        assert (tmp_path / "run" / "metrics.json").is_file()
        router.send_signal(signal.SIGTERM)
        assert router.wait(timeout=15) == 0
    finally:
        for p in [*procs, router]:
            _kill(p)
