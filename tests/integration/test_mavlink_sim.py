"""The simulated MAVLink autopilots (``sim.mavlink``) against real peers on 127.0.0.1: raw pymavlink (a fleet
ticking in a thread) and MAVSDK 4.x (in-process C++ library) against ``python -m sim.mavlink`` as its own
process, killed in a finalizer so no process outlives a test."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink import px4
from sim.mavlink.fleet import Fleet
from sim.mavlink.params import decode, encode
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration

INT32 = mav.MAV_PARAM_TYPE_INT32
LOCAL = mav.MAV_FRAME_LOCAL_NED


# ---------------------------------------------------------------------------- over UDP, raw pymavlink
def _udp_port() -> int:
    return free_ports(1, udp=True)[0]


def _Flag() -> SimpleNamespace:
    return SimpleNamespace(requested=False)  # the fleet thread's stop flag


@pytest.fixture
def px4_link():
    """A 1-UAV PX4 fleet ticking in a thread, and a pymavlink peer on the port it sends to."""
    port = _udp_port()
    fleet = Fleet(np.zeros((1, 3)), "px4", remotes=[("127.0.0.1", port)], sysids=[7])
    flag = _Flag()
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=7, source_component=191)
    try:
        yield fleet, conn
    finally:
        flag.requested = True
        th.join(5.0)
        conn.close()
        fleet.close()


def _ack(conn, cmd: int, timeout: float = 2.0) -> int:
    m = conn.recv_match(
        type="COMMAND_ACK", blocking=True, timeout=timeout, condition=f"COMMAND_ACK.command=={cmd}"
    )
    assert m is not None, f"no COMMAND_ACK for {cmd}"
    return m.result


def _cmd(conn, cmd: int, *p: float) -> int:
    p = list(p) + [math.nan] * (7 - len(p))  # unused params NaN, as MAVSDK sends them
    conn.mav.command_long_send(7, 1, cmd, 0, *p)
    return _ack(conn, cmd)


def _newest(conn, mtype: str, timeout: float = 1.0):
    """The newest buffered ``mtype`` (recv_match alone returns the oldest one)."""
    last = conn.recv_match(type=mtype, blocking=True, timeout=timeout)
    while (m := conn.recv_match(type=mtype, blocking=False)) is not None:
        last = m
    return last


def _send_sp(conn, ned) -> None:
    conn.mav.set_position_target_local_ned_send(0, 7, 1, LOCAL, 3072, *ned, 0, 0, 0, 0, 0, 0, 0, 0)


def test_wire_identity_params_and_rates(px4_link):
    fleet, conn = px4_link
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.get_srcSystem() == 7 and hb.get_srcComponent() == 1
    assert px4.decode_mode(hb.custom_mode) == (4, 3) and not hb.base_mode & 128
    assert (
        _cmd(conn, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        == mav.MAV_RESULT_ACCEPTED
    )
    ver = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=2.0)
    assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    conn.mav.param_set_send(7, 1, b"COM_OBL_RC_ACT", encode(5, INT32, True), INT32)
    pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)
    assert pv.param_id == "COM_OBL_RC_ACT" and decode(pv.param_value, INT32, True) == 5
    conn.mav.param_request_list_send(7, 1)
    names = set()
    while (pv := conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)) is not None:
        names.add(pv.param_id)
        if len(names) == pv.param_count:
            break
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= names and len(names) == len(fleet.autopilots[0].params)
    lpn = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert _cmd(conn, mav.MAV_CMD_SET_MESSAGE_INTERVAL, lpn, 20_000) == mav.MAV_RESULT_ACCEPTED  # 50 Hz
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < 1.0:
        n += conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5) is not None
    assert 40 <= n <= 60
    assert _cmd(conn, 31999) == mav.MAV_RESULT_UNSUPPORTED  # an unknown command is still answered


def test_wire_offboard_entry_loss_and_hold(px4_link):
    fleet, conn = px4_link
    ap = fleet.autopilots[0]
    conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
    assert _cmd(conn, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    set_mode = (mav.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0)
    assert _cmd(conn, *set_mode) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoint yet
    target = (1.0, 0.5, -2.0)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:  # stream for 1 s first, as a companion must
        _send_sp(conn, target)
        time.sleep(0.05)
    assert _cmd(conn, *set_mode) == mav.MAV_RESULT_ACCEPTED
    t_end = time.monotonic() + 8.0
    while time.monotonic() < t_end:
        _send_sp(conn, target)
        time.sleep(0.05)
    lp = _newest(conn, "LOCAL_POSITION_NED")
    assert ap.mode == px4.OFFBOARD
    assert math.dist((lp.x, lp.y, lp.z), target) < 0.3
    at_loss = ap.pos.copy()
    time.sleep(1.6)  # the agent "dies": no setpoint for > COM_OF_LOSS_T (1 s)
    assert ap.mode == px4.HOLD and ap.counts["failsafes"] == 1
    time.sleep(2.0)
    assert np.linalg.norm(ap.pos - at_loss) < 0.5  # holds within 0.5 m
    hb = _newest(conn, "HEARTBEAT")
    assert hb.custom_mode == px4.HOLD and hb.base_mode & 128


# ---------------------------------------------------------------------------- MAVSDK against the sim process
def _wait(pred, timeout: float, what: str, dt: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if v := pred():
            return v
        time.sleep(dt)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def sim_process(tmp_path):
    """``start(flavour) -> (port, proc)``: ``python -m sim.mavlink`` with one UAV sending to a free port."""
    procs: list[subprocess.Popen] = []

    def start(flavour: str):
        port = _udp_port()
        cmd = [
            sys.executable,
            "-m",
            "sim.mavlink",
            "--n",
            "1",
            "--flavour",
            flavour,
            "--remote-base",
            str(port),
        ]
        err = open(tmp_path / f"sim{len(procs)}.log", "w")  # noqa: SIM115 -- closed with the process
        p = subprocess.Popen([*cmd, "--duration", "90"], stdout=subprocess.PIPE, stderr=err, text=True)
        err.close()
        procs.append(p)
        return port, p

    yield start
    for p in procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)
    assert all(p.poll() is not None for p in procs), "orphan sim process"


def _stop_report(p: subprocess.Popen) -> dict:
    p.terminate()
    out, _ = p.communicate(timeout=10.0)
    return json.loads(out.strip().splitlines()[-1])["per_uav"][0]


def _dist(pv, ned) -> float:
    p = pv.position
    return math.dist((p.north_m, p.east_m, p.down_m), ned)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mavsdk_companion_offboard(sim_process, flavour):
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.autopilot import Autopilot
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard, PositionNedYaw
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    port, proc = sim_process(flavour)
    m = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.COMPANION_COMPUTER)
    )
    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(10.0)
        assert system is not None, "MAVSDK discovered no autopilot"
        want = Autopilot.PX4 if flavour == "px4" else Autopilot.ARDUPILOT
        assert system.autopilot_type() == want
        tel, act, off = Telemetry(system), Action(system), Offboard(system)
        home = _wait(lambda: _fresh(tel.position_velocity_ned()), 5.0, "LOCAL_POSITION_NED in telemetry")
        assert _dist(home, (0.0, 0.0, 0.0)) < 0.01
        act.arm()
        _wait(tel.armed, 3.0, "armed in telemetry")
        start_ned = (0.0, 0.0, 0.0)
        if flavour == "ardupilot":  # GUIDED flies nothing on the ground: take off first
            act.set_takeoff_altitude(2.0)
            act.takeoff()
            start_ned = (0.0, 0.0, -2.0)
            _wait(lambda: _dist(tel.position_velocity_ned(), start_ned) < 0.15, 10.0, "takeoff altitude")
        target = (1.0, 2.0, -3.0)
        off.set_position_ned(PositionNedYaw(*target, 0.0))
        off.start()
        _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 3.0, "OFFBOARD in telemetry")
        t0 = time.monotonic()
        _wait(lambda: _dist(tel.position_velocity_ned(), target) < 0.3, 15.0, "the setpoint within 0.3 m")
        reach_s = time.monotonic() - t0
        off.stop()
        _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 3.0, "HOLD after offboard.stop()")
        held = tel.position_velocity_ned()
        time.sleep(1.0)
        assert _dist(tel.position_velocity_ned(), _ned(held)) < 0.3  # it holds
    finally:
        m.destroy()
    rep = _stop_report(proc)
    assert rep["modes_rejected"] == 0 and rep["setpoints_rejected"] == 0 and rep["failsafes"] == 0
    assert rep["setpoints"] > 20 and rep["link_bad"] == 0
    print(f"{flavour}: reached the setpoint {reach_s:.1f} s after offboard.start(); {rep}")


def _ned(pv) -> tuple[float, float, float]:
    p = pv.position
    return p.north_m, p.east_m, p.down_m


def _fresh(pv):
    """``pv`` once MAVSDK has a position (NaN before the first LOCAL_POSITION_NED), else None."""
    return pv if math.isfinite(pv.position.north_m) else None


# ---------------------------------------------------------------------------- swarmrt sim --standalone
def test_standalone_ardupilot_ground_station_sequence(tmp_path):
    """``swarmrt sim --config deploy/configs/mavlink-ardupilot.yaml --standalone``: 3 UAVs wait on the ground,
    disarmed; MAVProxy's ``mode GUIDED``, ``arm throttle``, ``takeoff 3`` (the same messages, from pymavlink)
    are each ACCEPTED and UAV 1 climbs to 3 m; SIGTERM ends it with its counters."""
    base = _udp_port()
    while any(_port_taken(base + i) for i in range(1, 3)):
        base = _udp_port()
    cmd = [sys.executable, "-m", "swarmrt.cli", "sim", "--config", "deploy/configs/mavlink-ardupilot.yaml",
           "--standalone", "--set", f"vehicle.remote_base={base}", "--set", "vehicle.bind_base=0"]  # fmt: skip
    conns = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{base + i}", source_system=255) for i in range(3)]
    err = open(tmp_path / "sim.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
    err.close()
    try:
        for i, c in enumerate(conns):
            hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=10.0)
            assert hb is not None and hb.get_srcSystem() == i + 1, f"no heartbeat from UAV {i}"
            assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and not hb.base_mode & 128
            assert c.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=3.0).landed_state == 1
        c = conns[1]
        c.target_system, c.target_component = 2, 1
        c.set_mode_apm(4)  # mode GUIDED
        assert _ack(c, mav.MAV_CMD_DO_SET_MODE) == mav.MAV_RESULT_ACCEPTED
        c.arducopter_arm()  # arm throttle
        assert _ack(c, mav.MAV_CMD_COMPONENT_ARM_DISARM) == mav.MAV_RESULT_ACCEPTED
        c.mav.command_long_send(2, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 3.0)  # takeoff 3
        assert _ack(c, mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 8.0
        while time.monotonic() < end and not (-_newest(c, "LOCAL_POSITION_NED").z > 2.9):
            time.sleep(0.1)
        assert -_newest(c, "LOCAL_POSITION_NED").z > 2.9
        gp = _newest(conns[0], "GLOBAL_POSITION_INT")
        assert abs(gp.relative_alt) < 10  # UAV 0 still on the ground [mm]
    finally:
        if proc.poll() is None:
            proc.terminate()
        out, _ = proc.communicate(timeout=10.0)
        for c in conns:
            c.close()
    assert proc.returncode == 0
    rep = json.loads(out.strip().splitlines()[-1])["per_uav"]
    assert [r["arms"] for r in rep] == [0, 1, 0] and rep[1]["modes_rejected"] == 0


def _port_taken(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False
