"""The simulated flight controller's position loop: a setpoint (position / velocity / acceleration) -> force.

A cascade as in PX4's ``PositionControl`` and ArduCopter's ``AC_PosControl``, on the point-mass model
(world ENU, SI units; forces with gravity NOT included, hover = ``(0, 0, m_bar g0)``, as in
:mod:`swarmrt.dynamics`), per UAV, evaluated once per autopilot tick and held over it (ZOH)::

    v_sp = v_ff + Kp (p_sp - p)                          (position term only on axes with a position setpoint)
    v_sp limited: |v_sp_xy| <= v_max_xy, -v_max_down <= v_sp_z <= v_max_up
    a_sp = a_ff + Kv (v_sp - v) + Ki I,   I += (v_sp - v) dt      (axes with a position or velocity setpoint)
    u = clamp(m_bar (a_sp + g0 z),  vehicle limits of :mod:`sim.limits`)

Any component may be NaN (not commanded): without a position the axis is velocity-controlled, without either
it is flown on ``a_ff`` alone. ``m_bar`` is the nominal mass (all the flight controller knows): the velocity
integrator takes up the mass / thrust errors and mean wind, as the autopilots' integrators do.

Anti-windup: the integrator is capped at ``i_max`` [m/s^2] per axis of ``Ki I`` and is not advanced on a tick
whose force the vehicle limits clamped (horizontal pair and vertical axis separately). A tracking
consequence worth knowing: with feed-forward the loop follows a smooth ``(p, v, a)`` trajectory with no lag,
without it a position step is flown with the cascade's time constants (PX4 defaults: ~1 s to 63 %).
"""

from __future__ import annotations

import numpy as np

from sim.limits import VehicleLimits, clamp_force
from sim.mavlink.flavour import LoopGains


class PositionLoop:
    """The cascade of one UAV. ``mass`` nominal m_bar [kg], ``g0`` [m/s^2], ``dt`` tick [s], ``limits``."""

    def __init__(self, mass: float, g0: float, dt: float, limits: VehicleLimits, i_max: float = 3.0) -> None:
        self.mass, self.g0, self.dt, self.limits, self.i_max = (
            float(mass),
            float(g0),
            float(dt),
            limits,
            i_max,
        )
        self._i = np.zeros(3)  # integral of the velocity error [m]

    def reset(self) -> None:
        self._i[:] = 0.0

    def force(
        self,
        g: LoopGains,
        pos: np.ndarray,
        vel: np.ndarray,
        p_sp: np.ndarray,
        v_sp: np.ndarray,
        a_ff: np.ndarray,
    ) -> np.ndarray:
        """The force (3,) [N] (finite, within the limits) for state ``pos``, ``vel`` (3,) and the setpoint
        ``p_sp`` [m], ``v_sp`` [m/s], ``a_ff`` [m/s^2] (3,) each, NaN where not commanded; advances the
        integrator by one tick."""
        kp = np.array([g.pos_p_xy, g.pos_p_xy, g.pos_p_z])
        kv = np.array([g.vel_p_xy, g.vel_p_xy, g.vel_p_z])
        ki = np.array([g.vel_i_xy, g.vel_i_xy, g.vel_i_z])
        has_p, has_v = np.isfinite(p_sp), np.isfinite(v_sp)
        controlled = has_p | has_v
        vs = np.where(has_v, v_sp, 0.0) + np.where(has_p, kp * (np.where(has_p, p_sp, 0.0) - pos), 0.0)
        sxy = float(np.hypot(vs[0], vs[1]))
        if sxy > g.v_max_xy:
            vs[:2] *= g.v_max_xy / sxy
        vs[2] = np.clip(vs[2], -g.v_max_down, g.v_max_up)
        err = np.where(controlled, vs - vel, 0.0)
        i_term = np.clip(ki * self._i, -self.i_max, self.i_max)
        a = np.where(np.isfinite(a_ff), a_ff, 0.0) + np.where(controlled, kv * err + i_term, 0.0)
        raw = self.mass * (a + np.array([0.0, 0.0, self.g0]))
        u = clamp_force(raw, self.limits)
        free = np.array([u[0] == raw[0] and u[1] == raw[1]] * 2 + [u[2] == raw[2]]) & controlled
        nxt = self._i + err * self.dt
        cap = np.where(ki > 0, self.i_max / np.maximum(ki, 1e-12), 0.0)
        self._i = np.where(free, np.clip(nxt, -cap, cap), np.where(controlled, self._i, 0.0))
        return u
