"""The bus vehicle's force guard (agents.sim_vehicle.hold_safe_force): a last command the flight controller flies
for ``t_hold`` cannot take the vehicle past ``v_max``, and a safe command passes unchanged (the same object)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.sim_vehicle import HoldSafe, hold_safe_force

G = HoldSafe(v_max=8.0, t_hold=0.5, mass=1.0, g0=9.81)
HOVER = np.array([0.0, 0.0, 9.81])


def _held_speed(force, vel, g=G) -> float:
    a = (np.asarray(force) - np.array([0.0, 0.0, g.mass * g.g0])) / g.mass
    return float(np.linalg.norm(np.asarray(vel) + a * g.t_hold))


def test_a_safe_command_is_the_same_object():
    f = HOVER + np.array([12.0, 0.0, 0.0])  # 12 m/s^2 from 2 m/s: 8 m/s after 0.5 s, at the cap
    assert hold_safe_force(f, np.array([2.0, 0.0, 0.0]), G) is f


def test_full_tilt_at_speed_is_cut_to_the_cap_keeping_the_sideways_part():
    vel = np.array([5.0, 0.0, 0.0])
    f = HOVER + np.array([10.0, 3.0, 0.0])  # the netdrop case: 5 m/s, pushing on at about full tilt
    out = hold_safe_force(f, vel, G)
    assert abs(_held_speed(out, vel) - G.v_max) < 1e-9
    assert out[1] == f[1] and out[2] == f[2]  # only the component along the velocity is cut
    assert out[0] < f[0]


def test_beyond_the_cap_it_may_only_slow_down():
    vel = np.array([0.0, -10.0, 0.0])
    out = hold_safe_force(HOVER + np.array([0.0, -5.0, 0.0]), vel, G)
    assert out[1] > 0.0  # braking, to be back at the cap after t_hold
    assert abs(_held_speed(out, vel) - G.v_max) < 1e-9


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-12, 12), min_size=3, max_size=3),
    st.lists(st.floats(-7.9, 7.9), min_size=3, max_size=3),
)
def test_never_past_the_cap_from_below_it(acc, vel):
    vel = np.array(vel)
    if np.linalg.norm(vel) > G.v_max:
        return
    out = hold_safe_force(HOVER + np.array(acc), vel, G)
    assert _held_speed(out, vel) <= G.v_max + 1e-9 or np.linalg.norm(vel) < 1e-9
