"""The simulated flight controller's position-hold failsafe (PX4's offboard-loss failsafe, action "hold").

When a UAV's offboard commands stop (see :class:`sim.core.Simulator`: ``sim.failsafe_after_s`` without a fresh
command, or its agent's liveliness token gone), its flight controller holds the position it had at that moment,
``p_hold``, under the TRUE dynamics, closed loop, as a real autopilot's hold mode does. The MAVLink vehicle
backend maps onto the same behaviour (PX4: ``COM_OF_LOSS_T`` then ``COM_OBL_RC_ACT`` = position hold).

Controller, per UAV and axis, evaluated once per control tick on the published (measured) state and held
over the tick (ZOH, like every command)::

    e = p_hold - p
    v_sp = sat(kp / kd * e, v_max)                 velocity set point, its norm at most v_max
    a = kd (v_sp - v) + ki I,      I = sum of e dt over the ticks in hold (forward Euler)
    u = clamp(m_bar (a + g z),  vehicle limits of :mod:`sim.limits`)

Near the hold point (``|kp / kd e| <= v_max``: within 1 m at the defaults) that is the PID on the position error with
velocity damping, ``a = kp e - kd v + ki I``; farther away (a vehicle that entered the failsafe fast and overshot,
or a hold point moved away) it flies back at ``v_max`` instead of accelerating all the way, as PX4's cascaded
position controller does.

``m_bar`` is the NOMINAL mass (all the flight controller knows); the integrator absorbs what the model
misses, e.g. a 5 % heavier vehicle (0.49 N) and the mean wind through drag (0.1 N), so there is no steady-state
offset. Gains (as accelerations, :class:`HoldGains`): the per-axis closed loop of the nominal vehicle,
unsaturated, is ``s^3 + kd s^2 + kp s + ki = (s + w)^3`` with ``w`` = 2 rad/s, i.e. kp = 12 1/s^2, kd = 6 1/s,
ki = 8 1/s^3: no overshoot of the error to a step force, a hold that stops from speed v0 within about
``0.23 v0 / w`` (0.23 m from 2 m/s) unless the tilt limit bounds the braking, and ``w`` dt = 0.1 at 20 Hz.

Anti-windup: the integral term is capped (``i_max``, per axis), and it is not advanced on a tick whose output
the vehicle limits clamped (separately for the vertical axis and the horizontal pair), nor on an axis whose
error is outside the linear region (``|e| > v_max kd / kp``): conditional integration, so a long way back
winds nothing up while the vertical axis keeps absorbing the mass error.
Each engagement starts from ``I = 0`` at the position of that moment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.limits import VehicleLimits, clamp_force


@dataclass(frozen=True)
class HoldGains:
    """PID gains of the hold as accelerations (multiplied by the nominal mass): ``kp`` [1/s^2], ``kd`` [1/s],
    ``ki`` [1/s^3]; ``i_max`` [m/s^2] caps ``|ki I|`` per axis (3 m/s^2 ~ a 30 % mass error); ``v_max`` [m/s]
    bounds the velocity set point."""

    kp: float = 12.0
    kd: float = 6.0
    ki: float = 8.0
    i_max: float = 3.0
    v_max: float = 2.0


class PositionHold:
    """Position hold of M UAVs; only the engaged ones are controlled.

    Args:
        n_uav: M.
        mass: nominal mass m_bar [kg].
        g0: gravity [m/s^2].
        dt: control period [s] (the integrator's step).
        limits: the vehicle limits the output is clamped to.
        gains: :class:`HoldGains`.
    """

    def __init__(
        self,
        n_uav: int,
        mass: float,
        g0: float,
        dt: float,
        limits: VehicleLimits,
        gains: HoldGains | None = None,
    ) -> None:
        self.n_uav, self.mass, self.g0, self.dt = n_uav, float(mass), float(g0), float(dt)
        self.limits, self.gains = limits, gains or HoldGains()
        self.engaged = np.zeros(n_uav, dtype=bool)
        self.target = np.zeros((n_uav, 3))  # p_hold [m], valid where engaged
        self._integral = np.zeros((n_uav, 3))  # I [m s]

    def engage(self, i: int, pos: np.ndarray) -> None:
        """Start holding UAV ``i`` at ``pos`` (3,) [m] (its position now), integrator reset."""
        self.engaged[i] = True
        self.target[i] = pos
        self._integral[i] = 0.0

    def release(self, i: int) -> None:
        """Stop holding UAV ``i``."""
        self.engaged[i] = False
        self._integral[i] = 0.0

    def force(self, i: int, pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The hold's force (3,) [N] for engaged UAV ``i`` at position ``pos`` (3,) [m], velocity ``vel`` (3,)
        [m/s] (finite, within the vehicle limits); advances its integrator by one tick."""
        g = self.gains
        e = self.target[i] - np.asarray(pos, dtype=float)
        v_sp = (g.kp / g.kd) * e
        speed = float(np.linalg.norm(v_sp))
        if speed > g.v_max:
            v_sp *= g.v_max / speed
        i_term = np.clip(g.ki * self._integral[i], -g.i_max, g.i_max)
        a = g.kd * (v_sp - np.asarray(vel, dtype=float)) + i_term
        raw = self.mass * (a + np.array([0.0, 0.0, self.g0]))
        u = clamp_force(raw, self.limits)
        free = np.array([u[0] == raw[0] and u[1] == raw[1]] * 2 + [u[2] == raw[2]])
        free &= np.abs(e) <= g.v_max * g.kd / g.kp  # and only axes inside the linear region
        if g.ki > 0:
            nxt = self._integral[i] + e * self.dt
            cap = g.i_max / g.ki
            self._integral[i] = np.where(free, np.clip(nxt, -cap, cap), self._integral[i])
        return u
