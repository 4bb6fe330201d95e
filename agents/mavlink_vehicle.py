"""A flight controller over MAVLink (pymavlink) as a :class:`~agents.vehicle.Vehicle`: PX4 offboard, ArduPilot GUIDED.

The agent is the onboard computer: system id = the vehicle's, component 191, a 1 Hz HEARTBEAT as
``MAV_TYPE_ONBOARD_CONTROLLER``. One connection URL (pymavlink's: ``udpin:127.0.0.1:14540``, ``/dev/ttyACM0``).

Threads (:mod:`agents.mavlink_io`, the link half of the class). A receiver thread drains the link all the time and keeps only the newest of each message (pymavlink's
``recv_match`` returns the *oldest* buffered message: a loop that reads one per tick controls from states
seconds old); :meth:`state` hands out the newest ``LOCAL_POSITION_NED`` and counts the ones it never handed
out (``stats.skipped``). A service thread (10 Hz) sends the heartbeat and runs the start-up: once the
autopilot's heartbeat is seen it asks for LOCAL_POSITION_NED at ``rate_hz`` (>= 20 Hz), ATTITUDE, SYS_STATUS
and EXTENDED_SYS_STATE (``SET_MESSAGE_INTERVAL``, re-sent until ACKed), requests AUTOPILOT_VERSION (its
capability bits decide the parameter encoding: PX4 bytewise, ArduPilot C-cast; neither announced: by the
autopilot, as MAVSDK's server does not announce its bytewise one) and then reads
``COM_OF_LOSS_T`` and ``COM_OBL_RC_ACT`` (PX4; ``vehicle.params``).

Modes: the autopilot's heartbeat says which (``MAV_AUTOPILOT_PX4``, or ``GENERIC`` from a MAVSDK-based
autopilot: PX4 modes, decoded here: main mode = bits 16-23, sub mode = bits 24-31; ``ARDUPILOTMEGA``: copter
mode numbers). ``request_mode("offboard")`` sends ``DO_SET_MODE(1, 6, 0)`` on PX4 only after setpoints have
streamed for ``prestream_s`` (1 s: PX4 refuses OFFBOARD without a recent setpoint), returning False before
that while the caller keeps streaming and asking; on ArduPilot ``DO_SET_MODE(1, 4)`` (GUIDED) at once, and
:meth:`MavlinkVehicle.takeoff` before setpoints fly (GUIDED ignores them on the ground). Requests are
re-sent at most every 0.5 s; each returns True once the heartbeat shows the mode (or its ACK accepted it).

Setpoints: ``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED``, position + velocity + acceleration
(``type_mask`` 3072: yaw and yaw rate ignored; never the force bit), re-sent every tick (ArduPilot drops
velocity / acceleration targets older than 3 s).

Frames: every autopilot's LOCAL_NED has its own origin (where its EKF started). ``origin`` (3,) is that
origin in the swarm's common world ENU frame [m] (per-drone config): ``pos_enu = origin + ned_to_enu(p_ned)``
and back. Velocities and accelerations only rotate. Or, with ``geo_origin`` (lat [deg], lon [deg], alt [m AMSL]
of the swarm's world ENU origin, shared by all drones), the origin comes from the autopilot's HOME_POSITION
(geodetic home and its local x, y, z), requested until it arrives and followed when it changes; no state is
handed out before. ``acc`` of a state is zeros (LOCAL_POSITION_NED has none).
Times: ``VehicleState.t`` is the arrival time on ``clock`` (default: seconds since the vehicle was made).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.mavlink_io import COMPID, MavlinkLink, same_param
from agents.vehicle import Setpoint, VehicleMode, VehicleState, VehicleStats
from swarmrt.frames import enu_to_ned, ned_to_enu
from swarmrt.mavlink_codec import force_mavlink2, setup_signing
from swarmrt.mavlink_codec import px4_decode_mode as px4_mode

log = logging.getLogger(__name__)

TYPE_MASK = 3072  # position + velocity + acceleration; yaw (1024) and yaw rate (2048) ignored
PX4_MODES = {"offboard": (6, 0), "hold": (4, 3), "land": (4, 6)}  # (main, sub)
APM_MODES = {"offboard": 4, "hold": 5, "land": 9}  # GUIDED, LOITER, LAND


class MavlinkVehicle(MavlinkLink):
    """The autopilot of system ``sysid`` on ``url``; ``origin`` its LOCAL_NED origin in world ENU (3,) [m].

    ``rate_hz``: LOCAL_POSITION_NED rate asked for; ``heartbeat_timeout_s``: ``link_up`` is False once nothing
    came from the autopilot for longer; ``lost_after_s``: ``health`` "lost" once the newest position is older;
    ``set_params``: REAL32 parameters written (PARAM_SET, re-sent until the autopilot's PARAM_VALUE echoes the
    value) once the parameter encoding is known, :attr:`params_written` when all are.
    """

    holds_force = False  # position/velocity setpoints (agents.vehicle.Vehicle)

    def __init__(
        self,
        url: str,
        sysid: int,
        origin: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
        *,
        rate_hz: float = 50.0,
        prestream_s: float = 1.0,
        heartbeat_timeout_s: float = 2.0,
        geo_origin: tuple[float, float, float] | None = None,
        signing_key: bytes | None = None,
        lost_after_s: float = 0.5,
        clock: Callable[[], float] | None = None,
        set_params: dict[str, float] | None = None,
    ) -> None:
        if rate_hz < 20:
            raise ValueError(f"LOCAL_POSITION_NED rate must be >= 20 Hz, got {rate_hz}")
        self.sysid, self.origin = int(sysid), np.array(origin, dtype=float)
        self.geo_origin = None if geo_origin is None else tuple(map(float, geo_origin))
        self.has_origin = self.geo_origin is None  # geodetic: the origin comes from HOME_POSITION
        self.rate_hz, self.prestream_s = float(rate_hz), float(prestream_s)
        self.hb_timeout, self.lost_after = float(heartbeat_timeout_s), float(lost_after_s)
        t0 = time.monotonic()
        self.clock = clock or (lambda: time.monotonic() - t0)
        self.stats = VehicleStats()
        for k in ("acks", "rejections", "mode_changes", "failsafes", "setpoints_invalid", "send_errors",
                  "link_losses"):  # fmt: skip
            self.stats.extra[k] = 0
        self.conn = mavutil.mavlink_connection(url, source_system=self.sysid, source_component=COMPID)
        self.conn.mav.robust_parsing = True
        if signing_key is not None:  # sign what we send, take only what is signed with the drone's key
            setup_signing(force_mavlink2(self.conn), signing_key)
        self._lock = threading.Condition()
        self._send_lock = threading.Lock()
        self._newest: dict[str, tuple[float, object]] = {}  # type -> (arrival on time.monotonic, msg)
        self._lpn_seq = self._lpn_read = 0  # LOCAL_POSITION_NED received / last handed out
        self._acks: dict[int, int] = {}  # command -> result of its newest ACK
        self.params: dict[str, float | int] = {}
        self._raw_params: dict[str, tuple[float, int]] = {}
        self._param_errors: set[str] = set()
        self._param_guessed = False
        self.set_params = dict(set_params or {})  # REAL32 parameters written at start-up (params_written)
        self._param_sent: set[str] = set()
        self.autopilot: int | None = None  # MAV_AUTOPILOT of its heartbeat
        self.capabilities: int | None = None
        self._mode_seen: int | None = None
        self._armed_seen = False
        self._streams_ok: set[str] = set()
        self._stream_since: float | None = None  # start of the current unbroken setpoint stream (monotonic)
        self._last_sp = -math.inf
        self._last_req: dict[str, float] = {}
        self._link_was_up = False
        self._last_rx = -math.inf  # time.monotonic() of the newest message from the autopilot
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._receive, name=f"mav{sysid}-rx", daemon=True),
            threading.Thread(target=self._service, name=f"mav{sysid}-svc", daemon=True),
        ]
        for th in self._threads:
            th.start()

    # ------------------------------------------------------------------ the Vehicle contract
    def state(self, timeout_s: float = 0.0) -> VehicleState | None:
        if not self.has_origin:
            return None  # geodetic origin: no position in the common frame before HOME_POSITION
        with self._lock:
            if self._lpn_seq == self._lpn_read and timeout_s > 0:
                self._lock.wait_for(lambda: self._lpn_seq != self._lpn_read, timeout_s)
            if self._lpn_seq == self._lpn_read:
                return None
            self.stats.skipped += self._lpn_seq - self._lpn_read - 1
            self._lpn_read = self._lpn_seq
            arrived, m = self._newest["LOCAL_POSITION_NED"]
        self.stats.states += 1
        pos, vel = self._pos(m), self._vel(m)
        t = self.clock() - (time.monotonic() - arrived)
        return VehicleState(-1, t, pos, vel, np.zeros(3), self.health())

    def send(self, setpoint: Setpoint) -> None:
        p = enu_to_ned(np.asarray(setpoint.pos, dtype=float) - self.origin)
        v = enu_to_ned(setpoint.vel)
        a = enu_to_ned(setpoint.acc)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            self.stats.extra["setpoints_invalid"] += 1
            return
        now = time.monotonic()
        if self._stream_since is None or now - self._last_sp > 0.5:  # a gap of 0.5 s starts a new stream
            self._stream_since = now
        self._last_sp = now
        ms = int(self.clock() * 1000) & 0xFFFFFFFF
        msg = mav.MAVLink_set_position_target_local_ned_message(
            ms, self.sysid, 1, mav.MAV_FRAME_LOCAL_NED, TYPE_MASK, *p, *v, *a, 0.0, 0.0
        )
        if self._send(msg):
            self.stats.setpoints += 1

    def request_mode(self, mode: VehicleMode) -> bool:
        want = self._custom_for(mode)
        if want is None:
            return False  # no heartbeat yet: flavour unknown
        if (
            self._mode_seen == want
            or self._acks.get(mav.MAV_CMD_DO_SET_MODE) == mav.MAV_RESULT_ACCEPTED
            and (self._last_req.get("mode_want") == want)
        ):
            return True
        if mode == "offboard" and self.is_px4():  # ArduPilot enters GUIDED without setpoints
            since = self._stream_since
            now = time.monotonic()
            if since is None or now - self._last_sp > 0.5 or now - since < self.prestream_s:
                return False  # stream setpoints first (PX4 rejects OFFBOARD without a recent one)
        if time.monotonic() - self._last_req.get(f"mode:{mode}", -math.inf) > 0.5:
            self._last_req[f"mode:{mode}"] = time.monotonic()
            self._last_req["mode_want"] = want
            self._acks.pop(mav.MAV_CMD_DO_SET_MODE, None)
            if self.is_px4():
                main, sub = px4_mode(want)
                self._command(mav.MAV_CMD_DO_SET_MODE, 1, main, sub)
            else:
                self._command(mav.MAV_CMD_DO_SET_MODE, 1, want, 0)
        return False

    def arm(self, armed: bool) -> bool:
        hb = self._newest.get("HEARTBEAT")
        if hb is not None and bool(hb[1].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) == armed:
            return True
        if time.monotonic() - self._last_req.get(f"arm:{armed}", -math.inf) > 0.5:
            self._last_req[f"arm:{armed}"] = time.monotonic()
            self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if armed else 0.0)
        return False

    def takeoff(self, alt_m: float) -> bool:
        """ArduPilot GUIDED: ``NAV_TAKEOFF`` to ``alt_m`` [m] above home (needed before setpoints fly);
        True once ACKed accepted."""
        if self._acks.get(mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED:
            return True
        if time.monotonic() - self._last_req.get("takeoff", -math.inf) > 0.5:
            self._last_req["takeoff"] = time.monotonic()
            self._command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_m)
        return False

    def link_up(self) -> bool | None:
        """None before the first heartbeat; then whether anything came from the autopilot within
        ``heartbeat_timeout_s`` (its heartbeat or any other message: after a gap the link is back with the first
        telemetry, not up to 1 s later with the next 1 Hz heartbeat, while PX4's COM_OF_LOSS_T runs)."""
        if "HEARTBEAT" not in self._newest:
            return None
        age = time.monotonic() - self._last_rx
        up = age < self.hb_timeout
        if self._link_was_up and not up:
            self.stats.extra["link_losses"] += 1
            log.warning("sys%d: autopilot link lost (nothing for %.1f s)", self.sysid, age)
        self._link_was_up = up
        return up

    def finish(self) -> None:
        """Nothing of its own to stop (:meth:`agents.vehicle.Vehicle.finish`)."""

    def close(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            for th in self._threads:
                th.join(2.0)
            self.conn.close()

    # ------------------------------------------------------------------ internals
    def health(self):
        """ "ok", "degraded" (SYS_STATUS: an enabled sensor unhealthy) or "lost" (no position for lost_after_s)."""
        lp = self._newest.get("LOCAL_POSITION_NED")
        if lp is None or time.monotonic() - lp[0] > self.lost_after:
            return "lost"
        st = self._newest.get("SYS_STATUS")
        if st is not None:
            m = st[1]
            if (
                m.onboard_control_sensors_health & m.onboard_control_sensors_enabled
                != m.onboard_control_sensors_enabled
            ):
                return "degraded"
        return "ok"

    def position_age(self) -> float:
        """Seconds since the newest LOCAL_POSITION_NED arrived (inf before the first)."""
        lp = self._newest.get("LOCAL_POSITION_NED")
        return math.inf if lp is None else time.monotonic() - lp[0]

    def position(self) -> np.ndarray | None:
        """The newest position (3,) world ENU [m] without taking it (``state`` still hands it out); None before
        the first LOCAL_POSITION_NED or before the origin is known."""
        lp = self._newest.get("LOCAL_POSITION_NED")
        if lp is None or not self.has_origin:
            return None
        return self._pos(lp[1])

    def velocity(self) -> np.ndarray | None:
        """The newest velocity (3,) world ENU [m/s], as :meth:`position` (None before the first)."""
        lp = self._newest.get("LOCAL_POSITION_NED")
        return None if lp is None else self._vel(lp[1])

    def _pos(self, m) -> np.ndarray:
        """A LOCAL_POSITION_NED ``m``'s position (3,) [m] in world ENU (needs the origin)."""
        return self.origin + ned_to_enu(np.array([m.x, m.y, m.z]))

    @staticmethod
    def _vel(m) -> np.ndarray:
        """A LOCAL_POSITION_NED ``m``'s velocity (3,) [m/s] in world ENU."""
        return ned_to_enu(np.array([m.vx, m.vy, m.vz]))

    @property
    def has_position(self) -> bool:
        """Whether a LOCAL_POSITION_NED has ever arrived."""
        return self._lpn_seq > 0

    @property
    def armed(self) -> bool:
        """The autopilot's newest heartbeat says armed."""
        hb = self._newest.get("HEARTBEAT")
        return hb is not None and bool(hb[1].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def in_air(self) -> bool:
        """Armed and flying: EXTENDED_SYS_STATE says in the air (or taking off / landing), or, without it,
        armed more than 0.5 m above the LOCAL_NED origin."""
        if not self.armed:
            return False
        ext = self._newest.get("EXTENDED_SYS_STATE")
        if ext is not None:
            return ext[1].landed_state != mav.MAV_LANDED_STATE_ON_GROUND
        s = self._newest.get("LOCAL_POSITION_NED")
        return s is not None and -float(s[1].z) > 0.5

    @property
    def params_written(self) -> bool:
        """Every ``set_params`` value echoed back by the autopilot (to REAL32 precision)."""
        return all(same_param(self.params.get(n), v) for n, v in self.set_params.items())

    def is_px4(self) -> bool:
        """PX4 modes: the heartbeat says MAV_AUTOPILOT_PX4, or GENERIC (a MAVSDK-based autopilot)."""
        return self.autopilot in (mav.MAV_AUTOPILOT_PX4, mav.MAV_AUTOPILOT_GENERIC)

    def _custom_for(self, mode: VehicleMode) -> int | None:
        if self.autopilot is None:
            return None
        if self.is_px4():
            main, sub = PX4_MODES[mode]
            return (main << 16) | (sub << 24)
        return APM_MODES[mode]
