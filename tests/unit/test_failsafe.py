"""The vehicle limits (``sim.limits``) and the flight controller's position hold (``sim.failsafe``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.failsafe import HoldGains, PositionHold
from sim.limits import VehicleLimits, clamp_force
from sim.world import World
from swarmrt.dynamics import PointMassParams

LIM = VehicleLimits()  # 31 N, 60 deg


def _tilt_deg(u: np.ndarray) -> float:
    return math.degrees(math.atan2(math.hypot(u[0], u[1]), u[2]))


def _within(u: np.ndarray, lim: VehicleLimits = LIM) -> bool:
    n = np.linalg.norm(u)
    return bool(
        np.all(np.isfinite(u))
        and u[2] >= 0
        and n <= lim.max_thrust_n * (1 + 1e-12)
        and (n == 0 or _tilt_deg(u) <= lim.max_tilt_deg + 1e-9)
    )


def test_forces_inside_the_limits_pass_bit_for_bit():
    rng = np.random.default_rng(0)
    lo, hi = np.array([-12.0, -12.0, 0.0]), np.array([12.0, 12.0, 25.0])  # the NMPC's own box (defaults)
    u = rng.uniform(lo, hi, (5000, 3))
    u = u[[_tilt_deg(x) <= LIM.max_tilt_deg for x in u]]
    assert np.array_equal(clamp_force(u, LIM), u)
    assert np.array_equal(clamp_force(np.array([12.0, 12.0, 25.0]), LIM), [12.0, 12.0, 25.0])  # |u| = 30.2


@pytest.mark.parametrize(
    "u,want",
    [
        ((1e308, 1e308, 1e308), (0.0, 0.0, 31.0)),  # vertical priority: max thrust, no room left sideways
        ((-1e308, 0.0, 0.0), (0.0, 0.0, 0.0)),  # sideways only: no thrust (a rotor cannot do that)
        ((0.0, 0.0, -1e6), (0.0, 0.0, 0.0)),  # no negative thrust
        ((1.7e308, -1.7e308, 5.0), None),
        ((100.0, 0.0, 9.81), (9.81 * math.sqrt(3), 0.0, 9.81)),  # huge tilt -> 60 deg at the same u_z
        ((-1e-300, 5e-324, 1.0), (-1e-300, 5e-324, 1.0)),
    ],
)
def test_absurd_forces_are_mapped_onto_the_limits(u, want):
    got = clamp_force(np.array(u), LIM)
    assert _within(got)
    if want is not None:
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    else:
        assert got[2] == 5.0 and math.isclose(_tilt_deg(got), 60.0) and got[0] > 0 > got[1]


def test_random_and_extreme_forces_always_end_within_the_limits():
    rng = np.random.default_rng(1)
    exps = rng.uniform(-310, 308, (20000, 3))
    u = rng.choice([-1.0, 1.0], (20000, 3)) * 10.0**exps
    out = clamp_force(u, LIM)
    assert all(_within(x) for x in out)
    lim = VehicleLimits(max_thrust_n=15.0, max_tilt_deg=20.0)
    assert all(_within(x, lim) for x in clamp_force(u[:2000], lim))


def test_limits_are_checked():
    for bad in ({"max_thrust_n": 0.0}, {"max_tilt_deg": 90.0}, {"max_thrust_n": float("nan")}):
        with pytest.raises(ValueError):
            VehicleLimits(**bad)


def _hold_world(seed: int, dist: str = "moderate", v0=(0.0, 0.0, 0.0)):
    params = PointMassParams(1.0, 9.81)
    x0 = np.array([[0.0, 0.0, 2.0, *v0]])
    world = World(params, dist, 1, 0.05, 10, seed, x0)
    hold = PositionHold(1, params.mass, params.g0, 0.05, LIM)
    return world, hold


def _fly(world, hold, seconds: float) -> np.ndarray:
    hold.engage(0, world.state[0, :3])
    traj = []
    for _ in range(int(round(seconds / world.dt))):
        x = world.measured_state[0]
        u = hold.force(0, x[:3], x[3:])
        assert _within(u)
        world.step(u[None])
        traj.append(world.state[0, :3].copy())
    return np.array(traj)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hold_keeps_a_heavier_vehicle_in_wind_at_its_point(seed):
    """Moderate disturbances (5 % heavier, 1 m/s mean wind and gusts through drag, 0.2 N force noise), at
    rest: the hold stays within a few cm and the integrator removes the offset (measured, seeds 0-2: worst
    0.036-0.041 m, the last 5 s' mean within 5 mm of the point); the open-loop nominal-mass hover the sim used
    before sinks 50-58 m in the same 20 s."""
    world, hold = _hold_world(seed)
    p0 = world.state[0, :3].copy()
    traj = _fly(world, hold, 20.0)
    drift = np.linalg.norm(traj - p0, axis=1)
    assert drift.max() < 0.1
    assert np.linalg.norm(traj[-100:].mean(axis=0) - p0) < 0.01
    world2, _ = _hold_world(seed)
    for _ in range(400):
        world2.step(np.array([[0.0, 0.0, 9.81]]))
    assert world2.state[0, 2] - p0[2] < -20.0


def test_hold_stops_a_moving_vehicle_and_returns():
    """From 2 m/s (the demo's speed) the hold stops within 0.22 m (measured; 0.23 v0 / w unsaturated) and
    comes back to within 0.014 m."""
    world, hold = _hold_world(0, v0=(2.0, 0.0, 0.0))
    p0 = world.state[0, :3].copy()
    traj = _fly(world, hold, 20.0)
    drift = np.linalg.norm(traj - p0, axis=1)
    assert 0.1 < drift.max() < 0.35
    assert drift[-100:].max() < 0.05


def test_hold_anti_windup_far_from_its_point():
    """Engaged 10 m away from its point (velocity set point saturated for seconds), the integrator stays put
    and capped, so the vehicle comes back at v_max and keeps its altitude (measured: 0.08 m off), without a
    windup overshoot: what is left (0.20 m measured, 0.18 m without disturbances) is the linear PID's own from
    v_max at the edge of its linear region."""
    world, hold = _hold_world(0)
    target = np.array([10.0, 0.0, 2.0])
    hold.engage(0, target)
    xs = []
    for _ in range(400):
        x = world.measured_state[0]
        world.step(hold.force(0, x[:3], x[3:])[None])
        xs.append(world.state[0].copy())
        assert np.all(np.abs(HoldGains().ki * hold._integral[0]) <= HoldGains().i_max + 1e-12)
    xs = np.array(xs)
    assert np.abs(xs[:, 3]).max() < 1.2 * HoldGains().v_max
    assert xs[:, 0].max() < target[0] + 0.25
    assert np.linalg.norm(xs[-1, :3] - target) < 0.05
    assert np.abs(xs[:, 2] - 2.0).max() < 0.1
