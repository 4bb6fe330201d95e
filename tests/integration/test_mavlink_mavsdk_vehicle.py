"""``MavlinkVehicle`` (the agent's side, as production configures it) against a vehicle built from MAVSDK 4.x's
own server plugins: ``ActionServer``, ``TelemetryServer``, ``ParamServer`` and ``MavlinkDirectServer`` on one
MAVSDK instance configured as an ``AUTOPILOT`` component (system 3, component 1), in this process. The MAVLink
stack of that vehicle is MAVSDK's C++ library (``libcmavsdk.so`` in the ``mavsdk`` wheel), none of ours.

Transport: MAVSDK's ``raw://`` connection, its bytes carried over one UDP socket bound to ``127.0.0.1`` (an
ephemeral port) that sends only to ``127.0.0.1:port``, where the agent listens (``udpin:127.0.0.1:port``, as
in production). MAVSDK's own ``udpout://`` binds its socket to ``0.0.0.0`` (seen with ``ss -uanp``; it has no
option for the address), and its ``udpin://`` waits for the peer's first datagram, which a pymavlink
``udpin:`` peer never sends first. Everything MAVLink (heartbeats, commands, ACKs, parameters, telemetry)
is MAVSDK's.

The app on top (what a MAVSDK-based autopilot has to do itself: MAVSDK only speaks the protocol) is a point
mass that flies to the newest ``SET_POSITION_TARGET_LOCAL_NED`` position (received through
``MavlinkDirectServer``) while armed in OFFBOARD, with PX4's offboard rules on top of ``ActionServer``'s mode
switch: OFFBOARD allowed (``set_allowable_flight_modes(can_guided_mode=...)``) only while the newest setpoint
is younger than ``COM_OF_LOSS_T``; in OFFBOARD, no setpoint for longer -> the ``COM_OBL_RC_ACT`` action (4:
Land, else Hold) by ``set_flight_mode``; landed after a flight -> disarmed (``set_armed_state``). It
publishes LOCAL_POSITION_NED (``publish_position_velocity_ned``) at 50 Hz, ATTITUDE at 25 Hz, SYS_STATUS and
EXTENDED_SYS_STATE at 2 Hz.

Everything is closed in the fixture's ``finally``; skipped without ``mavsdk`` >= 4.1 (dev / mavlink extra).
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.mavlink_io import STREAMS
from agents.mavlink_vehicle import TYPE_MASK, MavlinkVehicle
from agents.vehicle import Setpoint
from swarmrt.frames import enu_to_ned, ned_to_enu
from swarmrt.mavlink_codec import DEFAULT_ORIGIN, geodetic, px4_decode_mode
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration

mavsdk = pytest.importorskip(
    "mavsdk", minversion="4.1", reason="mavsdk 4.x (dev / mavlink extra) not installed"
)
from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes, FlightMode  # noqa: E402
from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer, MavlinkMessage  # noqa: E402
from mavsdk.plugins.param_server import ParamServer  # noqa: E402
from mavsdk.plugins.telemetry_server import (  # noqa: E402
    AngularVelocityBody,
    Battery,
    EulerAngle,
    LandedState,
    Position,
    PositionNed,
    PositionVelocityNed,
    TelemetryServer,
    VelocityNed,
    VtolState,
)

SYSID = 3
ORIGIN = np.array([5.0, -3.0, 0.4])  # world ENU [m] of the MAVSDK vehicle's LOCAL_NED origin (per-drone)
START_NED = (1.5, -2.0, 0.0)  # where it sits, in its own LOCAL_NED [m]
# not PX4's defaults; COM_OBL_RC_ACT 4 (Land) tells the bytewise encoding from C-cast (0 reads 0 in both)
PARAMS = {"COM_OF_LOSS_T": 0.8, "COM_OBL_RC_ACT": 4}
KP, VMAX, VLAND = 1.5, 2.0, 1.0  # position gain [1/s], speed limit [m/s], landing speed [m/s]


class MavsdkAutopilot:
    """System ``sysid``, component 1 (AUTOPILOT), sending to ``127.0.0.1:remote_port``; starts at ``start_ned``.

    ``params``: name -> value provided by ``ParamServer`` (float -> REAL32, int -> INT32).
    Recorded for the test: ``setpoints`` (monotonic, fields dict of each SET_POSITION_TARGET_LOCAL_NED as
    MAVSDK decoded it), ``commands`` (monotonic, COMMAND_LONG fields), ``mode_events`` / ``arm_events``
    (ActionServer callbacks), ``published`` (monotonic, p_ned (3,), v_ned (3,)), ``wire`` (message type ->
    count of what MAVSDK sent).
    """

    def __init__(
        self,
        sysid: int,
        remote_port: int,
        params: dict[str, float | int],
        start_ned=(0.0, 0.0, 0.0),
        rate_hz: float = 50.0,
    ) -> None:
        self.sysid, self.rate_hz, self.params = sysid, rate_hz, dict(params)
        self.p = np.array(start_ned, dtype=float)
        self.v = np.zeros(3)
        self.ground_z = float(self.p[2])
        self.mode, self.armed, self.flew = FlightMode.READY, False, False
        self.failsafes = 0
        self.error: BaseException | None = None  # what ended the app's thread, if anything did
        self.setpoints: list[tuple[float, dict]] = []
        self.commands: list[tuple[float, dict]] = []
        self.mode_events: list[tuple[str, str]] = []
        self.arm_events: list[tuple[str, bool]] = []
        self.published: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.wire: dict[str, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._remote = ("127.0.0.1", int(remote_port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)

        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT)
        cfg.system_id, cfg.component_id = sysid, 1
        self.m = mavsdk.Mavsdk(cfg)
        self._threads: list[threading.Thread] = []
        try:
            res = self.m.add_any_connection("raw://")
            if res != mavsdk.ConnectionResult.SUCCESS:
                raise RuntimeError(f"MAVSDK raw:// connection: {res!r}")
            self.m.subscribe_raw_bytes_to_be_sent(self._out)
            sc = self.m.server_component()
            self.action, self.telemetry = ActionServer(sc), TelemetryServer(sc)
            self.param, self.direct = ParamServer(sc), MavlinkDirectServer(sc)
            for name, value in self.params.items():
                if isinstance(value, int):
                    self.param.provide_param_int(name, value)
                else:
                    self.param.provide_param_float(name, float(value))
            self.action.set_armable(True, True)
            self.action.set_disarmable(True, True)
            self._guided_allowed: bool | None = None
            self._allow_guided(False)
            self.action.subscribe_flight_mode_change(self._on_mode)
            self.action.subscribe_arm_disarm(self._on_arm)
            self.direct.subscribe_message("SET_POSITION_TARGET_LOCAL_NED", self._on_setpoint)
            self.direct.subscribe_message("COMMAND_LONG", self._on_command)
            for target in (self._rx, self._loop):
                self._threads.append(threading.Thread(target=target, daemon=True, name="mavsdk-ap"))
                self._threads[-1].start()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ transport (raw:// <-> UDP on 127.0.0.1)
    def _out(self, data: bytes) -> None:  # MAVSDK's thread: one MAVLink message to send
        try:
            self.sock.sendto(data, self._remote)
        except OSError:
            return
        for msg in self._parser.parse_buffer(data) or []:
            t = msg.get_type()
            self.wire[t] = self.wire.get(t, 0) + 1

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                continue
            self.m.pass_received_raw_bytes(data)

    # ------------------------------------------------------------------ MAVSDK callbacks
    def _on_setpoint(self, msg, _ud=None) -> None:
        with self._lock:
            self.setpoints.append((time.monotonic(), json.loads(msg.fields_json)))

    def _on_command(self, msg, _ud=None) -> None:
        with self._lock:
            self.commands.append((time.monotonic(), json.loads(msg.fields_json)))

    def _on_mode(self, result, mode, _ud=None) -> None:
        with self._lock:
            self.mode_events.append((result.name, mode.name))
            if result.name == "SUCCESS":
                self.mode = mode

    def _on_arm(self, result, arm_disarm, _ud=None) -> None:
        with self._lock:
            self.arm_events.append((result.name, bool(arm_disarm.arm)))
            if result.name == "SUCCESS":
                self.armed = bool(arm_disarm.arm)

    def _allow_guided(self, ok: bool) -> None:
        if ok != self._guided_allowed:  # OFFBOARD is ActionServer's "guided" mode
            self.action.set_allowable_flight_modes(
                AllowableFlightModes(can_guided_mode=ok, can_auto_land_mode=True, can_auto_loiter_mode=True)
            )
            self._guided_allowed = ok

    # ------------------------------------------------------------------ the app: PX4 rules, point mass, telemetry
    def _loop(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # surfaced by the test (a dead app thread would look like a silent peer)
            self.error = exc
            raise

    def _run(self) -> None:
        dt, k = 1.0 / self.rate_hz, 0
        nxt = time.monotonic()
        while not self._stop.is_set():
            nxt += dt
            time.sleep(max(0.0, nxt - time.monotonic()))
            now = time.monotonic()
            loss_t = self.param.retrieve_param_float("COM_OF_LOSS_T")
            with self._lock:
                last = self.setpoints[-1] if self.setpoints else None
                mode, armed = self.mode, self.armed
            fresh = last is not None and now - last[0] < loss_t
            self._allow_guided(fresh)  # PX4's offboardCheck: a setpoint younger than COM_OF_LOSS_T
            if mode == FlightMode.OFFBOARD and not fresh:  # offboard loss -> COM_OBL_RC_ACT
                act = self.param.retrieve_param_int("COM_OBL_RC_ACT")
                mode = FlightMode.LAND if act == 4 else FlightMode.HOLD
                self.action.set_flight_mode(mode)
                with self._lock:
                    self.mode = mode
                self.failsafes += 1
            self._step(dt, mode, armed, last)
            k += 1
            pv = PositionVelocityNed(PositionNed(*self.p), VelocityNed(*self.v))
            self.telemetry.publish_position_velocity_ned(pv)
            with self._lock:
                self.published.append((time.monotonic(), self.p.copy(), self.v.copy()))
            if k % 2 == 0:
                yaw = float(np.degrees(np.arctan2(self.v[1], self.v[0]))) if self.flew else 0.0
                self.telemetry.publish_attitude(
                    EulerAngle(0.0, 0.0, yaw, 0), AngularVelocityBody(0.0, 0.0, 0.0)
                )
            if k % int(self.rate_hz / 2) == 0:
                self.telemetry.publish_sys_status(Battery(16.0, 80.0), True, True, True, True, True)
                landed = LandedState.IN_AIR if self.p[2] < self.ground_z - 0.05 else LandedState.ON_GROUND
                self.telemetry.publish_extended_sys_state(VtolState.MC, landed)

    def _step(self, dt: float, mode, armed: bool, last) -> None:
        if not armed:
            self.v[:] = 0.0
            return
        if mode == FlightMode.OFFBOARD and last is not None:
            f = last[1]
            err = np.array([f["x"], f["y"], f["z"]]) - self.p
            v = KP * err
            n = np.linalg.norm(v)
            self.v = v if n <= VMAX else v * (VMAX / n)
        elif mode == FlightMode.LAND:
            self.v = np.array([0.0, 0.0, VLAND])
        else:  # Hold (and anything else): stop where it is
            self.v[:] = 0.0
        self.p = self.p + self.v * dt
        if self.p[2] < self.ground_z - 0.05:
            self.flew = True
        if self.p[2] >= self.ground_z:  # ground contact
            self.p[2], self.v[2] = self.ground_z, 0.0
            if self.flew and mode == FlightMode.LAND:  # landed -> disarm
                self.action.set_armed_state(False)
                with self._lock:
                    self.armed, self.flew = False, False

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(2.0)
        self.m.destroy()
        self.sock.close()


# ---------------------------------------------------------------------------------------------- the test
@pytest.fixture
def agent_and_mavsdk():
    """``make(**vehicle_kwargs) -> (v, ap)``: our ``MavlinkVehicle`` listening on 127.0.0.1:port, the MAVSDK
    vehicle sending there; both closed at the end, also when the test fails; the app's thread must not die."""
    made: list = []

    def make(**kw):
        port = free_ports(1, udp=True)[0]
        made.append(MavlinkVehicle(f"udpin:127.0.0.1:{port}", SYSID, ORIGIN, **kw))
        made.append(MavsdkAutopilot(SYSID, port, PARAMS, START_NED))
        return made[-2], made[-1]

    try:
        yield make
    finally:
        for x in reversed(made):
            x.close()
    for x in made:
        assert getattr(x, "error", None) is None, f"the MAVSDK vehicle's app thread died: {x.error!r}"


