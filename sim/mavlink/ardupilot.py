"""The ArduPilot (ArduCopter) flavour: ``MAV_AUTOPILOT_ARDUPILOTMEGA``, copter mode numbers, C-cast integers.

``custom_mode`` is the copter mode number itself (0 STABILIZE, 2 ALT_HOLD, 4 GUIDED, 5 LOITER, 6 RTL, 9 LAND,
16 POSHOLD, 17 BRAKE); boot mode STABILIZE. What ArduCopter's code does and this flavour reproduces:

* setpoints (``SET_POSITION_TARGET_LOCAL_NED``) are taken only in GUIDED, and flown only once airborne: on the
  ground GUIDED keeps the motors at idle until ``MAV_CMD_NAV_TAKEOFF`` (param 7: altitude above home [m]);
* velocity and acceleration targets time out after ``GUID_TIMEOUT`` (3 s): the vehicle then stops (a position
  target stays), so a companion must keep re-sending them;
* ``DISARM_DELAY`` (10 s) armed on the ground without a takeoff disarms; LAND descends at ``LAND_SPEED``
  (50 cm/s) and disarms on touchdown.

Loop gains: ArduCopter's ``PSC_*`` defaults (position P 1, velocity P 2 / I 1 horizontally, position P 1 and
velocity P 5 vertically); ``PSC_VELZ_I`` here stands in for ArduCopter's vertical acceleration-loop
integrator (``PSC_ACCZ_I``), which this point-mass loop has no separate stage for.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink.flavour import Behaviour, Flavour, LoopGains
from sim.mavlink.params import REAL32, Param

STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE = 0, 2, 4, 5, 6, 9, 16, 17
_NAMES = {
    STABILIZE: "STABILIZE",
    ALT_HOLD: "ALT_HOLD",
    GUIDED: "GUIDED",
    LOITER: "LOITER",
    RTL: "RTL",
    LAND: "LAND",
    POSHOLD: "POSHOLD",
    BRAKE: "BRAKE",
}


class ArduPilot(Flavour):
    name = "ardupilot"
    autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    capabilities = (
        mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    )
    bytewise = False
    boot_mode = STABILIZE

    def params(self) -> list[Param]:
        return [
            Param("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0),
            Param("DISARM_DELAY", mav.MAV_PARAM_TYPE_INT8, 10, 0, 127),
            Param("LAND_SPEED", mav.MAV_PARAM_TYPE_INT16, 50, 30, 200),
            Param("PSC_POSXY_P", REAL32, 1.0, 0.5, 2.0),
            Param("PSC_POSZ_P", REAL32, 1.0, 1.0, 3.0),
            Param("PSC_VELXY_P", REAL32, 2.0, 0.1, 6.0),
            Param("PSC_VELXY_I", REAL32, 1.0, 0.02, 1.0),
            Param("PSC_VELZ_P", REAL32, 5.0, 1.0, 8.0),
            Param("PSC_VELZ_I", REAL32, 1.0, 0.0, 10.0),
            Param("WPNAV_SPEED", REAL32, 1000.0, 20.0, 2000.0),
            Param("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0),
            Param("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0),
            Param("SYSID_THISMAV", mav.MAV_PARAM_TYPE_INT16, 1, 1, 255),
        ]

    @staticmethod
    def gains(p) -> LoopGains:
        return LoopGains(
            p["PSC_POSXY_P"],
            p["PSC_POSZ_P"],
            p["PSC_VELXY_P"],
            p["PSC_VELXY_I"],
            p["PSC_VELZ_P"],
            p["PSC_VELZ_I"],
            p["WPNAV_SPEED"] / 100.0,
            p["WPNAV_SPEED_UP"] / 100.0,
            p["WPNAV_SPEED_DN"] / 100.0,
        )

    def behaviour(self, custom_mode: int) -> Behaviour:
        if custom_mode == GUIDED:
            return "offboard"
        if custom_mode in (LOITER, POSHOLD, BRAKE, RTL):
            return "hold"  # RTL flown as a hold here: the sim has no return path
        if custom_mode == LAND:
            return "land"
        return "manual"

    def mode_for(self, behaviour: Behaviour) -> int:
        return {"offboard": GUIDED, "hold": LOITER, "takeoff": GUIDED, "land": LAND, "manual": STABILIZE}[
            behaviour
        ]

    def after_takeoff(self) -> int:
        return GUIDED

    def parse_mode(self, base_mode: int, p2: float, p3: float) -> int | None:
        if not int(base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or p2 != p2:
            return None
        mode = int(p2)
        return mode if mode in _NAMES else None

    def mode_name(self, custom_mode: int) -> str:
        return _NAMES.get(custom_mode, f"mode{custom_mode}")

    def flies_setpoints_on_ground(self) -> bool:
        return False

    def takes_setpoints(self, custom_mode: int) -> bool:
        return custom_mode == GUIDED

    def takeoff_accepted(self, custom_mode: int) -> bool:
        return custom_mode == GUIDED
