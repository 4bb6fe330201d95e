"""The MAVLink agent's own setpoints (agents/mavlink_run.py): the stall hold's braking ramp and the speed limit
on what the agent sends, checked against the simulated autopilot's position loop (sim/mavlink/inner_loop.py,
PX4's default gains) flying them on the point-mass model."""

from __future__ import annotations

import numpy as np

from agents.mavlink_run import BRAKE_ACC, LEAD_S, brake_setpoint, limit_setpoint
from agents.vehicle import Setpoint
from sim.limits import VehicleLimits
from sim.mavlink.inner_loop import PositionLoop
from sim.mavlink.params import ParamStore
from sim.mavlink.px4 import PX4

DT, MASS, G0 = 0.01, 1.0, 9.81


def _sp(pos, vel, acc) -> Setpoint:
    return Setpoint(3, 0.1, np.zeros(3), np.asarray(acc, float), np.asarray(pos, float), np.asarray(vel, float),
                    np.full((1, 6), np.nan), "ok", 1.0)  # fmt: skip


def _fly(setpoint_at, p, v, seconds: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Fly ``setpoint_at(t, p, v) -> Setpoint`` with PX4's cascade for ``seconds``; the path flown."""
    px4 = PX4()
    gains = px4.gains(ParamStore(px4.params(), px4.bytewise))
    loop = PositionLoop(MASS, G0, DT, VehicleLimits())
    path = []
    for k in range(int(round(seconds / DT))):
        sp = setpoint_at(k * DT, p, v)
        u = loop.force(gains, p, v, sp.pos, sp.vel, sp.acc)
        a = u / MASS - np.array([0.0, 0.0, G0])
        v = v + a * DT
        p = p + v * DT
        path.append(p.copy())
    return p, v, path


def test_the_braking_ramp_stops_on_its_point_and_the_cascade_holds_it_there():
    p0, v0 = np.array([0.0, 0.0, 2.0]), np.array([3.0, -1.0, 0.0])
    stop = brake_setpoint(p0, v0, np.inf)
    assert np.allclose(stop.pos, p0 + v0 * np.linalg.norm(v0) / (2 * BRAKE_ACC)) and not stop.vel.any()
    mid = brake_setpoint(p0, v0, 0.2)
    assert np.isclose(np.linalg.norm(mid.vel), np.linalg.norm(v0) - 0.2 * BRAKE_ACC)
    assert np.isclose(np.linalg.norm(mid.acc), BRAKE_ACC) and mid.acc @ v0 < 0
    p, v, path = _fly(lambda t, p, v: brake_setpoint(p0, v0, t), p0, v0, 4.0)
    worst = max(np.linalg.norm(q - brake_setpoint(p0, v0, (k + 1) * DT).pos) for k, q in enumerate(path))
    assert worst < 0.15, worst  # the cascade follows the ramp (feed-forward), then holds its point
    assert np.linalg.norm(p - stop.pos) < 0.05 and np.linalg.norm(v) < 0.05


def test_a_position_step_at_speed_overshoots_where_the_ramp_does_not():
    """Why the hold is a ramp (mavlink_run's docstring): the old hold, a position step at the hold's start."""
    p0, v0 = np.zeros(3) + [0.0, 0.0, 2.0], np.array([2.3, 0.0, 0.0])
    _, _, path = _fly(lambda t, p, v: _sp(p0, np.zeros(3), np.zeros(3)), p0, v0, 4.0)
    overshoot = max(q[0] for q in path) - p0[0]
    stop = brake_setpoint(p0, v0, np.inf).pos
    _, _, ramp = _fly(lambda t, p, v: brake_setpoint(p0, v0, t), p0, v0, 4.0)
    assert overshoot > 0.5 and max(q[0] for q in ramp) - stop[0] < 0.1, overshoot


def test_the_speed_limit_caps_velocity_lead_and_the_push_of_acceleration():
    pos, vel = np.array([0.0, 0.0, 2.0]), np.array([3.8, 0.0, 0.0])
    sp = _sp([5.0, 0.0, 2.0], [9.0, 0.0, 0.0], [6.0, 2.0, 0.0])
    out = limit_setpoint(sp, pos, vel, 4.0)
    assert np.isclose(np.linalg.norm(out.vel), 4.0)
    assert np.isclose(out.acc[0], 0.0) and np.isclose(out.acc[1], 2.0)  # only the push along the flight goes
    assert np.isclose(np.linalg.norm(out.pos - pos), 4.0 * LEAD_S)
    slow = _sp([0.1, 0.0, 2.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    assert limit_setpoint(slow, pos, np.array([1.0, 0.0, 0.0]), 4.0) is slow  # inside the limits: untouched
    brake = _sp([0.1, 0.0, 2.0], [3.0, 0.0, 0.0], [-3.0, 0.0, 0.0])
    assert limit_setpoint(brake, pos, vel, 4.0).acc[0] == -3.0  # braking is never cut


def test_a_stale_catch_up_setpoint_flown_with_the_limit_stays_near_the_limit():
    """A catching-up setpoint held 0.5 s (the agent's ticks late): without the limit its acceleration
    feed-forward takes the vehicle well past the velocity asked for; with it, no faster than about the limit."""
    pos, vel = np.array([0.0, 0.0, 2.0]), np.array([2.0, 0.0, 0.0])
    sp = _sp([0.3, 0.0, 2.0], [6.0, 0.0, 0.0], [8.0, 0.0, 0.0])
    _, v_raw, _ = _fly(lambda t, p, v: sp, pos, vel, 0.5)
    _, v_lim, _ = _fly(lambda t, p, v: limit_setpoint(sp, p, v, 4.0), pos, vel, 0.5)
    assert np.linalg.norm(v_raw) > 6.0 and np.linalg.norm(v_lim) < 4.6, (v_raw, v_lim)
