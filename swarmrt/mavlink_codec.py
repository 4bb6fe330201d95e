"""MAVLink encodings both sides share (the simulated autopilot in ``sim/`` and the agent's vehicle in
``agents/``): parameter values in ``PARAM_VALUE`` / ``PARAM_SET``, and PX4's ``custom_mode``.

Parameters: MAVLink carries every value in one ``float`` (``param_value``) with a ``param_type``. Integers
go in one of two ways, announced in ``AUTOPILOT_VERSION.capabilities``:

* **bytewise** (PX4, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``): the integer's bytes (little-endian,
  its own width, zero-padded to 4) reinterpreted as the float's bytes. ``COM_OBL_RC_ACT = 5`` travels as the
  float whose bit pattern is ``0x00000005`` (a denormal, 7.0e-45), so a reader that takes the float as a
  number sees 0;
* **C-cast** (ArduPilot, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``): ``(float) value``; exact up to 2^24.

Floats (``MAV_PARAM_TYPE_REAL32``) are the float itself in both.

PX4 modes: ``custom_mode`` = main mode in bits 16-23, sub mode in bits 24-31 (``px4_custom_mode.h``); a
MAVSDK-based autopilot sends ``MAV_AUTOPILOT_GENERIC`` with the same encoding.

Geodetic positions (``GLOBAL_POSITION_INT``, ``HOME_POSITION``) and the swarm's world ENU frame: flat earth
about one shared geodetic origin (:func:`geodetic`, :func:`enu_from_geodetic`; exact to a few mm over a few
hundred metres).

MAVLink 2 signing (:func:`setup_signing`): one 32-byte key per drone in a file (:func:`read_key`), read by the
companion computer and (in simulation) the simulated autopilot, never sent over the air.
"""

from __future__ import annotations

import hashlib
import math
import os
import secrets
import struct
import time
import types
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

EARTH_R = 6_378_137.0  # WGS-84 equatorial radius [m]
DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich): lat, lon [deg], alt [m]

INT_TYPES = {
    mav.MAV_PARAM_TYPE_UINT8: "<B",
    mav.MAV_PARAM_TYPE_INT8: "<b",
    mav.MAV_PARAM_TYPE_UINT16: "<H",
    mav.MAV_PARAM_TYPE_INT16: "<h",
    mav.MAV_PARAM_TYPE_UINT32: "<I",
    mav.MAV_PARAM_TYPE_INT32: "<i",
}
"""Integer ``MAV_PARAM_TYPE`` -> struct format of its own width (the 64-bit types never fit a float)."""

REAL32 = mav.MAV_PARAM_TYPE_REAL32


def encode(value: float | int, ptype: int, bytewise: bool) -> float:
    """``value`` of type ``ptype`` as the ``param_value`` float on the wire."""
    if ptype == REAL32:
        return float(value)
    fmt = INT_TYPES[ptype]
    if not bytewise:
        return float(int(value))
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def decode(wire: float, ptype: int, bytewise: bool) -> float | int:
    """The ``param_value`` float ``wire`` of type ``ptype`` back to the parameter's value.

    Raises ValueError for a value the type cannot hold (out of range, not an integer, non-finite).
    """
    if ptype == REAL32:
        if not math.isfinite(wire):
            raise ValueError(f"non-finite REAL32 value {wire!r}")
        return float(wire)
    fmt = INT_TYPES.get(ptype)
    if fmt is None:
        raise ValueError(f"unsupported param_type {ptype}")
    if bytewise:
        raw = struct.pack("<f", wire)
        return struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0]
    if not math.isfinite(wire) or wire != int(wire):
        raise ValueError(f"{wire!r} is not an integer (C-cast encoding)")
    v = int(wire)
    try:
        struct.pack(fmt, v)
    except struct.error as exc:
        raise ValueError(f"{v} out of range for param_type {ptype}") from exc
    return v


