"""The simulated MAVLink autopilots (``sim.mavlink``): mode and parameter encodings, PX4's offboard entry rule
and loss failsafe, ArduPilot's GUIDED rules, on the state machine (over UDP: tests/integration/)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.limits import VehicleLimits
from sim.mavlink import ardupilot, px4
from sim.mavlink.autopilot import SimAutopilot
from sim.mavlink.flavours import flavour
from sim.mavlink.params import REAL32, decode, encode

INT32, INT8 = mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_INT8
LOCAL = mav.MAV_FRAME_LOCAL_NED
POS_ONLY = 0b110111111000  # x, y, z used (3576)


# ---------------------------------------------------------------------------- encodings
def test_px4_custom_mode_bits():
    assert px4.encode_mode(px4.MAIN_OFFBOARD) == 6 << 16 == 393216
    hold = px4.encode_mode(px4.MAIN_AUTO, px4.SUB_LOITER)
    assert hold == (4 << 16) | (3 << 24) == 0x03040000
    assert px4.decode_mode(hold) == (4, 3)
    assert px4.decode_mode(hold | 0xFFFF) == (4, 3)  # low 16 bits carry nothing
    fl = flavour("px4")
    assert fl.parse_mode(1, 6.0, math.nan) == px4.OFFBOARD  # MAVSDK's NaN sub mode
    assert fl.parse_mode(1 | 128, 4.0, 3.0) == hold  # armed flag alongside the custom flag
    assert fl.parse_mode(0, 6.0, 0.0) is None  # custom-mode flag missing
    assert fl.parse_mode(1, 4.0, 99.0) is None
    assert fl.behaviour(px4.OFFBOARD) == "offboard" and fl.behaviour(hold) == "hold"
    assert flavour("ardupilot").parse_mode(1, 4.0, math.nan) == ardupilot.GUIDED


def test_param_bytewise_and_c_cast():
    wire = encode(5, INT32, bytewise=True)
    assert struct.pack("<f", wire) == struct.pack("<i", 5)  # the int's bytes, not 5.0
    assert wire != 5.0 and decode(wire, INT32, True) == 5
    assert decode(encode(-3, INT8, True), INT8, True) == -3
    assert encode(5, INT32, bytewise=False) == 5.0 and decode(5.0, INT32, False) == 5
    assert encode(0.7, REAL32, True) == 0.7 and decode(0.5, REAL32, False) == 0.5
    with pytest.raises(ValueError):
        decode(2.5, INT32, False)  # C-cast integers are whole
    with pytest.raises(ValueError):
        decode(300.0, INT8, False)
    with pytest.raises(ValueError):
        decode(math.nan, REAL32, True)


# ---------------------------------------------------------------------------- the state machine
def _ap(name: str) -> SimAutopilot:
    return SimAutopilot(flavour(name), 0, 1, np.zeros(3), 1.0, 9.81, 0.01, VehicleLimits())


def _sp(ap: SimAutopilot, now: float, ned=(0.0, 0.0, -2.0)) -> bool:
    nan3 = (math.nan,) * 3
    return ap.setpoint(now, LOCAL, POS_ONLY, ned, nan3, nan3, math.nan)


def test_px4_offboard_entry_needs_a_setpoint_newer_than_com_of_loss_t():
    ap = _ap("px4")
    assert ap.set_mode(0.0, px4.OFFBOARD) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # none yet
    assert _sp(ap, 1.0)
    assert ap.set_mode(2.0, px4.OFFBOARD) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # exactly 1 s: not recent
    assert ap.mode == px4.HOLD and ap.counts["modes_rejected"] == 2
    assert ap.set_mode(1.99, px4.OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    ap2 = _ap("px4")
    ap2.params.set("COM_OF_LOSS_T", 3.0, REAL32)
    _sp(ap2, 0.0)
    assert ap2.set_mode(2.5, px4.OFFBOARD) == mav.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(("action", "expect"), [(0, px4.HOLD), (5, px4.HOLD), (4, px4.encode_mode(4, 6))])
def test_px4_offboard_loss_failsafe(action, expect):
    ap = _ap("px4")
    ap.params.set("COM_OBL_RC_ACT", encode(action, INT32, True), INT32)
    assert ap.arm(0.0, True, False) == mav.MAV_RESULT_ACCEPTED
    _sp(ap, 0.0)
    assert ap.set_mode(0.0, px4.OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    air = np.array([0.0, 0.0, 2.0])
    for k in range(1, 100):  # setpoints stop at t = 0; 0.99 s later still offboard
        ap.tick(k * 0.01, air, np.zeros(3), False)
    assert ap.mode == px4.OFFBOARD and ap.counts["failsafes"] == 0
    ap.tick(1.0, air + 0.1, np.zeros(3), False)
    assert ap.mode == expect and ap.counts["failsafes"] == 1 and ap.failsafe_active
    np.testing.assert_allclose(ap.hold_pt, air + 0.1)  # holds where the loss was detected
    _sp(ap, 1.1)  # setpoints back: the failsafe mode stays until the next mode request
    ap.tick(1.1, air, np.zeros(3), False)
    assert ap.mode == expect


def test_ardupilot_guided_rules():
    ap = _ap("ardupilot")
    assert not _sp(ap, 0.0) and ap.counts["setpoints_ignored"] == 1  # STABILIZE drops setpoints
    assert ap.takeoff(0.0, 2.0) != mav.MAV_RESULT_ACCEPTED  # not armed, not GUIDED
    assert ap.set_mode(0.0, ardupilot.GUIDED) == mav.MAV_RESULT_ACCEPTED
    ap.arm(0.0, True, False)
    assert _sp(ap, 0.1)
    assert not ap.tick(0.2, np.zeros(3), np.zeros(3), True).any()  # on the ground: idle until NAV_TAKEOFF
    assert ap.takeoff(0.3, 2.0) == mav.MAV_RESULT_ACCEPTED
    assert ap.tick(0.4, np.zeros(3), np.zeros(3), True)[2] > 9.81  # climbing
    ap.tick(0.5, np.array([0.0, 0.0, 1.95]), np.zeros(3), False)  # takeoff reached
    assert ap.takeoff_pt is None and ap.mode == ardupilot.GUIDED
    nan3 = (math.nan,) * 3
    ap.setpoint(1.0, LOCAL, 0b110111000111, nan3, (1.0, 0.0, 0.0), nan3, math.nan)  # velocity only
    here = np.array([0.5, 3.0, 2.0])
    ap.tick(3.9, here, np.array([0.0, 1.0, 0.0]), False)
    assert ap.counts["guided_timeouts"] == 0
    ap.tick(4.1, here, np.array([0.0, 1.0, 0.0]), False)  # 3.1 s old: velocity zeroed, stops here
    assert ap.counts["guided_timeouts"] == 1
    np.testing.assert_array_equal(ap.sp_vel, np.zeros(3))
    np.testing.assert_allclose(ap.sp_pos, here)


def test_force_bit_and_other_frames_rejected():
    ap = _ap("px4")
    nan3 = (math.nan,) * 3
    assert not ap.setpoint(0.0, LOCAL, POS_ONLY | 512, (0, 0, -1), nan3, nan3, 0.0)
    assert not ap.setpoint(0.0, mav.MAV_FRAME_BODY_NED, POS_ONLY, (0, 0, -1), nan3, nan3, 0.0)
    assert ap.counts["setpoints_rejected"] == 2 and ap.sp_t == -math.inf


@pytest.mark.parametrize("name", ["px4", "ardupilot"])
def test_a_setpoint_with_nothing_to_fly_on_an_axis_stops_the_vehicle(name):
    """PX4's PositionControl::_inputValid (every axis something finite, x and y in pairs) and its failsafe
    setpoint "stop and wait"; ArduCopter's "input is not valid so stop". An all-NaN setpoint used to be flown
    open loop at hover thrust (the vehicle drifting with wind and mass error, the offboard timer fed)."""
    ap = _ap(name)
    ap.arm(0.0, True, False)
    ap.set_mode(0.0, ardupilot.GUIDED if name == "ardupilot" else px4.HOLD)
    air, moving = np.array([1.0, 2.0, 3.0]), np.array([2.0, 0.0, 0.0])
    ap.tick(0.0, air, moving, False)
    _sp(ap, 0.05)
    if name == "px4":
        assert ap.set_mode(0.06, px4.OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    nan3, f32 = (math.nan,) * 3, float(np.finfo(np.float32).max)
    for k, (p, v, a) in enumerate([(nan3, nan3, nan3), ((f32, math.nan, 0.0), nan3, nan3)]):
        assert ap.setpoint(0.1 + k, LOCAL, 3072, p, v, a, math.nan)  # taken (it feeds the loss timer) ...
        assert ap.counts["setpoints_invalid"] == k + 1
        u = ap.tick(0.1 + k, air, moving, False)  # ... and flown as a stop: braking against the motion
        assert np.isfinite(u).all() and u[0] < -0.5, u
        np.testing.assert_array_equal(ap.sp_vel, np.zeros(3))
    valid = ap.setpoint(2.0, LOCAL, 3072, (f32, f32, -f32), (f32, f32, f32), (f32, f32, f32), math.nan)
    assert valid and ap.counts["setpoints_invalid"] == 2  # absurd but finite: flown, within the limits
    assert np.isfinite(ap.tick(2.0, air, moving, False)).all()
