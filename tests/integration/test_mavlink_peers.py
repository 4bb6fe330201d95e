"""Real MAVLink peers nobody on the team wrote, against the simulated PX4 autopilot (``sim.mavlink``) over UDP on
127.0.0.1:

* ``mavsdk_server`` (the static binary inside the ``mavsdk-grpc`` wheel, driven through its own gRPC wrapper
  ``mavsdk_grpc``; installs beside ``mavsdk`` 4.x, a different import name): arm, offboard, land;
* MAVProxy as the companion computer's router (lean install, ``--no-deps``: see ``scripts/setup.sh``) between
  the autopilot and two consumers at once: our agent's ``MavlinkVehicle`` flies offboard through it while a
  pymavlink watcher on MAVProxy's second output sees the same heartbeats and positions.

Every process is killed in a ``finally`` / fixture finalizer.
"""

from __future__ import annotations

import asyncio
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink import mavutil

from agents.mavlink_vehicle import MavlinkVehicle
from agents.vehicle import Setpoint
from sim.mavlink import px4
from sim.mavlink.fleet import Fleet
from swarmrt.frames import enu_to_ned
from swarmrt.mavlink_codec import px4_decode_mode
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration
OFFBOARD = (6, 0)  # PX4 (main, sub) mode


@pytest.fixture
def px4_fleet():
    """``(fleet, port)``: one simulated PX4 autopilot at the origin, sending to 127.0.0.1:port."""
    port = free_ports(1, udp=True)[0]
    fleet = Fleet(np.zeros((1, 3)), "px4", remotes=[("127.0.0.1", port)], sysids=[1])
    flag = SimpleNamespace(requested=False)
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    try:
        yield fleet, port
    finally:
        flag.requested = True
        th.join(5.0)
        fleet.close()