def px4_encode_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode (uint32) of ``main`` / ``sub`` mode (bytes)."""
    if not (0 <= main <= 255 and 0 <= sub <= 255):
        raise ValueError(f"PX4 main/sub mode must be bytes, got {main}, {sub}")
    return (main << 16) | (sub << 24)


def px4_decode_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode; the low 16 bits are unused."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def geodetic(origin: tuple[float, float, float], enu: np.ndarray) -> tuple[float, float, float]:
    """World ENU (3,) [m] -> (lat [deg], lon [deg], alt [m AMSL]) about ``origin`` (lat, lon, alt; flat earth)."""
    lat0, lon0, alt0 = origin
    lat = lat0 + math.degrees(enu[1] / EARTH_R)
    lon = lon0 + math.degrees(enu[0] / (EARTH_R * math.cos(math.radians(lat0))))
    return lat, lon, alt0 + float(enu[2])


def enu_from_geodetic(origin: tuple[float, float, float], lat: float, lon: float, alt: float) -> np.ndarray:
    """(lat [deg], lon [deg], alt [m AMSL]) -> world ENU (3,) [m] about ``origin``; the inverse of :func:`geodetic`."""
    lat0, lon0, alt0 = origin
    e = math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0))
    n = math.radians(lat - lat0) * EARTH_R
    return np.array([e, n, alt - alt0])


# ---------------------------------------------------------------------------------------- MAVLink 2 signing
SIGNING_EPOCH = 1420070400  # 2015-01-01 00:00 UTC: signing timestamps count 10 us units from here


def read_key(path: str | Path) -> bytes:
    """A per-drone MAVLink 2 signing key: the file holds 64 hex digits (32 bytes), provisioned out of band (it
    never goes over the air). Refused (PermissionError) when the group or others may read it, as ssh does."""
    p = Path(path)
    if p.stat().st_mode & 0o077:
        raise PermissionError(f"{p}: signing key readable by group/others (chmod 600)")
    key = bytes.fromhex(p.read_text().strip())
    if len(key) != 32:
        raise ValueError(f"{p}: a signing key is 32 bytes (64 hex digits), got {len(key)}")
    return key


def write_key(path: str | Path) -> bytes:
    """A fresh random key written to ``path`` (mode 0600, created exclusively); returns it."""
    key = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


def force_mavlink2(conn) -> mav.MAVLink:
    """Make the pymavlink connection ``conn`` (``mavutil.mavlink_connection``) speak MAVLink 2 from its first
    message; returns its new ``conn.mav``. Without this mavutil starts in MAVLink 1 and, on the first MAVLink 2
    message it hears, replaces ``conn.mav`` with a fresh object: its signing state (key, counters) is lost."""
    old = conn.mav
    conn.mav = mav.MAVLink(conn, srcSystem=old.srcSystem, srcComponent=old.srcComponent)
    conn.mav.robust_parsing = old.robust_parsing
    conn.WIRE_PROTOCOL_VERSION, conn.first_byte = "2.0", False
    return conn.mav


def setup_signing(m: mav.MAVLink, key: bytes, link_id: int = 0) -> None:
    """Sign everything ``m`` sends with ``key`` and accept only messages signed with it: refused are unsigned
    ones and wrong-key or replayed ones (``m.signing.reject_count`` counts both, ``badsig_count`` the latter)."""
    s = m.signing
    s.secret_key, s.sign_outgoing, s.link_id = key, True, link_id
    s.timestamp = max(s.timestamp, int((time.time() - SIGNING_EPOCH) * 100_000))
    s.allow_unsigned_callback = lambda _m, _msg_id: False  # counted as rejected (None would not count)
    m.check_signature = types.MethodType(_check_signature, m)


def _check_signature(self: mav.MAVLink, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's ``MAVLink.check_signature`` with the signature checked *before* the stream's timestamp is
    recorded: pymavlink records first, so one wrong-key message with a future timestamp made every later
    genuine message of that (link, system, component) "old" and refused (a denial of service)."""
    s = self.signing
    h = hashlib.sha256(s.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if h != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    stamp, stream = tlow + (thigh << 32), (msgbuf[-13], src_system, src_component)
    last = s.stream_timestamps.get(stream)
    if (last is not None and stamp <= last) or (last is None and stamp + 6_000_000 < s.timestamp):
        return False  # replayed, or a new stream more than a minute old
    s.stream_timestamps[stream] = stamp
    s.timestamp = max(s.timestamp, stamp)
    return True
