"""Named formation layouts and reference trajectories.

World frame ENU (z up), SI units, times in seconds on the swarm clock. A formation reference is a centre
trajectory plus one constant offset per UAV (world frame, not rotated with heading)::

    p_ref_i(t) = c(t) + o_i(t),    o_i constant except during a slot swap

* layouts: :func:`triangle_offsets`, :func:`polygon_offsets`, :func:`grid_offsets`, :func:`formation_offsets`
  return (M, 3) offsets in the horizontal plane with centroid at the origin;
* centre trajectories (:class:`Hover`, :class:`Circle`, :class:`Line`, :class:`Lemniscate`) map times (K,) to
  position, velocity, acceleration, each (K, 3), analytically; :class:`Wander` is a seeded smooth random path
  (speed phases accelerate / decelerate / steady, smoothly varying curvature, gentle climbs) whose time-mean
  speed and time-mean curvature equal its parameters exactly over ``[0, duration]``;
* :class:`FormationReference` gives ``ref(i, t) -> (K, 6)`` (pos, vel) and ``acc(i, t) -> (K, 3)``; its
  :class:`Swap` option exchanges two slots along the straight line between them with the cosine blend
  ``s(tau) = (1 - cos(pi tau)) / 2``, ``tau = (t - t_start) / duration`` clipped to [0, 1], so the two UAVs
  would meet halfway without a separation constraint; velocity is continuous, acceleration bounded;
* :data:`SCENARIOS` (this module) maps a name to a factory returning a :class:`Scenario` (reference + matching x0).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from swarmrt.scenarios.layers import ShuttleReference, downwash_cross, stack_tight
from swarmrt.scenarios.layouts import formation_offsets, grid_offsets, polygon_offsets, triangle_offsets
from swarmrt.scenarios.leader import replay_triangle
from swarmrt.scenarios.paths import PVA, CentreTrajectory, Circle, Hover, Lemniscate, Line
from swarmrt.scenarios.reference import FormationReference
from swarmrt.scenarios.swaps import Swap
from swarmrt.scenarios.wander import Wander

__all__ = [
    "PVA",
    "SCENARIOS",
    "CentreTrajectory",
    "Circle",
    "FormationReference",
    "Hover",
    "Lemniscate",
    "Line",
    "Scenario",
    "ShuttleReference",
    "Swap",
    "Wander",
    "formation_offsets",
    "grid_offsets",
    "make_scenario",
    "polygon_offsets",
    "triangle_offsets",
]


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    reference: FormationReference
    duration: float  # [s]
    d_ref: float  # [m] nominal neighbour spacing

    @property
    def n_uav(self) -> int:
        return self.reference.n_uav

    def x0(self) -> np.ndarray:
        """Initial states (M, 6) on the reference at t=0."""
        return self.reference.x0(0.0)


def _tri(
    name: str, centre: CentreTrajectory, d_ref: float, duration: float, swap: Swap | None = None
) -> Scenario:
    return Scenario(name, FormationReference(centre, triangle_offsets(d_ref), swap=swap), duration, d_ref)


def _grid(name: str, centre: CentreTrajectory, n_uav: int, d_ref: float, duration: float) -> Scenario:
    return Scenario(name, FormationReference(centre, grid_offsets(n_uav, d_ref)), duration, d_ref)


def _triangle_hover(d_ref: float = 1.2, altitude: float = 2.0, duration: float = 20.0) -> Scenario:
    return _tri("triangle-hover", Hover((0.0, 0.0, altitude)), d_ref, duration)


def _triangle_circle(d_ref: float = 1.2, speed: float = 8.0, radius: float = 20.0, altitude: float = 2.0,
                     duration: float = 30.0) -> Scenario:  # fmt: skip
    return _tri("triangle-circle", Circle(radius, speed, altitude), d_ref, duration)


def _triangle_line(d_ref: float = 1.2, speed: float = 8.0, altitude: float = 2.0,
                   duration: float = 20.0) -> Scenario:  # fmt: skip
    return _tri("triangle-line", Line((speed, 0.0, 0.0), (0.0, 0.0, altitude)), d_ref, duration)


def _triangle_lemniscate(d_ref: float = 1.2, a: float = 10.0, period: float = 20.0, altitude: float = 2.0,
                         duration: float = 40.0) -> Scenario:  # fmt: skip
    return _tri("triangle-lemniscate", Lemniscate(a, period, altitude), d_ref, duration)


def _triangle_swap(d_ref: float = 1.2, altitude: float = 2.0, i: int = 0, j: int = 1, t_start: float = 2.0,
                   swap_duration: float = 4.0, duration: float = 10.0) -> Scenario:  # fmt: skip
    swap = Swap(i, j, t_start, swap_duration)
    return _tri("triangle-swap", Hover((0.0, 0.0, altitude)), d_ref, duration, swap)


def _grid_hover(n_uav: int = 10, d_ref: float = 1.2, altitude: float = 2.0,
                duration: float = 20.0) -> Scenario:  # fmt: skip
    return _grid("grid-hover", Hover((0.0, 0.0, altitude)), n_uav, d_ref, duration)


def _grid_circle(n_uav: int = 30, d_ref: float = 1.2, speed: float = 8.0, radius: float = 30.0,
                 altitude: float = 2.0, duration: float = 30.0) -> Scenario:  # fmt: skip
    return _grid("grid-circle", Circle(radius, speed, altitude), n_uav, d_ref, duration)


def _polygon_circle_swap(n_uav: int = 3, d_ref: float = 1.5, radius: float = 8.0, speed: float = 3.0,
                         altitude: float = 2.0, i: int = 0, j: int = 1, t_start: float = 4.0,
                         t_start2: float = 11.0, swap_duration: float = 3.0,
                         duration: float = 20.0) -> Scenario:  # fmt: skip
    """Regular ``n_uav``-gon of side ``d_ref`` (:func:`polygon_offsets`, for any M) whose centre flies a
    :class:`Circle`; UAVs ``i`` and ``j`` swap slots over ``[t_start, t_start + swap_duration]`` and back over
    ``[t_start2, t_start2 + swap_duration]`` (``t_start2 < 0``: one swap only). The ``bench nmpc`` scenario."""
    swaps = [Swap(int(i), int(j), t_start, swap_duration)]
    if 0 <= t_start2 < t_start + swap_duration:
        raise ValueError(f"t_start2 = {t_start2} s: the second swap overlaps the first")
    if t_start2 >= 0:
        swaps.append(Swap(int(i), int(j), t_start2, swap_duration))
    ref = FormationReference(Circle(radius, speed, altitude), polygon_offsets(int(n_uav), d_ref), swap=swaps)
    return Scenario("polygon-circle-swap", ref, duration, d_ref)


def _triangle_wander(d_ref: float = 3.0, dz: float = 0.0, seed: int = 0, duration: float = 60.0,
                     speed_mean: float = 3.0, speed_std: float = 0.6, accel: float = 0.8,
                     accel_frac: float = 0.25, decel_frac: float = 0.3, dv_min: float = 0.5,
                     curvature_mean: float = 0.1, curvature_std: float = 0.06, turn_hold: float = 4.0,
                     turn_blend: float = 1.5, altitude: float = 3.0, climb: float = 0.3) -> Scenario:  # fmt: skip
    """Triangle of side ``d_ref`` on a :class:`Wander` path; UAV 0 raised by ``dz`` [m] above the other two
    (offsets keep their centroid at the centre, so ``z_0 = z_c + 2 dz / 3``, ``z_1 = z_2 = z_c - dz / 3``)."""
    centre = Wander(
        seed=int(seed), duration=duration, speed_mean=speed_mean, speed_std=speed_std, accel=accel,
        accel_frac=accel_frac, decel_frac=decel_frac, dv_min=dv_min, curvature_mean=curvature_mean,
        curvature_std=curvature_std, turn_hold=turn_hold, turn_blend=turn_blend, altitude=altitude,
        climb=climb, min_altitude=1.0 + max(dz, 0.0) / 3.0,
    )  # fmt: skip
    off = triangle_offsets(d_ref)
    off[:, 2] = np.array([2.0, -1.0, -1.0]) * dz / 3.0
    return Scenario("triangle-wander", FormationReference(centre, off), duration, d_ref)


def _triangle_replay(recording: int = 0, d_ref: float = 3.0, yaw_deg: float = 0.0, altitude: float = 1.5,
                     duration: float = 0.0) -> Scenario:  # fmt: skip
    """Triangle of side ``d_ref`` on a replayed real flight (:func:`swarmrt.scenarios.leader.replay_triangle`);
    ``duration`` 0: the replay's length."""
    ref, length = replay_triangle(int(recording), d_ref, yaw_deg, altitude)
    return Scenario("triangle-replay", ref, float(duration) or length, d_ref)


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "triangle-hover": _triangle_hover,
    "triangle-circle": _triangle_circle,
    "triangle-line": _triangle_line,
    "triangle-lemniscate": _triangle_lemniscate,
    "triangle-swap": _triangle_swap,
    "grid-hover": _grid_hover,
    "grid-circle": _grid_circle,
    "triangle-wander": _triangle_wander,
    "polygon-circle-swap": _polygon_circle_swap,
    "downwash-cross": downwash_cross,  # layers passing at dz 0.3-0.6 m (swarmrt/scenarios/layers.py)
    "stack-tight": stack_tight,  # a tight column, levels shuttling in and out (swarmrt/scenarios/layers.py)
    "triangle-replay": _triangle_replay,  # a real recorded flight (swarmrt/scenarios/leader.py)
}


def make_scenario(name: str, **kwargs: float) -> Scenario:
    """Build scenario ``name`` with factory keyword overrides (unknown keywords raise TypeError naming them)."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name](**kwargs)
