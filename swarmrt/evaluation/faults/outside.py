"""The outside client of the live fault rows (:mod:`.fuzz`, :mod:`.mavlink_bus`): a raw zenoh session nobody
here wrote, on loopback, beside a real run (:class:`swarmrt.run.launch.Launcher`) with a wall-clock watchdog."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from bus_schemas import DecodeError, DroneState, unpack
from swarmrt.config import RunConfig
from swarmrt.run.launch import Launcher, free_ports
from swarmrt.run.runlog import METRICS_JSON

WALL_SLACK_S = 120.0  # [s] of wall time beyond the sim duration before the run is stopped


def outside_session(ports: list[int]) -> zenoh.Session:
    """A raw zenoh peer: listens on a free loopback port, connects to ``ports``, multicast scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{free_ports(1)[0]}"]))
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{p}" for p in ports]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def wait_until(pred: Callable[[], bool], timeout: float, alive: Callable[[], bool]) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline or not alive():
            return False
        time.sleep(0.01)
    return True


def with_run(cfg: RunConfig, out: Path, body: Callable[[zenoh.Session, Launcher], dict]) -> tuple[dict, dict]:
    """Launch ``cfg`` into ``out``, run ``body(session, launcher)`` with an outside session open, wait for
    the run to end (stopped after ``duration_s + WALL_SLACK_S``); ``(body's result, exit info)``."""
    launcher = Launcher(cfg, out, quiet=True)
    timed_out = threading.Event()
    watchdog = threading.Timer(cfg.duration_s + WALL_SLACK_S, lambda: (timed_out.set(), launcher.stop()))
    got: dict = {}
    try:
        launcher.start()
        watchdog.start()
        session = outside_session(list(launcher.ports.values()))
        try:
            got = body(session, launcher)
            rc = launcher.wait()
        finally:
            session.close()
    finally:
        watchdog.cancel()
        launcher.stop()
    codes = [c.proc.returncode for c in launcher.children]
    bad = sum(c != 0 for c in codes) + (cfg.n_uav + 2 - len(codes))
    return got, {"launcher_rc": rc, "crashes": bad, "timed_out": int(timed_out.is_set())}


def metrics(out: Path) -> dict:
    try:
        m = json.loads((out / METRICS_JSON).read_text())
    except (OSError, ValueError):
        return {}
    return m if isinstance(m, dict) else {}


def state_of(sample: zenoh.Sample) -> DroneState | None:
    """A zenoh sample's DroneState, or None if it does not decode (a NaN/inf state cannot)."""
    try:
        return unpack(sample.payload.to_bytes(), DroneState)
    except DecodeError:
        return None
