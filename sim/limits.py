"""Physical limits of the simulated multirotor, and the clamp every force passes before it is applied.

A point-mass multirotor makes its force ``u`` (world ENU, N, gravity NOT included: hover is ``(0, 0, m g)``)
with one collective thrust ``T >= 0`` along its body z axis ``b``: ``u = T b``. Its limits (``sim.*`` in
:class:`swarmrt.config.run.SimConfig`):

* ``T <= max_thrust_n`` (default 31 N, about 3.2 x the weight of the 1 kg nominal vehicle; chosen so that
  every force inside the NMPC's own box ``nmpc.u_min``/``nmpc.u_max`` = ``(+-12, +-12, 0..25)`` N, whose
  largest norm is ``|(12, 12, 25)|`` = 30.2 N, passes unchanged);
* no negative thrust: rotors cannot push the vehicle down, so ``u_z >= 0``;
* tilt, the angle between ``b`` and world z, ``<= max_tilt_deg`` (default 60 deg; the shipped scenarios
  need at most 46.5 deg, measured in ``polygon-circle-swap`` during a swap, 7.2 deg in
  ``deploy/configs/local_sim.yaml``, 29 deg in the 10 m/s formation of ``swarmrt eval formation``).

:func:`clamp_force` maps any finite command onto that set with vertical priority, as PX4's position
controller allocates thrust (vertical first, horizontal with what is left): ``u_z`` is clipped to
``[0, max_thrust_n]``, then the horizontal part keeps its direction and is shortened to
``min(u_z tan(max_tilt), sqrt(max_thrust^2 - u_z^2))``. So a force pointing down, or horizontal only,
becomes zero thrust (the vehicle falls for that tick, as a real one would); the result never overflows,
whatever the input's magnitude (up to the largest float). Non-finite input is the caller's to refuse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class VehicleLimits:
    """``max_thrust_n`` [N] > 0 and ``max_tilt_deg`` in (0, 90) [deg]; see the module docstring."""

    max_thrust_n: float = 31.0
    max_tilt_deg: float = 60.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_n) and self.max_thrust_n > 0):
            raise ValueError(f"max_thrust_n must be finite and > 0, got {self.max_thrust_n}")
        if not 0.0 < self.max_tilt_deg < 90.0:
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg}")

    @property
    def tan_tilt(self) -> float:
        return math.tan(math.radians(self.max_tilt_deg))


def clamp_force(u: np.ndarray, lim: VehicleLimits) -> np.ndarray:
    """Forces ``u`` (..., 3) [N], finite, mapped onto the vehicle's limits (new array, same shape).

    Inside the limits a force comes back bit for bit unchanged, so ``np.array_equal(clamp_force(u), u)``
    tells whether it was clamped.
    """
    u = np.asarray(u, dtype=float)
    out = u.copy()
    uz = np.clip(u[..., 2], 0.0, lim.max_thrust_n)
    out[..., 2] = uz
    h = u[..., :2]
    h_max = np.minimum(uz * lim.tan_tilt, np.sqrt(np.maximum(lim.max_thrust_n**2 - uz**2, 0.0)))
    # |h| = big * unit with big = max(|h_x|, |h_y|) and unit in [1, sqrt 2]: never overflows (hypot of two
    # 1.5e308s would), and |h| > h_max  <=>  unit > h_max / big
    big = np.max(np.abs(h), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        unit = np.where(big > 0, np.hypot(h[..., 0] / big, h[..., 1] / big), 0.0)
        ratio = np.where(big > 0, h_max / big, np.inf)  # h_max / big, inf where h = 0
        over = unit > ratio
        if np.any(over):  # the unit direction times h_max (h * h_max / |h| would underflow for huge h)
            d = (h / np.where(over, big, 1.0)[..., None]) / np.where(over, unit, 1.0)[..., None]
            out[..., :2] = np.where(over[..., None], d * h_max[..., None], h)
    return out
