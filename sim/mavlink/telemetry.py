"""Telemetry messages of a simulated autopilot, built from its state (:class:`~sim.mavlink.autopilot.SimAutopilot`).

Frames: the autopilot's state is world ENU; ``LOCAL_POSITION_NED`` is NED relative to the UAV's own home
(every autopilot's local origin is its own, as on real vehicles), ``GLOBAL_POSITION_INT`` and
``HOME_POSITION`` are geodetic from one shared origin of the world frame (flat earth, exact to a few mm over
a few hundred metres). ``ATTITUDE``: a point mass has no attitude, so roll and pitch are those of the thrust
direction (the force the autopilot commands; level when it is zero), with yaw the last yaw setpoint; rates 0.
Times: ``time_boot_ms`` / ``time_usec`` are the endpoint's clock since its start.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink.autopilot import SimAutopilot
from swarmrt.frames import enu_to_ned
from swarmrt.mavlink_codec import DEFAULT_ORIGIN, geodetic  # noqa: F401  (DEFAULT_ORIGIN re-exported)

M = mav
DEFAULT_INTERVALS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
}
"""Message id -> default interval [s] (what a fresh endpoint streams)."""

_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)


def attitude(force_enu: np.ndarray, yaw: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a thrust along ``force_enu`` (3,) [N], yaw ``yaw`` [rad] (NED, FRD body)."""
    f = enu_to_ned(force_enu)
    n = float(np.linalg.norm(f))
    if n < 1e-9:
        return 0.0, 0.0, yaw
    t = f / n  # thrust direction = -z_body; rotate into the yaw-free frame
    c, s = math.cos(yaw), math.sin(yaw)
    tn, te = c * t[0] + s * t[1], -s * t[0] + c * t[1]
    roll = math.asin(max(-1.0, min(1.0, te)))
    pitch = math.atan2(-tn, -t[2])
    return roll, pitch, yaw


def _heartbeat(ap: SimAutopilot, now: float, origin):
    status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_QUADROTOR, ap.fl.autopilot, ap.base_mode, ap.mode, status, 3
    )


def _sys_status(ap: SimAutopilot, now: float, origin):
    return M.MAVLink_sys_status_message(_SENSORS, _SENSORS, _SENSORS, 100, 16200, 500, 100, 0, 0, 0, 0, 0, 0)


def _ext_state(ap: SimAutopilot, now: float, origin):
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, ap.landed_state)


def _attitude(ap: SimAutopilot, now: float, origin):
    r, p, y = attitude(ap.force, ap.sp_yaw)
    return M.MAVLink_attitude_message(_ms(now), r, p, y, 0.0, 0.0, 0.0)


def _local(ap: SimAutopilot, now: float, origin):
    p = enu_to_ned(ap.pos - ap.home)
    v = enu_to_ned(ap.vel)
    return M.MAVLink_local_position_ned_message(_ms(now), *map(float, p), *map(float, v))


def _global(ap: SimAutopilot, now: float, origin):
    lat, lon, alt = geodetic(origin, ap.pos)
    v = enu_to_ned(ap.vel) * 100.0
    rel = (ap.pos[2] - ap.home[2]) * 1000.0
    return M.MAVLink_global_position_int_message(
        _ms(now),
        int(lat * 1e7),
        int(lon * 1e7),
        int(alt * 1000),
        int(rel),
        int(v[0]),
        int(v[1]),
        int(v[2]),
        65535,
    )


def _home(ap: SimAutopilot, now: float, origin):
    lat, lon, alt = geodetic(origin, ap.home)
    return M.MAVLink_home_position_message(
        int(lat * 1e7),
        int(lon * 1e7),
        int(alt * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        _us(now),
    )


def _version(ap: SimAutopilot, now: float, origin):
    sw = (
        (1 << 24) | (15 << 16) | (0 << 8) | 255
        if ap.fl.name == "px4"
        else (4 << 24) | (5 << 16) | (0 << 8) | 255
    )
    return M.MAVLink_autopilot_version_message(
        ap.fl.capabilities, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5157_0000 + ap.sysid
    )


BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _ext_state,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home,
}
"""Streamable message id -> builder (AUTOPILOT_VERSION is sent on request only)."""


def build(mid: int, ap: SimAutopilot, now: float, origin):
    """The message ``mid`` for autopilot ``ap`` at ``now`` [s]."""
    if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return _version(ap, now, origin)
    return BUILDERS[mid](ap, now, origin)


def _ms(now: float) -> int:
    return int(now * 1000) & 0xFFFFFFFF


def _us(now: float) -> int:
    return int(now * 1e6)
