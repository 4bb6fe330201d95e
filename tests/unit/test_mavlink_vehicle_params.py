"""``MavlinkVehicle``'s parameter decoding (the agent's side): the encoding AUTOPILOT_VERSION announces, the
fallback when it announces none (a MAVSDK-based autopilot: MAVLINK2 only), and a PARAM_VALUE that does not
decode counted rather than ending the receiver thread. Messages are handed to the receiver's handler directly
(over MAVLink 2 bytes and back, as they arrive); the vehicle's socket only binds 127.0.0.1."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.mavlink_vehicle import MavlinkVehicle
from swarmrt.mavlink_codec import encode
from swarmrt.run.launch import free_ports

INT32, REAL32 = mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_REAL32
BYTEWISE, C_CAST = (
    mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
)


@pytest.fixture
def vehicle():
    v = MavlinkVehicle(f"udpin:127.0.0.1:{free_ports(1, udp=True)[0]}", 1)
    try:
        yield v
    finally:
        v.close()


def _wire(msg):
    """``msg`` as the receiver gets it: packed by an autopilot (system 1, component 1) and parsed."""
    out = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.MAVLink(None).decode(bytearray(msg.pack(out)))


def _feed(v: MavlinkVehicle, autopilot: int, caps: int, params: list[tuple[str, float, int]]) -> None:
    v._on_message("HEARTBEAT", _wire(mav.MAVLink_heartbeat_message(2, autopilot, 0, 0, 3, 3)))
    av = mav.MAVLink_autopilot_version_message(caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)
    v._on_message("AUTOPILOT_VERSION", _wire(av))
    for name, wire, ptype in params:
        v._on_message("PARAM_VALUE", _wire(mav.MAVLink_param_value_message(name.encode(), wire, ptype, 2, 0)))


@pytest.mark.parametrize(
    ("autopilot", "caps", "bytewise"),
    [
        (mav.MAV_AUTOPILOT_PX4, BYTEWISE, True),
        (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, C_CAST, False),
        (mav.MAV_AUTOPILOT_GENERIC, BYTEWISE, True),
        (mav.MAV_AUTOPILOT_GENERIC, mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, True),  # MAVSDK: none announced
        (mav.MAV_AUTOPILOT_PX4, mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, True),
        (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, False),
    ],
)
def test_param_encoding_announced_or_by_autopilot(vehicle, autopilot, caps, bytewise):
    _feed(vehicle, autopilot, caps, [("COM_OBL_RC_ACT", encode(4, INT32, bytewise), INT32),
                                     ("COM_OF_LOSS_T", 0.5, REAL32)])  # fmt: skip
    assert vehicle.params == {"COM_OBL_RC_ACT": 4, "COM_OF_LOSS_T": 0.5}
    assert vehicle.stats.decode_errors == 0


def test_undecodable_param_is_counted_and_the_receiver_goes_on(vehicle, caplog):
    # announced C-cast, sent bytewise: 5.6e-45 is no integer; the next parameter still decodes
    bad = [("COM_OBL_RC_ACT", encode(4, INT32, True), INT32)] * 2 + [("COM_OF_LOSS_T", 0.5, REAL32)]
    _feed(vehicle, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, C_CAST, bad)
    assert vehicle.params == {"COM_OF_LOSS_T": 0.5}
    assert vehicle.stats.decode_errors == 2
    assert caplog.text.count("parameter COM_OBL_RC_ACT not decoded") == 1  # logged once per parameter
