"""World frames: the swarm works in ENU (x east, y north, z up); PX4 and ArduPilot report and accept NED
(x north, y east, z down). One conversion serves positions, velocities, accelerations and forces.

ENU -> NED and NED -> ENU are the same map (swap the first two axes, negate the third), so it is its own
inverse: ``ned_to_enu(enu_to_ned(v)) == v`` exactly.
"""

from __future__ import annotations

import numpy as np

_FLIP = np.array([1.0, 1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """(..., 3) ENU -> NED: x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu."""
    v = np.asarray(v, dtype=float)
    return v[..., [1, 0, 2]] * _FLIP


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """(..., 3) NED -> ENU: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned."""
    v = np.asarray(v, dtype=float)
    return v[..., [1, 0, 2]] * _FLIP
