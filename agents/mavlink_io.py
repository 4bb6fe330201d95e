"""The link half of :class:`~agents.mavlink_vehicle.MavlinkVehicle`: sending, the receiver thread (newest of each
message kept, heartbeat modes, ACKs, capabilities, parameters, HOME_POSITION) and the service thread (1 Hz
heartbeat as ``MAV_TYPE_ONBOARD_CONTROLLER``, start-up requests re-sent until answered). A mixin: the state it
reads and writes is made in ``MavlinkVehicle.__init__``.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.vehicle import VehicleStats
from swarmrt.frames import ned_to_enu
from swarmrt.mavlink_codec import decode as decode_param
from swarmrt.mavlink_codec import enu_from_geodetic

log = logging.getLogger("agents.mavlink_vehicle")  # one logger for the vehicle and its link

COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
STREAMS = ("LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE")


def same_param(got: object, want: float) -> bool:
    """A parameter read back (float) equal to ``want`` to REAL32 precision."""
    return isinstance(got, float) and abs(got - want) <= 1e-6 * max(1.0, abs(want))


class MavlinkLink:
    """Sending and the two threads of a MAVLink vehicle (see the module docstring)."""

    sysid: int
    conn: object
    stats: VehicleStats
    _stop: threading.Event
    _param_errors: set[str]  # parameters that did not decode (each logged once)
    _param_guessed: bool  # the parameter encoding was not announced, taken by the autopilot (logged once)
    set_params: dict[str, float]  # written at start-up (MavlinkVehicle.params_written)
    _param_sent: set[str]  # set_params names whose PARAM_SET was logged

    def _send(self, msg) -> bool:
        try:
            with self._send_lock:
                self.conn.mav.send(msg)
            return True
        except OSError:  # a udpin link before its peer is known, a serial hiccup: count, never raise
            self.stats.extra["send_errors"] += 1
            return False

    def _command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(mav.MAVLink_command_long_message(self.sysid, 1, cmd, 0, *p))

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, mav.MAVError):
                self.stats.decode_errors += 1
                continue
            if m is None:
                continue
            t = m.get_type()
            if t == "BAD_DATA":
                self.stats.decode_errors += 1
                continue
            if m.get_srcSystem() != self.sysid or m.get_srcComponent() != 1:
                continue
            self._on_message(t, m)

    def _on_message(self, t: str, m) -> None:
        now = self._last_rx = time.monotonic()
        if t == "HEARTBEAT":  # known before the heartbeat is seen (link_up): a start-up that read the
            if self.autopilot is None:  # flavour in between took PX4 for ArduPilot (measured: 2 runs in 5)
                log.info("sys%d: autopilot %d (type %d) found", self.sysid, m.autopilot, m.type)
            self.autopilot = m.autopilot
        with self._lock:
            self._newest[t] = (now, m)
            if t == "LOCAL_POSITION_NED":
                self._lpn_seq += 1
                self._lock.notify_all()
        if t == "HEARTBEAT":
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            if self._armed_seen and not armed:
                self._acks.pop(mav.MAV_CMD_NAV_TAKEOFF, None)  # a new flight needs a new takeoff
            self._armed_seen = armed
            if m.custom_mode != self._mode_seen:
                self._acks.pop(mav.MAV_CMD_DO_SET_MODE, None)  # the heartbeat now tells the mode
                if self._mode_seen is not None:
                    self.stats.extra["mode_changes"] += 1
                    if self._mode_seen == self._last_req.get("mode_want"):  # left the mode asked for, unasked
                        self.stats.extra["failsafes"] += 1
                log.info("sys%d: autopilot mode %#x", self.sysid, m.custom_mode)
                self._mode_seen = m.custom_mode
        elif t == "COMMAND_ACK":
            self._acks[m.command] = m.result
            self.stats.extra["acks"] += 1
            if m.result != mav.MAV_RESULT_ACCEPTED:
                self.stats.extra["rejections"] += 1
                log.warning("sys%d: command %d answered %d", self.sysid, m.command, m.result)
            if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL and m.result == mav.MAV_RESULT_ACCEPTED:
                self._streams_ok.add(self._last_req.get("stream_name", ""))
        elif t == "HOME_POSITION" and self.geo_origin is not None:
            home = enu_from_geodetic(
                self.geo_origin, m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3
            )
            self.origin = home - ned_to_enu(np.array([m.x, m.y, m.z]))  # LOCAL_NED's origin in world ENU
            if not self.has_origin:
                log.info("sys%d: LOCAL_NED origin %s (world ENU, from HOME_POSITION)", self.sysid,
                         np.round(self.origin, 3).tolist())  # fmt: skip
            self.has_origin = True
        elif t == "AUTOPILOT_VERSION":
            self.capabilities = m.capabilities
        elif t == "PARAM_VALUE" and self.capabilities is not None:
            try:
                self.params[m.param_id] = decode_param(m.param_value, m.param_type, self._param_bytewise())
            except ValueError as exc:  # never let one parameter end the receiver thread
                self.stats.decode_errors += 1
                if m.param_id not in self._param_errors:
                    self._param_errors.add(m.param_id)
                    log.warning("sys%d: parameter %s not decoded: %s", self.sysid, m.param_id, exc)

    def _param_bytewise(self) -> bool:
        """The integer parameter encoding: the one AUTOPILOT_VERSION announces; with neither bit (a MAVSDK-based
        autopilot announces only MAVLINK2, and its ParamServer sends integers bytewise) by the autopilot:
        C-cast for ArduPilot, else bytewise (PX4's)."""
        caps = self.capabilities or 0
        if caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
            return True
        if caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
            return False
        bytewise = self.autopilot != mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        if not self._param_guessed:
            self._param_guessed = True
            log.info("sys%d: AUTOPILOT_VERSION announces no parameter encoding (capabilities %#x): taking %s",
                     self.sysid, caps, "bytewise" if bytewise else "C-cast")  # fmt: skip
        return bytewise

    def _write_params(self) -> None:
        """PARAM_SET (REAL32) of every ``set_params`` value the autopilot has not echoed yet (logged once each)."""
        for name, value in self.set_params.items():
            got = self.params.get(name)
            if same_param(got, value):
                continue
            if name not in self._param_sent:
                self._param_sent.add(name)
                log.info("sys%d: setting %s = %g (was %s)", self.sysid, name, value, got)
            self._send(mav.MAVLink_param_set_message(self.sysid, 1, name.encode(), float(value),
                                                     mav.MAV_PARAM_TYPE_REAL32))  # fmt: skip

    def _service(self) -> None:
        """1 Hz heartbeat; start-up requests re-sent each second until answered."""
        hb_next = setup_next = 0.0
        while not self._stop.wait(0.1):
            now = time.monotonic()
            if now >= hb_next:
                hb_next = now + 1.0
                self._send(
                    mav.MAVLink_heartbeat_message(
                        mav.MAV_TYPE_ONBOARD_CONTROLLER,
                        mav.MAV_AUTOPILOT_INVALID,
                        0,
                        0,
                        mav.MAV_STATE_ACTIVE,
                        3,
                    )
                )
            if self.autopilot is None or now < setup_next:
                continue
            setup_next = now + 0.3
            rates = {
                "LOCAL_POSITION_NED": self.rate_hz,
                "ATTITUDE": 20.0,
                "SYS_STATUS": 2.0,
                "EXTENDED_SYS_STATE": 2.0,
            }
            todo = [s for s in STREAMS if s not in self._streams_ok]
            if todo:  # one at a time, so each ACK says which stream it was
                name = todo[0]
                self._last_req["stream_name"] = name
                mid = getattr(mav, f"MAVLINK_MSG_ID_{name}")
                self._command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / rates[name])
            elif self.capabilities is None:
                self._command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            elif not self.has_origin:
                self._command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
            else:
                if self.is_px4():
                    for name in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT"):
                        if name not in self.params:
                            self._send(
                                mav.MAVLink_param_request_read_message(self.sysid, 1, name.encode(), -1)
                            )
                self._write_params()
