"""Nominal translational dynamics of one UAV (paper eqs. 5-6), once in CasADi and once in numpy.

Model (world frame ENU, z up, SI units)::

    p' = v
    m_bar * v' = u - delta + m_bar * g,        g = (0, 0, -g0)

* state   ``x = (p, v)``   shape ``(6,)``  [m, m/s]
* input   ``u``            shape ``(3,)``  [N]  commanded force (collective thrust vector in world frame).
  **Gravity is not inside ``u``**: the model adds ``m_bar * g``, so hovering needs ``u = (0, 0, m_bar*g0) + delta``.
* residual ``delta``       shape ``(3,)``  [N]  everything the nominal model misses (paper's Delta); zero for the
  nominal DNMPC. Sign convention as in the paper: ``m_bar p'' = u - delta`` (plus gravity).

Discretisation is the exact zero-order hold: with ``u`` and ``delta`` constant over ``dt`` the acceleration is
constant, so ``p+ = p + v dt + a dt^2/2`` and ``v+ = v + a dt`` hold exactly (:func:`zoh_step`).

The *observed* residual over one period (what the simulator reports, what datasets store and what the
residual models learn) inverts the model with the period's mean acceleration ``a = (v_{k+1} - v_k) / dt``
(:func:`mean_acceleration`): ``Delta = u + m_bar g - m_bar a`` (:func:`observed_residual`). This module is
the one place both are written.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

NX = 6
NU = 3


@dataclass(frozen=True)
class PointMassParams:
    """Nominal parameters. ``mass`` [kg] is the nominal mass m_bar; ``g0`` [m/s^2] gravity magnitude."""

    mass: float = 1.0
    g0: float = 9.81

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"dynamics.mass must be a positive finite number, got {self.mass!r}")
        if not (np.isfinite(self.g0) and self.g0 >= 0):
            raise ValueError(f"dynamics.g0 must be a non-negative finite number, got {self.g0!r}")

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector g, shape (3,) [m/s^2]."""
        return np.array([0.0, 0.0, -self.g0])

    def hover_force(self, delta: np.ndarray | None = None) -> np.ndarray:
        """Force u (3,) [N] that makes the acceleration zero given residual ``delta`` (3,)."""
        u = np.array([0.0, 0.0, self.mass * self.g0])
        return u if delta is None else u + np.asarray(delta, dtype=float)


def zoh_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of the double integrator in acceleration: ``x+ = Ad x + Bd a``; Ad (6,6), Bd (6,3)."""
    eye = np.eye(3)
    ad = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    bd = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return ad, bd


def lifted_zoh(dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Lifted exact-ZOH rollout over n steps: ``x = Phi x0 + Gamma a`` with x the stacked states x_0..x_n
    ((n+1)*6,), a the stacked accelerations a_0..a_{n-1} (n*3,); Phi ((n+1)*6, 6), Gamma ((n+1)*6, n*3)."""
    ad, bd = zoh_matrices(dt)
    phi = np.zeros(((n + 1) * NX, NX))
    gamma = np.zeros(((n + 1) * NX, n * NU))
    p = np.eye(NX)
    for k in range(n + 1):
        phi[k * NX : (k + 1) * NX] = p
        p = ad @ p
    for j in range(n):  # effect of a_j on x_k, k > j: Ad^(k-1-j) Bd
        blk = bd
        for k in range(j + 1, n + 1):
            gamma[k * NX : (k + 1) * NX, j * NU : (j + 1) * NU] = blk
            blk = ad @ blk
    return phi, gamma


# ---------------------------------------------------------------- numpy twin


def accel_np(params: PointMassParams, u: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Acceleration (..., 3) [m/s^2] for force ``u`` (..., 3) and residual ``delta`` (..., 3)."""
    return (np.asarray(u) - np.asarray(delta)) / params.mass + params.gravity


def f_cont_np(params: PointMassParams, x: np.ndarray, u: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Continuous-time x' (..., 6) for x (..., 6), u (..., 3), delta (..., 3)."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x[..., 3:6], accel_np(params, u, delta)], axis=-1)


def zoh_step(x: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Exact ZOH step of the double integrator under constant acceleration: x (..., 6), a (..., 3) -> x+,
    ``x+ = Ad x + Bd a`` with the matrices of :func:`zoh_matrices` (the one definition: CasADi, the lifted
    rollout and this numpy step all use them)."""
    ad, bd = zoh_matrices(dt)
    return x @ ad.T + a @ bd.T


def step_np(
    params: PointMassParams, x: np.ndarray, u: np.ndarray, delta: np.ndarray, dt: float
) -> np.ndarray:
    """Exact ZOH step: x (..., 6), u (..., 3), delta (..., 3) -> x+ (..., 6)."""
    return zoh_step(np.asarray(x, dtype=float), accel_np(params, u, delta), dt)


def mean_acceleration(v0: np.ndarray, v1: np.ndarray, dt: float) -> np.ndarray:
    """Mean acceleration (..., 3) [m/s^2] over a period: ``(v1 - v0) / dt`` for velocities (..., 3) [m/s]."""
    return (np.asarray(v1, dtype=float) - np.asarray(v0, dtype=float)) / float(dt)


def observed_residual(u: np.ndarray, acc: np.ndarray, mass: float, gravity: float | np.ndarray) -> np.ndarray:
    """Observed residual Delta (..., 3) [N] = ``u + m_bar g - m_bar a`` (paper eq. 5 solved for Delta) for
    force u (..., 3) [N] and mean acceleration acc (..., 3) [m/s^2]; ``gravity`` is the vector g (3,) or g0."""
    g = np.asarray(gravity, dtype=float)
    g = np.array([0.0, 0.0, -float(g)]) if g.ndim == 0 else g.reshape(3)
    return np.asarray(u, dtype=float) + float(mass) * g - float(mass) * np.asarray(acc, dtype=float)


# ---------------------------------------------------------------- CasADi


def accel_ca(params: PointMassParams, u: ca.SX | ca.MX, delta: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """Symbolic acceleration (3,1) for column vectors u (3,1), delta (3,1)."""
    return (u - delta) / params.mass + ca.DM(params.gravity)


def step_ca(params: PointMassParams, x, u, delta, dt: float):
    """Symbolic exact ZOH step (6,1) for x (6,1), u (3,1), delta (3,1); same formula as :func:`step_np`."""
    ad, bd = zoh_matrices(dt)
    return ca.mtimes(ca.DM(ad), x) + ca.mtimes(ca.DM(bd), accel_ca(params, u, delta))


def step_function(params: PointMassParams, dt: float) -> ca.Function:
    """CasADi Function ``F(x[6], u[3], delta[3]) -> x+[6]``."""
    x, u, d = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("delta", NU)
    return ca.Function("f_d", [x, u, d], [step_ca(params, x, u, d, dt)], ["x", "u", "delta"], ["x_next"])
