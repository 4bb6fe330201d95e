"""One simulated UAV as a MAVLink 2 endpoint on UDP: decodes what peers send, answers, streams telemetry.

Addressing as PX4 SITL's offboard link: the endpoint binds ``127.0.0.1:bind_port`` (0: any free port;
``bind_host`` instead of loopback when given) and sends to ``remote`` (UAV i: ``127.0.0.1:14540 + i`` by default); every address that sends it a datagram is
also answered (a ground station on the same socket, a router). It speaks as system ``sysid``, component 1
(``MAV_COMP_ID_AUTOPILOT1``) and takes messages addressed to that system (or broadcast, 0) from any system:
a companion computer uses the vehicle's own sysid.

Handled: ``COMMAND_LONG`` / ``COMMAND_INT`` (ARM_DISARM, DO_SET_MODE, NAV_TAKEOFF, NAV_LAND,
SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES; any other command is answered
``UNSUPPORTED``), each with a ``COMMAND_ACK``; ``SET_MODE``; ``SET_POSITION_TARGET_LOCAL_NED``;
``PARAM_REQUEST_LIST`` / ``PARAM_REQUEST_READ`` / ``PARAM_SET`` (answered with ``PARAM_VALUE``);
``TIMESYNC``. Unused command parameters may be NaN (MAVSDK sends NaN). With ``signing_key`` the endpoint
signs what it sends and takes only messages signed with that key (MAVLink 2 signing; :meth:`signing_counts`).

Telemetry (:mod:`sim.mavlink.telemetry`), each at its own interval, ``SET_MESSAGE_INTERVAL`` honoured
(0: the default, -1: off), no faster than the endpoint's tick. Nothing here blocks: :meth:`poll` drains the
socket, :meth:`stream` sends what is due.
"""

from __future__ import annotations

import errno
import logging
import math
import socket

from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink import telemetry
from sim.mavlink.autopilot import SimAutopilot
from sim.mavlink.px4 import decode_mode
from swarmrt.mavlink_codec import setup_signing

log = logging.getLogger(__name__)

FORCE_ARM_MAGIC = 21196


