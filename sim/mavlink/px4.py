"""The PX4 flavour: ``MAV_AUTOPILOT_PX4``, PX4's custom_mode encoding, bytewise integer parameters.

PX4 packs its mode into the 32-bit ``custom_mode``: main mode in bits 16-23, sub mode in bits 24-31
(``px4_custom_mode.h``); :func:`encode_mode` / :func:`decode_mode`. Main modes: 1 MANUAL, 2 ALTCTL,
3 POSCTL, 4 AUTO, 5 ACRO, 6 OFFBOARD, 7 STABILIZED, 8 RATTITUDE; AUTO's sub modes: 2 TAKEOFF, 3 LOITER
(QGroundControl's and MAVSDK's "Hold"), 4 MISSION, 5 RTL, 6 LAND. Boot mode: AUTO.LOITER (Hold).

Parameters served (names, types and defaults as in PX4; the loop gains are PX4's ``MPC_*`` defaults and
drive :mod:`sim.mavlink.inner_loop`, so a ``PARAM_SET`` changes the flight):
``COM_OF_LOSS_T`` (REAL32, 1.0 s: offboard entry check and loss timeout), ``COM_OBL_RC_ACT`` (INT32, 0:
the action after the loss; without RC 0-2 and 5 give Hold, 4 Land, 6/7 disarm, 3 Return is flown as Hold
here), ``COM_DISARM_PRFLT`` (10 s armed on the ground without a takeoff, then disarm), ``COM_DISARM_LAND``
(2 s after touchdown), ``MIS_TAKEOFF_ALT`` (2.5 m), ``MPC_LAND_SPEED`` (0.7 m/s), ``MAV_SYS_ID``.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink.flavour import Behaviour, Flavour, LoopGains
from sim.mavlink.params import REAL32, Param
from swarmrt.mavlink_codec import px4_decode_mode, px4_encode_mode

INT32 = mav.MAV_PARAM_TYPE_INT32

(
    MAIN_MANUAL,
    MAIN_ALTCTL,
    MAIN_POSCTL,
    MAIN_AUTO,
    MAIN_ACRO,
    MAIN_OFFBOARD,
    MAIN_STABILIZED,
    MAIN_RATTITUDE,
) = range(1, 9)
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6

_NAMES = {
    MAIN_MANUAL: "MANUAL",
    MAIN_ALTCTL: "ALTCTL",
    MAIN_POSCTL: "POSCTL",
    MAIN_ACRO: "ACRO",
    MAIN_OFFBOARD: "OFFBOARD",
    MAIN_STABILIZED: "STABILIZED",
    MAIN_RATTITUDE: "RATTITUDE",
}
_AUTO = {
    SUB_TAKEOFF: "TAKEOFF",
    SUB_LOITER: "LOITER",
    SUB_MISSION: "MISSION",
    SUB_RTL: "RTL",
    SUB_LAND: "LAND",
}


encode_mode, decode_mode = px4_encode_mode, px4_decode_mode

HOLD = encode_mode(MAIN_AUTO, SUB_LOITER)
OFFBOARD = encode_mode(MAIN_OFFBOARD)


class PX4(Flavour):
    name = "px4"
    autopilot = mav.MAV_AUTOPILOT_PX4
    capabilities = (
        mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    )
    bytewise = True
    boot_mode = HOLD

    def params(self) -> list[Param]:
        return [
            Param("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0),
            Param("COM_OBL_RC_ACT", INT32, 0, 0, 7),
            Param("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 20.0),
            Param("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0),
            Param("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 100.0),
            Param("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 3.0),
            Param("MPC_XY_P", REAL32, 0.95, 0.0, 2.0),
            Param("MPC_Z_P", REAL32, 1.0, 0.1, 1.5),
            Param("MPC_XY_VEL_P_ACC", REAL32, 1.8, 1.2, 5.0),
            Param("MPC_XY_VEL_I_ACC", REAL32, 0.4, 0.0, 60.0),
            Param("MPC_Z_VEL_P_ACC", REAL32, 4.0, 2.0, 15.0),
            Param("MPC_Z_VEL_I_ACC", REAL32, 2.0, 0.2, 3.0),
            Param("MPC_XY_VEL_MAX", REAL32, 12.0, 0.0, 20.0),
            Param("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.5, 8.0),
            Param("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.5, 4.0),
            Param("MAV_SYS_ID", INT32, 1, 1, 250),
        ]

    @staticmethod
    def gains(p) -> LoopGains:
        return LoopGains(
            p["MPC_XY_P"],
            p["MPC_Z_P"],
            p["MPC_XY_VEL_P_ACC"],
            p["MPC_XY_VEL_I_ACC"],
            p["MPC_Z_VEL_P_ACC"],
            p["MPC_Z_VEL_I_ACC"],
            p["MPC_XY_VEL_MAX"],
            p["MPC_Z_VEL_MAX_UP"],
            p["MPC_Z_VEL_MAX_DN"],
        )

    def behaviour(self, custom_mode: int) -> Behaviour:
        main, sub = decode_mode(custom_mode)
        if main == MAIN_OFFBOARD:
            return "offboard"
        if main == MAIN_AUTO:
            return {SUB_TAKEOFF: "takeoff", SUB_LAND: "land"}.get(sub, "hold")
        return "manual"

    def mode_for(self, behaviour: Behaviour) -> int:
        return {
            "offboard": OFFBOARD,
            "hold": HOLD,
            "takeoff": encode_mode(MAIN_AUTO, SUB_TAKEOFF),
            "land": encode_mode(MAIN_AUTO, SUB_LAND),
            "manual": encode_mode(MAIN_POSCTL),
        }[behaviour]

    def after_takeoff(self) -> int:
        return HOLD

    def parse_mode(self, base_mode: int, p2: float, p3: float) -> int | None:
        if not int(base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        main = int(p2) if p2 == p2 else 0
        sub = int(p3) if p3 == p3 else 0  # MAVSDK sends NaN in unused params
        if main not in _NAMES and main != MAIN_AUTO:
            return None
        if main == MAIN_AUTO and sub not in _AUTO:
            return None
        return encode_mode(main, sub if main == MAIN_AUTO else 0)

    def mode_name(self, custom_mode: int) -> str:
        main, sub = decode_mode(custom_mode)
        if main == MAIN_AUTO:
            return f"AUTO.{_AUTO.get(sub, sub)}"
        return _NAMES.get(main, f"main{main}")

    def flies_setpoints_on_ground(self) -> bool:
        return True

    def takes_setpoints(self, custom_mode: int) -> bool:
        return True

    def takeoff_accepted(self, custom_mode: int) -> bool:
        return True
