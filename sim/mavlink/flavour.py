"""What differs between the simulated PX4 and ArduPilot: the contract :mod:`sim.mavlink.autopilot` relies on.

The autopilot state machine is shared; a :class:`Flavour` tells it how modes are encoded on the wire, which
internal *behaviour* a mode is, which parameters exist and how integers travel, and the few rules where the
two autopilots' code differs (PX4's offboard entry check, ArduPilot's GUIDED timeouts and its refusal to fly
setpoints before a takeoff). Behaviours (``Behaviour``):

* ``offboard``: fly the newest setpoint (PX4 OFFBOARD, ArduPilot GUIDED);
* ``hold``: hold the position of the moment the mode was entered (PX4 AUTO.LOITER "Hold", ArduPilot LOITER /
  BRAKE / POSHOLD);
* ``takeoff``: climb to the takeoff altitude above the point where it started, then the flavour's
  ``after_takeoff`` mode;
* ``land``: descend at the flavour's landing speed, disarm on touchdown;
* ``manual``: a pilot mode with no RC in the sim (PX4 MANUAL/ALTCTL/POSCTL/..., ArduPilot STABILIZE/ALT_HOLD):
  on the ground it idles, in the air it holds the position (the RC-loss fallback of both autopilots).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sim.mavlink.params import Param, ParamStore

Behaviour = Literal["offboard", "hold", "takeoff", "land", "manual"]


@dataclass(frozen=True)
class LoopGains:
    """The cascaded position controller's gains (:mod:`sim.mavlink.inner_loop`), per horizontal (xy) and
    vertical (z) axis: position P [1/s], velocity P [1/s], velocity I [1/s^2]; speed limits [m/s]."""

    pos_p_xy: float
    pos_p_z: float
    vel_p_xy: float
    vel_i_xy: float
    vel_p_z: float
    vel_i_z: float
    v_max_xy: float
    v_max_up: float
    v_max_down: float


class Flavour:
    """Base: every attribute and method a flavour defines (see :mod:`sim.mavlink.px4`, ``ardupilot``)."""

    name: str
    autopilot: int  # MAV_AUTOPILOT of the HEARTBEAT
    capabilities: int  # AUTOPILOT_VERSION.capabilities
    bytewise: bool  # integer parameter encoding
    boot_mode: int  # custom_mode after boot
    gains: LoopGains

    def params(self) -> list[Param]:
        raise NotImplementedError

    @staticmethod
    def gains(p: ParamStore) -> LoopGains:
        """The loop gains from the parameter table ``p`` (read each time: a ``PARAM_SET`` takes effect)."""
        raise NotImplementedError

    def behaviour(self, custom_mode: int) -> Behaviour:
        raise NotImplementedError

    def mode_for(self, behaviour: Behaviour) -> int:
        """The custom_mode the autopilot itself switches to for ``behaviour`` (failsafe, takeoff, landing)."""
        raise NotImplementedError

    def after_takeoff(self) -> int:
        """The custom_mode once a takeoff reached its altitude."""
        raise NotImplementedError

    def parse_mode(self, base_mode: int, p2: float, p3: float) -> int | None:
        """The custom_mode asked for by ``DO_SET_MODE(base_mode, p2, p3)`` / ``SET_MODE``; None if no such mode."""
        raise NotImplementedError

    def mode_name(self, custom_mode: int) -> str:
        raise NotImplementedError

    def flies_setpoints_on_ground(self) -> bool:
        """PX4 takes off from the ground in OFFBOARD with a setpoint above it; ArduPilot GUIDED does nothing
        until ``NAV_TAKEOFF`` (``is_disarmed_or_landed`` keeps the motors at ground idle)."""
        raise NotImplementedError

    def takes_setpoints(self, custom_mode: int) -> bool:
        """Whether a setpoint received in ``custom_mode`` is stored (PX4: always, it feeds the offboard check;
        ArduPilot: only in GUIDED, its handler drops the rest)."""
        raise NotImplementedError

    def takeoff_accepted(self, custom_mode: int) -> bool:
        """Whether ``NAV_TAKEOFF`` is accepted in ``custom_mode`` (armed and landed is checked by the caller)."""
        raise NotImplementedError