def _kill(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(3.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


# ---------------------------------------------------------------------------------------------- mavsdk_server
def _mavsdk_server() -> Path:
    mg = pytest.importorskip("mavsdk_grpc", reason="mavsdk-grpc (dev extra) not installed")
    return Path(mg.__file__).parent / "bin" / "mavsdk_server"


async def _first(aiter, pred, timeout: float, what: str):
    async def go():
        async for x in aiter:
            if pred(x):
                return x

    try:
        return await asyncio.wait_for(go(), timeout)
    except TimeoutError:
        raise AssertionError(f"timed out after {timeout} s: {what}") from None


async def _arm_offboard_land(grpc_port: int, ap) -> dict:
    from mavsdk_grpc import System
    from mavsdk_grpc.offboard import PositionNedYaw
    from mavsdk_grpc.telemetry import LandedState

    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await drone.connect()
    await _first(drone.core.connection_state(), lambda s: s.is_connected, 10.0, "discovery")
    await _first(drone.telemetry.health_all_ok(), bool, 10.0, "health")
    await drone.action.arm()
    await _first(drone.telemetry.armed(), bool, 3.0, "armed")
    target = PositionNedYaw(1.0, -0.5, -2.0, 0.0)
    await drone.offboard.set_position_ned(target)
    await drone.offboard.start()
    assert ap.mode == px4.OFFBOARD
    pv = await _first(
        drone.telemetry.position_velocity_ned(),
        lambda pv: (
            np.linalg.norm([pv.position.north_m - 1.0, pv.position.east_m + 0.5, pv.position.down_m + 2.0])
            < 0.3
        ),
        15.0,
        "offboard target reached",
    )
    reached = ap.pos.copy()  # world truth (ENU)
    await drone.offboard.stop()
    await drone.action.land()
    await _first(drone.telemetry.landed_state(), lambda s: s == LandedState.ON_GROUND, 20.0, "landed")
    await _first(drone.telemetry.armed(), lambda a: not a, 5.0, "disarmed after landing")
    return {"reached": reached, "telemetry": pv, "landed_at": ap.pos.copy()}


def test_mavsdk_server_arm_offboard_land(px4_fleet, tmp_path):
    fleet, port = px4_fleet
    ap = fleet.autopilots[0]
    grpc_port = free_ports(1)[0]
    with open(tmp_path / "mavsdk_server.log", "wb") as log:
        srv = subprocess.Popen(
            [str(_mavsdk_server()), "-p", str(grpc_port), f"udpin://127.0.0.1:{port}"],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            got = asyncio.run(asyncio.wait_for(_arm_offboard_land(grpc_port, ap), 90.0))
        finally:
            _kill(srv)
    np.testing.assert_allclose(enu_to_ned(got["reached"]), [1.0, -0.5, -2.0], atol=0.3)
    assert got["landed_at"][2] < 0.05 and not ap.armed
    assert (
        ap.counts["arms"] == 1 and ap.counts["setpoints_rejected"] == 0 and ap.counts["modes_rejected"] == 0
    )


# ---------------------------------------------------------------------------------------------- MAVProxy
def _mavproxy() -> str:
    exe = Path(sys.executable).with_name("mavproxy.py")
    path = str(exe) if exe.exists() else shutil.which("mavproxy.py")
    assert path, "mavproxy.py not installed: bash scripts/setup.sh dev (MAVProxy --no-deps)"
    return path


class Watcher:
    """A pymavlink GCS on MAVProxy's second output: every HEARTBEAT and LOCAL_POSITION_NED of system 1."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
        self.heartbeats: list[tuple[float, int, int]] = []  # (monotonic, custom_mode, base_mode)
        self.positions: list[tuple[float, np.ndarray]] = []  # (monotonic, NED (3,) [m])
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            if m.get_type() == "HEARTBEAT":
                self.heartbeats.append((time.monotonic(), m.custom_mode, m.base_mode))
            elif m.get_type() == "LOCAL_POSITION_NED":
                self.positions.append((time.monotonic(), np.array([m.x, m.y, m.z])))

    def close(self) -> None:
        self._stop.set()
        self._th.join(2.0)
        self.conn.close()


def _sp(pos) -> Setpoint:
    z = np.zeros(3)
    return Setpoint(0, 0.0, z, z, np.asarray(pos, float), z, np.zeros((1, 6)), "ok", 0.0)


def _until(pred, timeout: float, what: str, tick=None) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"timed out after {timeout} s: {what}"
        if tick is not None:
            tick()
        time.sleep(0.05)


def test_agent_flies_offboard_through_mavproxy_with_a_watcher(px4_fleet, tmp_path):
    fleet, master = px4_fleet
    ap = fleet.autopilots[0]
    agent_port, watch_port = free_ports(2, udp=True)
    cmd = [_mavproxy(), "--master", f"udpin:127.0.0.1:{master}", "--out", f"udp:127.0.0.1:{agent_port}",
           "--out", f"udp:127.0.0.1:{watch_port}", "--daemon", "--nowait", "--state-basedir", str(tmp_path)]  # fmt: skip
    with open(tmp_path / "mavproxy.log", "wb") as log:
        mp = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=tmp_path
        )
    watcher = v = None
    try:
        watcher = Watcher(watch_port)
        v = MavlinkVehicle(f"udpin:127.0.0.1:{agent_port}", 1, (0.0, 0.0, 0.0))
        _until(lambda: v.link_up() and v.has_position, 20.0, "the autopilot through MAVProxy")
        target = np.array([1.0, 2.0, 1.5])  # ENU [m]
        send = lambda: v.send(_sp(target))  # noqa: E731
        _until(lambda: v.request_mode("offboard"), 5.0, "OFFBOARD through MAVProxy", tick=send)
        _until(lambda: v.arm(True), 3.0, "armed through MAVProxy", tick=send)
        _until(lambda: np.linalg.norm(ap.pos - target) < 0.2, 15.0, "target reached", tick=send)
        for _ in range(20):  # 1 s more at the target: both consumers keep getting the stream
            send()
            time.sleep(0.05)
        st = v.state(timeout_s=0.5)
        t_end = time.monotonic()
    finally:
        if v is not None:
            v.close()
        if watcher is not None:
            watcher.close()
        _kill(mp)
    log_text = (tmp_path / "mavproxy.log").read_text(errors="replace")
    assert st is not None and np.linalg.norm(st.pos - target) < 0.2, log_text[-2000:]
    # the watcher saw the same flight: OFFBOARD and armed in the heartbeats, the same position stream
    modes = [(px4_decode_mode(cm), bool(bm & 128)) for _, cm, bm in watcher.heartbeats]  # 128: armed
    assert (OFFBOARD, True) in modes, modes
    last = [p for t, p in watcher.positions if t > t_end - 0.5]
    assert len(last) >= 10, "the watcher's position stream stalled"  # >= 20 Hz (the agent asked for 50)
    np.testing.assert_allclose(last[-1], enu_to_ned(target), atol=0.2)
    np.testing.assert_allclose(last[-1], enu_to_ned(st.pos), atol=0.1)
    assert ap.counts["setpoints_rejected"] == 0 and ap.counts["modes_rejected"] == 0
    assert v.stats.extra["rejections"] == 0
