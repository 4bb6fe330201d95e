"""One simulated autopilot's state machine: arming, modes, setpoints, failsafes -> the force it flies.

I/O free (the MAVLink side is :mod:`sim.mavlink.endpoint`); times ``now`` [s] are the endpoint's own clock.
Positions, velocities and forces are world ENU [m, m/s, N]; setpoints arrive in the autopilot's LOCAL_NED,
whose origin is its ``home`` (its position at boot, world ENU (3,)), and are converted at once.

Rules, per flavour (:mod:`sim.mavlink.px4`, :mod:`sim.mavlink.ardupilot`), as the autopilots' code has them:

* **PX4 offboard entry** (``offboardCheck.cpp``): OFFBOARD is accepted only if a setpoint arrived less than
  ``COM_OF_LOSS_T`` ago (the check is ``now < t_setpoint + COM_OF_LOSS_T``); otherwise
  ``MAV_RESULT_TEMPORARILY_REJECTED`` and the mode stays. Setpoints are taken in every mode (they feed the
  check) and flown only in OFFBOARD.
* **PX4 offboard loss**: in OFFBOARD, no setpoint for longer than ``COM_OF_LOSS_T`` -> the ``COM_OBL_RC_ACT``
  action (Hold at the position of that moment, Land, or disarm); the vehicle stays there until a new mode is
  requested (counted in ``failsafes``).
* **ArduPilot GUIDED**: setpoints taken only in GUIDED; on the ground nothing is flown before ``NAV_TAKEOFF``;
  entering GUIDED in the air holds the position until a setpoint; velocity and acceleration targets older
  than ``GUID_TIMEOUT`` are zeroed (the vehicle stops where it is, counted in ``guided_timeouts``).
* Both: armed on the ground without leaving it for ``COM_DISARM_PRFLT`` / ``DISARM_DELAY`` -> disarm; on the
  ground again after flying for ``COM_DISARM_LAND`` (PX4) / 1 s (ArduPilot) -> disarm; disarmed -> no thrust.
* ``SET_POSITION_TARGET_LOCAL_NED`` with the force bit (512) or a frame other than ``MAV_FRAME_LOCAL_NED`` is
  rejected (counted); a field is used when its ``type_mask`` bit is clear and it is finite. A setpoint that
  leaves an axis with nothing finite, or gives x without y (PX4's ``PositionControl::_inputValid``), is flown
  as a stop (counted in ``setpoints_invalid``): PX4's ``generateFailsafeSetpoint`` "stop and wait" (velocity
  0), ArduCopter's "input is not valid so stop" (``mode_guided.init``: hold where it is). Before, such a
  setpoint (e.g. all NaN) was flown open loop at hover thrust, and it still fed the offboard-loss timer.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.limits import VehicleLimits
from sim.mavlink.flavour import Behaviour, Flavour
from sim.mavlink.inner_loop import PositionLoop
from sim.mavlink.params import ParamStore
from swarmrt.frames import ned_to_enu

log = logging.getLogger(__name__)

NAN3 = np.full(3, np.nan)
FORCE_BIT = 512
TAKEOFF_REACHED_M = 0.1  # takeoff done within this of its altitude [m]


def input_valid(p: np.ndarray, v: np.ndarray, a: np.ndarray) -> bool:
    """PX4's ``PositionControl::_inputValid``: every axis has a finite position, velocity or acceleration, and
    x and y come in pairs for each; the NED setpoint's used fields ``p``, ``v``, ``a`` (3,) each, NaN if not."""
    f = [np.isfinite(x) for x in (p, v, a)]
    return bool((f[0] | f[1] | f[2]).all() and all(x[0] == x[1] for x in f))


