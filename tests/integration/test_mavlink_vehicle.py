"""``MavlinkVehicle`` (the agent's side) against the simulated PX4 / ArduPilot endpoints (``sim.mavlink``),
two UAVs with different LOCAL_NED origins, over UDP on 127.0.0.1: telemetry into the common ENU frame, the
offboard start-up (1 s of setpoints first), flying to a setpoint, newest-state reads, link loss."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from agents.mavlink_vehicle import TYPE_MASK, MavlinkVehicle
from agents.vehicle import Setpoint, Vehicle
from sim.mavlink import px4
from sim.mavlink.fleet import Fleet
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration

HOMES = np.array([[0.0, 0.0, 0.0], [5.0, -3.0, 0.0]])  # world ENU [m]: each autopilot's LOCAL_NED origin


def _udp_port() -> int:
    return free_ports(1, udp=True)[0]


def _Flag() -> SimpleNamespace:
    return SimpleNamespace(requested=False)  # the fleet thread's stop flag


@pytest.fixture(params=["px4", "ardupilot"])
def fleet_and_vehicles(request):
    ports = [_udp_port() for _ in HOMES]
    fleet = Fleet(HOMES, request.param, remotes=[("127.0.0.1", p) for p in ports], sysids=[1, 2])
    seen: list[tuple[int, int]] = []
    for ap in fleet.autopilots:  # record what reaches the autopilots (frame, type_mask)
        orig = ap.setpoint

        def spy(now, frame, type_mask, *a, _orig=orig):
            seen.append((frame, type_mask))
            return _orig(now, frame, type_mask, *a)

        ap.setpoint = spy
    flag = _Flag()
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    vehicles = []
    try:
        vehicles = [MavlinkVehicle(f"udpin:127.0.0.1:{p}", i + 1, HOMES[i]) for i, p in enumerate(ports)]
        yield fleet, vehicles, seen, flag, th
    finally:
        for v in vehicles:
            v.close()
        flag.requested = True
        th.join(5.0)
        fleet.close()


def _sp(pos, vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)) -> Setpoint:
    return Setpoint(
        0,
        0.0,
        np.zeros(3),
        np.array(acc, float),
        np.array(pos, float),
        np.array(vel, float),
        np.zeros((1, 6)),
        "ok",
        0.0,
    )


def _until(pred, timeout: float, what: str, tick=None, dt: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if tick is not None:
            tick()
        if pred():
            return
        time.sleep(dt)
    raise AssertionError(f"timed out after {timeout} s: {what}")


def test_mavlink_vehicle_flies_a_setpoint(fleet_and_vehicles):
    fleet, (v0, v1), seen, flag, th = fleet_and_vehicles
    assert isinstance(v1, Vehicle)
    flav = fleet.autopilots[0].fl.name
    for v, home in zip((v0, v1), HOMES, strict=True):  # both LOCAL_NED read 0: the origin puts them apart
        _until(lambda v=v: v.link_up(), 3.0, "heartbeat")
        st = _wait_state(v)
        np.testing.assert_allclose(st.pos, home, atol=1e-3)
        assert st.health == "ok"
    _until(lambda: v1.capabilities is not None, 3.0, "AUTOPILOT_VERSION")
    ep = fleet.endpoints[1]
    lpn = 32  # LOCAL_POSITION_NED asked at 50 Hz
    _until(lambda: abs(ep.intervals[lpn] - 0.02) < 1e-9, 3.0, "SET_MESSAGE_INTERVAL honoured")
    if flav == "px4":
        _until(lambda: {"COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= v1.params.keys(), 3.0, "PX4 params")
        assert v1.params["COM_OF_LOSS_T"] == pytest.approx(1.0) and v1.params["COM_OBL_RC_ACT"] == 0
    target = HOMES[1] + np.array([1.0, 1.0, 2.0])
    if flav == "ardupilot":  # GUIDED, arm, take off; then the setpoints fly
        _until(lambda: v1.request_mode("offboard"), 3.0, "GUIDED")
        _until(lambda: v1.arm(True), 3.0, "armed")
        _until(lambda: v1.takeoff(1.5), 3.0, "NAV_TAKEOFF accepted")
        _until(lambda: _wait_state(v1).pos[2] > 1.3, 8.0, "takeoff")
    else:
        t0 = time.monotonic()
        _until(lambda: v1.request_mode("offboard"), 4.0, "OFFBOARD", tick=lambda: v1.send(_sp(target)))
        assert time.monotonic() - t0 >= 1.0  # setpoints streamed >= 1 s before DO_SET_MODE(1, 6, 0)
        assert fleet.autopilots[1].counts["modes_rejected"] == 0
        _until(lambda: v1.arm(True), 3.0, "armed", tick=lambda: v1.send(_sp(target)))
    _until(
        lambda: np.linalg.norm(_wait_state(v1).pos - target) < 0.3,
        12.0,
        "target reached",
        tick=lambda: v1.send(_sp(target)),
    )
    truth = fleet.autopilots[1].pos
    assert np.linalg.norm(truth - target) < 0.3  # the world truth agrees with the common-frame state
    assert seen and all(f == 1 and m == TYPE_MASK for f, m in seen)  # LOCAL_NED, 3072, no force bit
    assert fleet.autopilots[0].pos[2] < 0.01  # the other UAV stayed on the ground

    time.sleep(0.5)  # a slow reader gets the newest state, the backlog counted as skipped
    skipped = v1.stats.skipped
    st = v1.state()
    assert v1.stats.skipped - skipped >= 15  # 50 Hz x 0.5 s, less the one handed out
    assert abs(st.t - v1.clock()) < 0.05
    if flav == "px4":  # the agent stops: PX4 holds after COM_OF_LOSS_T
        time.sleep(1.5)
        assert fleet.autopilots[1].mode == px4.HOLD and fleet.autopilots[1].counts["failsafes"] == 1

    flag.requested = True  # the autopilot goes silent: link down after the heartbeat timeout
    th.join(5.0)
    _until(lambda: v1.link_up() is False, 3.0, "link down")
    assert v1.stats.extra["link_losses"] == 1
    assert v1.state(timeout_s=0.2) is None or v1.state(timeout_s=0.2) is None


def _wait_state(v: MavlinkVehicle):
    st = v.state(timeout_s=1.0)
    assert st is not None, "no LOCAL_POSITION_NED"
    return st
