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
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import ardupilotmega as mav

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