class SimAutopilot:
    """UAV ``uav`` (system id ``sysid``) of flavour ``flavour``, homed at ``home`` (3,) world ENU [m]."""

    def __init__(
        self,
        flavour: Flavour,
        uav: int,
        sysid: int,
        home: np.ndarray,
        mass: float,
        g0: float,
        dt: float,
        limits: VehicleLimits,
    ) -> None:
        self.fl, self.uav, self.sysid = flavour, uav, sysid
        self.home = np.array(home, dtype=float)
        self.params = ParamStore(flavour.params(), flavour.bytewise)
        self.loop = PositionLoop(mass, g0, dt, limits)
        self.mode = flavour.boot_mode
        self.armed = False
        self.contact = True  # on the ground (set by the physics each tick)
        self.pos, self.vel = self.home.copy(), np.zeros(3)
        self.force = np.zeros(3)
        self.sp_pos, self.sp_vel, self.sp_acc = NAN3.copy(), NAN3.copy(), NAN3.copy()
        self.sp_yaw = 0.0
        self.sp_t = -math.inf  # arrival time of the newest stored setpoint
        self.hold_pt = self.home.copy()
        self.mode_since = 0.0
        self.takeoff_pt: np.ndarray | None = None  # target of a takeoff in progress
        self.armed_at, self.flown, self.ground_since = 0.0, False, 0.0
        self.failsafe_active = False
        self.fs_time_s = self.fs_worst_m = (
            0.0  # time in the loss failsafe [s], worst drift from its hold point [m]
        )
        self.guided_timed_out = False
        self.counts = dict.fromkeys(
            (
                "setpoints",
                "setpoints_rejected",
                "setpoints_ignored",
                "setpoints_invalid",
                "mode_changes",
                "modes_rejected",
                "failsafes",
                "guided_timeouts",
                "arms",
                "disarms",
                "auto_disarms",
            ),
            0,
        )

    # ------------------------------------------------------------------ what the endpoint reports
    @property
    def behaviour(self) -> Behaviour:
        return "takeoff" if self.takeoff_pt is not None else self.fl.behaviour(self.mode)

    @property
    def base_mode(self) -> int:
        b = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.fl.behaviour(self.mode) != "manual":
            b |= mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_AUTO_ENABLED
        return b | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    @property
    def landed_state(self) -> int:
        if self.contact and self.takeoff_pt is None:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.takeoff_pt is not None:
            return mav.MAV_LANDED_STATE_TAKEOFF
        return mav.MAV_LANDED_STATE_LANDING if self.behaviour == "land" else mav.MAV_LANDED_STATE_IN_AIR

    # ------------------------------------------------------------------ inputs
    def setpoint(self, now: float, frame: int, type_mask: int, p, v, a, yaw: float) -> bool:
        """A ``SET_POSITION_TARGET_LOCAL_NED`` (``p``, ``v``, ``a``: NED (3,) each); True if stored."""
        if type_mask & FORCE_BIT or frame != mav.MAV_FRAME_LOCAL_NED:
            self._count_first("setpoints_rejected", f"frame {frame}, type_mask {type_mask}")
            return False
        if not self.fl.takes_setpoints(self.mode):
            self._count_first("setpoints_ignored", f"not taken in {self.fl.mode_name(self.mode)}")
            return False

        def used(vals, bit0: int) -> np.ndarray:
            arr = np.array(vals, dtype=float)
            mask = np.array([not type_mask & (bit0 << j) for j in range(3)])
            return np.where(mask & np.isfinite(arr), arr, np.nan)

        pn, vn, an = used(p, 1), used(v, 8), used(a, 64)
        if input_valid(pn, vn, an):
            self.sp_pos = self.home + ned_to_enu(pn)  # NaN stays NaN
            self.sp_vel, self.sp_acc = ned_to_enu(vn), ned_to_enu(an)
        else:  # PX4: stop and wait (zero velocity); ArduCopter: "input is not valid so stop" (hold here)
            self._count_first(
                "setpoints_invalid", "an axis with nothing finite to fly, or x without y: stopping"
            )
            self.sp_pos = NAN3.copy() if self.fl.name == "px4" else self.pos.copy()
            self.sp_vel, self.sp_acc = np.zeros(3), NAN3.copy()
        if not type_mask & 1024 and math.isfinite(yaw):
            self.sp_yaw = float(yaw)
        self.sp_t = now
        self.guided_timed_out = False
        self.counts["setpoints"] += 1
        if self.takeoff_pt is not None and self.fl.behaviour(self.mode) == "offboard" and not self.contact:
            self.takeoff_pt = None  # ArduPilot: a GUIDED target during takeoff takes over
        return True

    def set_mode(self, now: float, custom: int) -> int:
        """``DO_SET_MODE`` / ``SET_MODE`` to ``custom``; the MAV_RESULT."""
        if self.fl.behaviour(custom) == "offboard" and self.fl.name == "px4":
            loss_t = float(self.params["COM_OF_LOSS_T"])
            if not now < self.sp_t + loss_t:
                self.counts["modes_rejected"] += 1
                log.warning(
                    "uav%d: OFFBOARD rejected: newest setpoint %.2f s old (COM_OF_LOSS_T %.2f s)",
                    self.uav,
                    now - self.sp_t,
                    loss_t,
                )
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if self.fl.behaviour(custom) == "takeoff" and not (self.armed and self.contact):
            self.counts["modes_rejected"] += 1
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self._enter(now, custom, "requested")
        if self.fl.behaviour(custom) == "takeoff":
            self._start_takeoff(float(self.params["MIS_TAKEOFF_ALT"]))
        return mav.MAV_RESULT_ACCEPTED

    def arm(self, now: float, arm: bool, force: bool) -> int:
        if arm == self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not arm and not self.contact and not force:
            log.warning("uav%d: disarm refused in the air", self.uav)
            return mav.MAV_RESULT_DENIED
        self._set_armed(now, arm, "commanded")
        return mav.MAV_RESULT_ACCEPTED

    def takeoff(self, now: float, alt_m: float | None) -> int:
        """``NAV_TAKEOFF`` to ``alt_m`` [m] above the current position (None: the flavour's default)."""
        if not (self.armed and self.contact) or not self.fl.takeoff_accepted(self.mode):
            self.counts["modes_rejected"] += 1
            return mav.MAV_RESULT_TEMPORARILY_REJECTED if self.fl.name == "px4" else mav.MAV_RESULT_FAILED
        if self.fl.name == "px4":
            self._enter(now, self.fl.mode_for("takeoff"), "takeoff")
            alt_m = float(self.params["MIS_TAKEOFF_ALT"]) if alt_m is None else alt_m
        elif alt_m is None or not alt_m > 0:
            return mav.MAV_RESULT_DENIED
        self._start_takeoff(alt_m)
        return mav.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float, pos: np.ndarray, vel: np.ndarray, contact: bool) -> np.ndarray:
        """The force (3,) [N] world ENU for the coming tick, from the state at ``now`` and ground ``contact``."""
        self.pos, self.vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
        if contact and not self.contact:
            self.ground_since = now
        self.contact = contact
        self.flown |= self.armed and not contact
        self._timers(now)
        p, v, a = self._target(now)
        if self.failsafe_active:
            self.fs_time_s += self.loop.dt
            self.fs_worst_m = max(self.fs_worst_m, float(np.linalg.norm(self.pos - self.hold_pt)))
        if p is None:
            self.loop.reset()
            self.force = np.zeros(3)
        else:
            self.force = self.loop.force(self.fl.gains(self.params), self.pos, self.vel, p, v, a)
        return self.force

    def _target(self, now: float):
        if not self.armed:
            return None, None, None
        b = self.behaviour
        if b == "takeoff":
            assert self.takeoff_pt is not None
            if self.pos[2] >= self.takeoff_pt[2] - TAKEOFF_REACHED_M:
                self.hold_pt = self.takeoff_pt
                self.takeoff_pt = None
                log.info("uav%d: takeoff reached %.2f m", self.uav, self.hold_pt[2] - self.home[2])
                if self.fl.after_takeoff() != self.mode:
                    self._enter(now, self.fl.after_takeoff(), "takeoff done")
                return self.hold_pt, np.zeros(3), NAN3
            return self.takeoff_pt, NAN3, NAN3
        if b == "offboard":
            if self.fl.name == "px4" and not now < self.sp_t + float(self.params["COM_OF_LOSS_T"]):
                self._offboard_lost(now)
                return self._target(now)
            if self.fl.name == "ardupilot":
                if self.contact and not self.flown:
                    return None, None, None  # GUIDED on the ground: idle until NAV_TAKEOFF
                if self.sp_t < self.mode_since:
                    return self.hold_pt, np.zeros(3), NAN3
                if now - self.sp_t > float(self.params["GUID_TIMEOUT"]) and not self.guided_timed_out:
                    self._guided_timeout()
            return self.sp_pos, self.sp_vel, self.sp_acc
        if b == "land":
            speed = self._land_speed()
            return (
                np.array([self.hold_pt[0], self.hold_pt[1], np.nan]),
                np.array([np.nan, np.nan, -speed]),
                NAN3,
            )
        if b == "manual" and self.contact:
            return None, None, None
        return self.hold_pt, np.zeros(3), NAN3

    def _timers(self, now: float) -> None:
        if not self.armed or not self.contact:
            return
        if not self.flown and self.takeoff_pt is None:
            limit = float(self.params["COM_DISARM_PRFLT" if self.fl.name == "px4" else "DISARM_DELAY"])
            if limit > 0 and now - self.armed_at > limit:
                self._set_armed(now, False, f"auto-disarm: {limit:g} s armed on the ground without a takeoff")
        elif self.flown:
            limit = float(self.params["COM_DISARM_LAND"]) if self.fl.name == "px4" else 1.0
            if limit >= 0 and now - self.ground_since > limit:
                self._set_armed(now, False, "landed")

    # ------------------------------------------------------------------ transitions
    def _enter(self, now: float, custom: int, why: str) -> None:
        if custom != self.mode:
            self.counts["mode_changes"] += 1
            log.info(
                "uav%d: mode %s -> %s (%s)",
                self.uav,
                self.fl.mode_name(self.mode),
                self.fl.mode_name(custom),
                why,
            )
        self.mode, self.mode_since = custom, now
        self.takeoff_pt = None
        self.failsafe_active = False
        self.hold_pt = self.pos.copy()

    def _start_takeoff(self, alt_m: float) -> None:
        self.takeoff_pt = self.pos + np.array([0.0, 0.0, alt_m])
        log.info("uav%d: takeoff to %.2f m", self.uav, alt_m)

    def _set_armed(self, now: float, armed: bool, why: str) -> None:
        self.armed, self.armed_at, self.flown = armed, now, False
        self.counts["arms" if armed else "disarms"] += 1
        if not armed:
            self.takeoff_pt = None
            if why.startswith("auto") or why == "landed":
                self.counts["auto_disarms"] += 1
        log.info("uav%d: %s (%s)", self.uav, "armed" if armed else "disarmed", why)

    def _offboard_lost(self, now: float) -> None:
        act = int(self.params["COM_OBL_RC_ACT"])
        self.counts["failsafes"] += 1
        log.warning(
            "uav%d: offboard lost (no setpoint for %.2f s > COM_OF_LOSS_T): failsafe, COM_OBL_RC_ACT=%d",
            self.uav,
            now - self.sp_t,
            act,
        )
        if act in (6, 7):
            self._set_armed(now, False, "offboard-loss failsafe")
            self._enter(now, self.fl.mode_for("hold"), "offboard-loss failsafe")
        else:
            self._enter(now, self.fl.mode_for("land" if act == 4 else "hold"), "offboard-loss failsafe")
        self.failsafe_active = True

    def _guided_timeout(self) -> None:
        self.guided_timed_out = True
        self.counts["guided_timeouts"] += 1
        if not np.all(np.isfinite(self.sp_pos)):
            self.sp_pos = np.where(np.isfinite(self.sp_pos), self.sp_pos, self.pos)
        self.sp_vel, self.sp_acc = np.zeros(3), NAN3.copy()
        log.info("uav%d: GUIDED velocity/acceleration target timed out, stopping", self.uav)

    def _land_speed(self) -> float:
        if self.fl.name == "px4":
            return float(self.params["MPC_LAND_SPEED"])
        return float(self.params["LAND_SPEED"]) / 100.0

    def _count_first(self, key: str, why: str) -> None:
        self.counts[key] += 1
        if self.counts[key] == 1:
            log.warning("uav%d: setpoint %s (%s); further ones are counted", self.uav, key.split("_")[1], why)