def _sp(pos, vel, acc) -> Setpoint:
    z = np.zeros(3)
    return Setpoint(0, 0.0, z, np.asarray(acc, float), np.asarray(pos, float), np.asarray(vel, float),
                    np.zeros((1, 6)), "ok", 0.0)  # fmt: skip


def _until(pred, timeout: float, what: str, tick=None, dt: float = 0.05) -> float:
    """Seconds until ``pred()`` (``tick()`` before each look); AssertionError after ``timeout``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if tick is not None:
            tick()
        if pred():
            return time.monotonic() - t0
        time.sleep(dt)
    raise AssertionError(f"timed out after {timeout} s: {what}")


def _heartbeat(v: MavlinkVehicle) -> tuple[tuple[int, int], bool]:
    """PX4 (main, sub) mode and armed, from the newest heartbeat our side decoded."""
    hb = v._newest["HEARTBEAT"][1]
    return px4_decode_mode(hb.custom_mode), bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


def test_mavlink_vehicle_against_mavsdk_server_plugins(agent_and_mavsdk, caplog):
    caplog.set_level(logging.INFO, logger="agents.mavlink_vehicle")
    v, ap = agent_and_mavsdk()

    # discovery: MAVSDK's heartbeat says MAV_AUTOPILOT_GENERIC, MAV_TYPE_GENERIC; our side takes PX4 modes
    _until(lambda: v.link_up(), 5.0, "the MAVSDK vehicle's heartbeat")
    assert v.autopilot == mav.MAV_AUTOPILOT_GENERIC and v.is_px4()
    assert v._newest["HEARTBEAT"][1].type == mav.MAV_TYPE_GENERIC  # the Python binding sets no MAV_TYPE

    # start-up: 4 streams asked (SET_MESSAGE_INTERVAL, each ACKed by TelemetryServer), AUTOPILOT_VERSION,
    # then COM_OF_LOSS_T / COM_OBL_RC_ACT from ParamServer
    _until(lambda: PARAMS.keys() <= v.params.keys(), 5.0, "COM_OF_LOSS_T and COM_OBL_RC_ACT from ParamServer")
    assert v._streams_ok == set(STREAMS)
    asked = {
        (c["param1"], c["param2"]) for _, c in ap.commands if c["command"] == mav.MAV_CMD_SET_MESSAGE_INTERVAL
    }
    assert (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000.0) in asked  # 50 Hz
    # MAVSDK's AUTOPILOT_VERSION announces MAVLINK2 only, no parameter encoding: our side falls back to the
    # bytewise encoding its ParamServer uses (COM_OBL_RC_ACT = 4 is 5.6e-45 on the wire)
    caps = v.capabilities
    assert caps & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert not caps & (
        mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    )
    assert "announces no parameter encoding" in caplog.text and "taking bytewise" in caplog.text
    assert v.params["COM_OF_LOSS_T"] == pytest.approx(0.8) and v.params["COM_OBL_RC_ACT"] == 4

    # telemetry: the newest state is what MAVSDK published, moved into the common ENU frame
    st = v.state(timeout_s=1.0)
    assert st is not None
    np.testing.assert_allclose(st.pos, ORIGIN + ned_to_enu(np.array(START_NED)), atol=1e-6)
    _until(lambda: "SYS_STATUS" in v._newest, 2.0, "SYS_STATUS")
    assert v.health() == "ok"  # publish_sys_status(all sensors healthy)

    # OFFBOARD after 1 s of setpoints (the app allows it only with a setpoint younger than COM_OF_LOSS_T)
    target = np.array([4.0, 0.5, 2.0])  # world ENU [m]
    vel, acc = np.array([0.1, 0.2, 0.3]), np.array([0.01, -0.02, 0.03])  # feed-forward: checked on the wire
    send = lambda: v.send(_sp(target, vel, acc))  # noqa: E731
    t_first = time.monotonic()
    took = _until(lambda: v.request_mode("offboard"), 4.0, "OFFBOARD", tick=send)
    assert took >= v.prestream_s
    modes = [(t, c) for t, c in ap.commands if c["command"] == mav.MAV_CMD_DO_SET_MODE]
    assert modes and all(t - t_first >= v.prestream_s - 0.05 for t, _ in modes)
    assert all((c["param1"], c["param2"], c["param3"]) == (1.0, 6.0, 0.0) for _, c in modes)
    assert ("SUCCESS", "OFFBOARD") in ap.mode_events
    _until(lambda: v.arm(True), 3.0, "armed (heartbeat)", tick=send)
    assert ("SUCCESS", True) in ap.arm_events and ap.armed
    _until(lambda: _heartbeat(v) == ((6, 0), True), 2.0, "OFFBOARD + armed in MAVSDK's heartbeat", tick=send)
    assert v.stats.extra["rejections"] == 0 and v.stats.extra["acks"] >= len(STREAMS) + 2

    # the flight: the newest state while moving is the newest sample MAVSDK published (position and velocity)
    _until(lambda: (s := v.state(timeout_s=0.1)) is not None and np.linalg.norm(s.vel) > 0.5, 3.0, "moving",
           tick=send)  # fmt: skip
    st, now = v.state(timeout_s=0.1), time.monotonic()
    p_ned = enu_to_ned(st.pos - ORIGIN)
    with ap._lock:
        match = [(t, p, vv) for t, p, vv in ap.published if np.allclose(p, p_ned, atol=1e-5)]
    assert match, "our state is no position MAVSDK published"
    t_pub, _, v_ned = match[-1]
    np.testing.assert_allclose(st.vel, ned_to_enu(v_ned), atol=1e-5)
    assert now - t_pub < 0.2  # the newest, not a backlog (0.2 s: production's STALE_S)
    _until(lambda: (s := v.state(timeout_s=0.1)) is not None and np.linalg.norm(s.pos - target) < 0.05, 10.0,
           "target reached", tick=send)  # fmt: skip
    # loopback: MAVSDK decoded every setpoint we sent
    _until(lambda: len(ap.setpoints) == v.stats.setpoints, 1.0, "every setpoint at MAVSDK")
    with ap._lock:
        got = [f for _, f in ap.setpoints]
    want_p, want_v, want_a = enu_to_ned(target - ORIGIN), enu_to_ned(vel), enu_to_ned(acc)
    for f in got:
        assert f["type_mask"] == TYPE_MASK and f["coordinate_frame"] == mav.MAV_FRAME_LOCAL_NED
        assert (f["target_system"], f["target_component"]) == (SYSID, 1)
        np.testing.assert_allclose([f["x"], f["y"], f["z"]], want_p, atol=1e-5)
        np.testing.assert_allclose([f["vx"], f["vy"], f["vz"]], want_v, atol=1e-6)
        np.testing.assert_allclose([f["afx"], f["afy"], f["afz"]], want_a, atol=1e-6)

    # offboard loss: the app's COM_OBL_RC_ACT (4) lands it and disarms; our side counts one failsafe
    _until(lambda: _heartbeat(v) == ((4, 6), True), 3.0, "AUTO.LAND in MAVSDK's heartbeat")
    assert ap.failsafes == 1 and v.stats.extra["failsafes"] == 1
    _until(lambda: not _heartbeat(v)[1], 5.0, "disarmed after landing (heartbeat)")
    st = v.state(timeout_s=0.5)
    np.testing.assert_allclose(st.pos, [target[0], target[1], ORIGIN[2]], atol=0.06)

    # a mode MAVSDK 4.1's ActionServer never allows (no AllowableFlightModes flag for AUTO.LOITER): our side
    # gets TEMPORARILY_REJECTED, counts it, keeps asking (False), and nothing else changes
    assert not v.request_mode("hold")
    _until(lambda: mav.MAV_CMD_DO_SET_MODE in v._acks, 2.0, "the ACK of DO_SET_MODE(hold)")
    if v._acks[mav.MAV_CMD_DO_SET_MODE] == mav.MAV_RESULT_ACCEPTED:  # a later MAVSDK may allow it
        _until(lambda: v.request_mode("hold"), 2.0, "Hold")
    else:
        assert v._acks[mav.MAV_CMD_DO_SET_MODE] == mav.MAV_RESULT_TEMPORARILY_REJECTED
        assert v.stats.extra["rejections"] == 1 and ("COMMAND_DENIED", "HOLD") in ap.mode_events
        assert not v.request_mode("hold") and ap.mode == FlightMode.LAND
    assert v.stats.decode_errors == 0 and v.stats.extra["send_errors"] == 0 and v.link_up()
    print(f"MAVSDK {ap.m.version()} sent {ap.wire}; agent {v.stats}")


def test_geodetic_origin_from_mavsdk_home_position(agent_and_mavsdk):
    """``vehicle.geo_origin``: the LOCAL_NED origin from the MAVSDK vehicle's HOME_POSITION. MAVSDK 4.1's
    ``TelemetryServer.publish_home`` sends the latitude and longitude it is given but altitude 0 (and local
    x, y, z 0), whatever ``Position`` it gets: the origin is right horizontally, wrong in height by the
    geodetic origin's altitude. An app that needs a correct HOME_POSITION sends it itself through
    ``MavlinkDirectServer``; our side follows the change."""
    v, ap = agent_and_mavsdk(geo_origin=DEFAULT_ORIGIN)
    lat, lon, alt0 = geodetic(DEFAULT_ORIGIN, ORIGIN)  # home at the LOCAL_NED origin (local 0, 0, 0)
    ap.telemetry.publish_home(Position(lat, lon, alt0, 0.0))
    assert v.state(timeout_s=0.3) is None  # no state before the origin is known
    _until(lambda: v.has_origin, 5.0, "HOME_POSITION (requested until it arrives)")
    np.testing.assert_allclose(v.origin[:2], ORIGIN[:2], atol=0.02)  # 1e-7 deg quantisation: ~1 cm
    mavsdk_alt_mm = v._newest["HOME_POSITION"][1].altitude
    if mavsdk_alt_mm == 0:  # MAVSDK 4.1: publish_home drops the altitude (sea level)
        assert v.origin[2] == pytest.approx(-DEFAULT_ORIGIN[2], abs=0.02)
    else:  # a MAVSDK that sends it
        assert v.origin[2] == pytest.approx(ORIGIN[2], abs=0.02)

    # the app's own HOME_POSITION: home 1 m north, 2 m east, 0.5 m above its LOCAL_NED origin
    home_ned = np.array([1.0, 2.0, -0.5])
    lat, lon, alt = geodetic(DEFAULT_ORIGIN, ORIGIN + ned_to_enu(home_ned))
    fields = {"latitude": round(lat * 1e7), "longitude": round(lon * 1e7), "altitude": round(alt * 1e3),
              "x": home_ned[0], "y": home_ned[1], "z": home_ned[2], "q": [1.0, 0.0, 0.0, 0.0]}  # fmt: skip
    ap.direct.send_message(MavlinkMessage("HOME_POSITION", SYSID, 1, 0, 0, json.dumps(fields)))
    _until(lambda: np.linalg.norm(v.origin - ORIGIN) < 0.02, 3.0, "the origin from the app's HOME_POSITION")
    time.sleep(1.5)  # MAVSDK does not send its own (altitude 0) HOME_POSITION over it again
    np.testing.assert_allclose(v.origin, ORIGIN, atol=0.02)
    st = v.state(timeout_s=1.0)
    np.testing.assert_allclose(st.pos, ORIGIN + ned_to_enu(np.array(START_NED)), atol=0.02)
    print(f"HOME_POSITION altitude from publish_home: {mavsdk_alt_mm} mm (given {alt0:.2f} m)")