class Endpoint:
    """The endpoint of autopilot ``ap`` (see the module docstring); ``origin``: the shared geodetic origin
    (lat [deg], lon [deg], alt [m AMSL]) of the world ENU frame, for GLOBAL_POSITION_INT / HOME_POSITION."""

    def __init__(
        self,
        ap: SimAutopilot,
        remote: tuple[str, int],
        bind_port: int = 0,
        origin: tuple[float, float, float] = telemetry.DEFAULT_ORIGIN,
        signing_key: bytes | None = None,
        bind_host: str = "127.0.0.1",
    ) -> None:
        self.ap, self.remote, self.origin = ap, remote, origin
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind_host, bind_port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mav.MAVLink(None, srcSystem=ap.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self.mav.robust_parsing = True
        if (
            signing_key is not None
        ):  # MAVLink 2 signing required: unsigned / wrong-key messages never acted on
            setup_signing(self.mav, signing_key)
        self.peers: set[tuple[str, int]] = {remote}
        self.intervals = dict(telemetry.DEFAULT_INTERVALS)  # msg id -> interval [s] (<= 0: off)
        self._due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self.counts = {"rx": 0, "tx": 0, "bad": 0, "acks": 0, "send_errors": 0}
        self._closed = False
        self._after_ack: list = []

    # ------------------------------------------------------------------ I/O
    def poll(self, now: float) -> None:
        """Drain the socket and handle every message in it."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # ICMP port unreachable of an earlier send surfaces here on Linux
                if exc.errno == errno.ECONNREFUSED:
                    continue
                raise
            if addr not in self.peers:
                log.info("uav%d: new peer %s:%d", self.ap.uav, *addr)
                self.peers.add(addr)
            try:
                msgs = self.mav.parse_buffer(data) or []
            except mav.MAVError:
                self.counts["bad"] += 1
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.counts["bad"] += 1
                    continue
                self.counts["rx"] += 1
                self._handle(now, m)

    def signing_counts(self) -> dict[str, int]:
        """With signing: messages accepted signed, refused unsigned, refused with a bad signature (or replayed)."""
        s = self.mav.signing
        if s.secret_key is None:
            return {}
        return {
            "signed_ok": s.goodsig_count,
            "unsigned_rejected": s.reject_count - s.badsig_count,
            "badsig_rejected": s.badsig_count,
        }

    def send(self, msg) -> None:
        buf = msg.pack(self.mav)
        for peer in self.peers:
            try:
                self.sock.sendto(buf, peer)
                self.counts["tx"] += 1
            except OSError:
                self.counts["send_errors"] += 1

    def stream(self, now: float) -> None:
        """Send every telemetry message whose interval has elapsed."""
        for mid, iv in self.intervals.items():
            if iv > 0 and now >= self._due[mid]:
                self._due[mid] = max(self._due[mid] + iv, now)  # no burst after a stall
                self.send(telemetry.build(mid, self.ap, now, self.origin))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.sock.close()

    # ------------------------------------------------------------------ handling
    def _for_me(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.ap.sysid) and tc in (0, mav.MAV_COMP_ID_AUTOPILOT1)

    def _handle(self, now: float, m) -> None:
        t = m.get_type()
        if t in ("COMMAND_LONG", "COMMAND_INT") and self._for_me(m):
            if t == "COMMAND_LONG":
                p = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
            else:
                p = [m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z]
            self._after_ack = []
            res = self._command(now, m.command, p)
            self.counts["acks"] += 1
            self.send(
                mav.MAVLink_command_ack_message(m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent())
            )
            for msg in self._after_ack:  # a requested message follows its ACK
                self.send(msg)
        elif t == "SET_MODE" and m.target_system == self.ap.sysid:
            res = self._set_mode(now, m.base_mode, m.custom_mode)
            if self.ap.fl.name == "ardupilot":  # ArduPilot answers SET_MODE with an ACK of "command" 11
                self.send(
                    mav.MAVLink_command_ack_message(11, res, 0, 0, m.get_srcSystem(), m.get_srcComponent())
                )
        elif t == "SET_POSITION_TARGET_LOCAL_NED" and self._for_me(m):
            self.ap.setpoint(
                now,
                m.coordinate_frame,
                m.type_mask,
                (m.x, m.y, m.z),
                (m.vx, m.vy, m.vz),
                (m.afx, m.afy, m.afz),
                m.yaw,
            )
        elif t == "PARAM_REQUEST_LIST" and self._for_me(m):
            for i in range(len(self.ap.params)):
                self._param_value(i)
        elif t == "PARAM_REQUEST_READ" and self._for_me(m):
            found = self.ap.params.lookup(_pid(m.param_id), m.param_index)
            if found is not None:
                self._param_value(found[0])
        elif t == "PARAM_SET" and self._for_me(m):
            self._param_set(_pid(m.param_id), m.param_value, m.param_type)
        elif t == "TIMESYNC" and m.tc1 == 0:
            self.send(mav.MAVLink_timesync_message(int(now * 1e9), m.ts1))

    def _set_mode(self, now: float, base: int, custom: int) -> int:
        fl = self.ap.fl
        want = (
            fl.parse_mode(base, *decode_mode(custom)) if fl.name == "px4" else fl.parse_mode(base, custom, 0)
        )
        if want is None:
            return mav.MAV_RESULT_DENIED
        return self.ap.set_mode(now, want)

    def _command(self, now: float, cmd: int, p: list[float]) -> int:
        ap = self.ap
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(now, p[0] == 1.0, p[1] == FORCE_ARM_MAGIC)
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            want = ap.fl.parse_mode(_num(p[0]), p[1], p[2])
            return mav.MAV_RESULT_DENIED if want is None else ap.set_mode(now, want)
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            alt = p[6] if math.isfinite(p[6]) else None
            if alt is not None and ap.fl.name == "px4":  # PX4: param 7 is AMSL
                alt = alt - (self.origin[2] + ap.pos[2])
            return ap.takeoff(now, alt)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return ap.set_mode(now, ap.fl.mode_for("land"))
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(now, int(_num(p[0])), _num(p[1]))
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            return self._request(now, int(_num(p[0])))
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._request(now, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        return mav.MAV_RESULT_UNSUPPORTED

    def _set_interval(self, now: float, mid: int, us: float) -> int:
        if mid not in telemetry.BUILDERS:
            return mav.MAV_RESULT_DENIED
        if us == 0:
            iv = telemetry.DEFAULT_INTERVALS.get(mid, -1.0)
        else:
            iv = -1.0 if us < 0 else us / 1e6
        self.intervals[mid] = iv
        self._due[mid] = now
        log.info("uav%d: message %d interval %s", self.ap.uav, mid, f"{iv * 1e3:.0f} ms" if iv > 0 else "off")
        return mav.MAV_RESULT_ACCEPTED

    def _request(self, now: float, mid: int) -> int:
        if mid not in telemetry.BUILDERS and mid != mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mav.MAV_RESULT_DENIED
        self._after_ack.append(telemetry.build(mid, self.ap, now, self.origin))
        return mav.MAV_RESULT_ACCEPTED

    def _param_value(self, i: int) -> None:
        p = self.ap.params.lookup(None, i)[1]
        n = len(self.ap.params)
        self.send(mav.MAVLink_param_value_message(p.name.encode(), self.ap.params.wire(p), p.ptype, n, i))

    def _param_set(self, name: str, wire: float, ptype: int) -> None:
        try:
            i, p = self.ap.params.set(name, wire, ptype)
            log.info("uav%d: param %s = %s", self.ap.uav, name, p.value)
        except KeyError:
            log.warning("uav%d: PARAM_SET of unknown %r ignored", self.ap.uav, name)
            return
        except ValueError as exc:
            log.warning("uav%d: PARAM_SET refused: %s", self.ap.uav, exc)
            i = self.ap.params.lookup(name, -1)[0]  # answer the unchanged value
        self._param_value(i)


def _pid(raw) -> str:
    s = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
    return s.split("\0", 1)[0]


def _num(x: float) -> float:
    return x if math.isfinite(x) else 0.0
