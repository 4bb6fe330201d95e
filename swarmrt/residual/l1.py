"""``l1``: an L1-adaptive estimate of the residual force, the field's adaptive baseline, behind the residual
interface.

Structure: the L1 adaptive architecture of Hovakimyan & Cao, *L1 Adaptive Control Theory* (SIAM 2010), ch. 2
-- a state predictor, a fast adaptation law and a low-pass filter C(s) on the adapted estimate -- applied to
the translational dynamics as in L1-Quad (Wu et al., 2023) and L1-NMPC (Pereira et al., 2023), where the
filtered estimate is handed to the (N)MPC as a disturbance forecast instead of a cancelling input. For the
model ``m_bar v' = u + m_bar g - Delta``:

* state predictor ``m_bar v_hat' = u + m_bar g - sigma_hat + A_s m_bar (v_hat - v)``, ``A_s = -a_s``;
* adaptation law (gradient, the projection never active at these magnitudes) ``sigma_hat' = gamma m_bar (v_hat -
  v)``; with ``e = m_bar (v_hat - v)`` the error dynamics are ``e' = -a_s e + Delta - sigma_hat``, so the
  adaptation loop is ``s^2 + a_s s + gamma``: ``gamma = omega_n^2``, ``a_s = 2 zeta omega_n`` with
  ``omega_n = 2 pi adapt_hz`` (it converges to any constant Delta: integral action);
* C(s): first order with cutoff ``cutoff_hz``; its output is Delta-hat, held over the horizon (zero std).

Discretised at the control period dt (semi-implicit Euler: e first, then sigma_hat with the new e; stable
for the defaults, poles |z| ~ 0.35). Because v_{k+1} = v_k + dt (u_k + m_bar g - Delta_k) / m_bar holds for
the observed Delta_k of the history by construction (:mod:`swarmrt.residual.base`), the predictor error
update needs only Delta_k: ``e_{k+1} = (1 - a_s dt) e_k + dt (Delta_k - sigma_hat_k)``, in force units, so no
m_bar or g is needed. Stateless like ``dob``: each call replays the last H = ``history`` rows of hist (B, H,
15) from a warm start at the first row (sigma_hat_0 = y_0 = Delta_0, e_0 = 0); the forecast is (B, T, 3).
"""

from __future__ import annotations

import math

import numpy as np

from swarmrt.residual.base import check_condition
from swarmrt.residual.observer import DT, dob_alpha

L1_CUTOFF_HZ = 1.0  # C(s) cutoff: the val-split pick of `python -m swarmrt.residual.sweep`
L1_ADAPT_HZ = 2.0


class L1Residual:
    """L1-adaptive Delta-hat (module docstring): hist (B, H, 15), plan (B, T, 6) -> mean (B, T, 3) held,
    std (B, T, 3) = 0."""

    name = "l1"

    def __init__(
        self,
        horizon: int = 8,
        cutoff_hz: float = L1_CUTOFF_HZ,
        adapt_hz: float = L1_ADAPT_HZ,
        zeta: float = 0.7,
        history: int = 40,
        dt: float = DT,
    ) -> None:
        if not (adapt_hz > 0 and zeta > 0 and history >= 1):
            raise ValueError(
                f"L1: need adapt_hz > 0, zeta > 0, history >= 1; got {adapt_hz}, {zeta}, {history}"
            )
        self.horizon, self.history, self.dt = int(horizon), int(history), float(dt)
        self.cutoff_hz, self.adapt_hz = float(cutoff_hz), float(adapt_hz)
        wn = 2 * math.pi * adapt_hz
        self.gamma, self.a_s = wn**2, 2 * zeta * wn
        self.alpha = dob_alpha(cutoff_hz, dt)
        keep = (
            1.0 - self.a_s * dt
        )  # the (e, sigma_hat) update matrix of ``estimate`` must be stable at this dt
        rho = max(abs(np.linalg.eigvals([[keep, -dt], [dt * self.gamma * keep, 1.0 - dt * dt * self.gamma]])))
        if rho >= 1.0:
            raise ValueError(
                f"L1: adapt_hz {adapt_hz} is unstable at dt {dt} s (discrete pole |z| = {rho:.2f})"
            )

    def estimate(self, hist: np.ndarray) -> np.ndarray:
        """hist (B, >= H, 15) -> Delta-hat (B, 3) [N]: the filtered adaptive estimate after the last H rows."""
        d = np.asarray(hist, dtype=np.float64)[:, -self.history :, 12:15]
        sigma, y, e = d[:, 0].copy(), d[:, 0].copy(), np.zeros_like(d[:, 0])
        dt, keep = self.dt, 1.0 - self.a_s * self.dt
        for k in range(d.shape[1]):
            e = keep * e + dt * (d[:, k] - sigma)  # state-predictor error, m_bar (v_hat - v) at tick k + 1
            sigma = sigma + dt * self.gamma * e  # adaptation law
            y = y + self.alpha * (sigma - y)  # C(s)
        return y

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hist, plan = check_condition(hist, plan, self.history, self.horizon)
        mean = np.repeat(self.estimate(hist)[:, None], self.horizon, axis=1)
        return mean, np.zeros_like(mean)
