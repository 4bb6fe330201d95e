"""Classical (non-learned) window predictors in numpy: CV, constant position, Kalman CV / CA, UKF coordinated turn.

One interface for all (and for the learned models' baselines)::

    predict(past (B, A, obs, 3) [m], mask (B, A) bool, rate_hz) -> (B, A, pred, 3) [m]

``name`` is the registry key; ``params_m = 0`` (million learned parameters). Absent agents (mask False) get NaN.
Time step ``dt = 1 / rate_hz``; ``pred`` (default 12) is an attribute. No torch.

Noise parameters (defaults, SI units; for pedestrians at 2.5 Hz):

* ``kf`` — per-axis constant velocity, state (p, v); white-noise-acceleration process noise with spectral density
  ``q = 0.5 m^2/s^3``; measurement std ``r = 0.05 m``; initial state at observation 2: p = p_2,
  v = (p_2 - p_1) / dt, ``P0 = diag(r^2, 2 r^2 / dt^2)``; then filtered over observations 3..obs.
* ``kf-ca`` — per-axis constant acceleration, state (p, v, a); white-noise-jerk density ``q = 0.005 m^2/s^5``,
  ``r = 0.05 m``; same initial p, v and a0 = 0 with std 0.1 m/s^2.
* ``ukf`` — coordinated turn (Cartesian-velocity form) in the horizontal plane, CV in z; state
  (x, y, vx, vy, omega, z, vz); white-acceleration density ``q_a = 0.5 m^2/s^3`` per axis, turn-rate density
  ``q_w = 0.1 rad^2/s^3``, ``r = 0.05 m``; initial turn rate from the first three observations (std 0.3 rad/s),
  zeroed below 1 m/s where pedestrian headings are noise. Scaled unscented transform, alpha = 1, beta = 2,
  kappa = 0 (15 sigma points).

Defaults were picked on the ETH/UCY ``eth/train`` split (other scenes), never on a test split.

On a noise-free straight line ``cv``/``kf``/``kf-ca`` are exact (exact initial state, zero innovations);
``ukf`` is within a few cm on a line and on a circle (its turn-rate uncertainty shrinks the sigma-point mean).
"""

from __future__ import annotations

import numpy as np

PRED = 12


def _prep(past: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    past, mask = np.asarray(past, float), np.asarray(mask, bool)
    if past.ndim != 4 or past.shape[-1] != 3 or past.shape[2] < 2:
        raise ValueError(f"past must be (B, A, obs >= 2, 3), got {past.shape}")
    if mask.shape != past.shape[:2]:
        raise ValueError(f"mask must be (B, A) = {past.shape[:2]}, got {mask.shape}")
    if not np.all(np.isfinite(past[mask])):
        raise ValueError("past has non-finite values for a present agent")
    return past, mask


def _scatter(sel: np.ndarray, mask: np.ndarray, pred: int) -> np.ndarray:
    out = np.full(mask.shape + (pred, 3), np.nan)
    out[mask] = sel
    return out


class CVPredictor:
    """Constant velocity of the last step: ``p_hat_k = p_last + k (p_last - p_prev)``, k = 1..pred."""

    name = "cv"
    params_m = 0
    gain = 1.0  # multiplies the last step (CPPredictor: 0)

    def __init__(self, pred: int = PRED) -> None:
        self.pred = pred

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float) -> np.ndarray:
        past, mask = _prep(past, mask)
        last, step = past[:, :, -1:], self.gain * (past[:, :, -1:] - past[:, :, -2:-1])
        out = last + np.arange(1, self.pred + 1)[None, None, :, None] * step
        out[~mask] = np.nan
        return out


class CPPredictor(CVPredictor):
    """Constant position: ``p_hat_k = p_last`` (the hover reference of the recordings tables)."""

    name = "cp"
    gain = 0.0


def _kf_run(z: np.ndarray, F: np.ndarray, Q: np.ndarray, r: float, x0: np.ndarray, P0: np.ndarray, pred: int):
    """Linear KF over independent 1-D series ``z (N, T)`` sharing (F, Q, H = e0, r): the covariance and gain
    sequence do not depend on the data, so they are computed once. Returns predictions (N, pred)."""
    n = F.shape[0]
    H = np.zeros(n)
    H[0] = 1.0
    x, P = x0.copy(), P0.copy()  # x (N, n)
    for t in range(1, z.shape[1]):
        x, P = x @ F.T, F @ P @ F.T + Q
        S = P[0, 0] + r * r
        K = P[:, 0] / S
        x = x + (z[:, t] - x[:, 0])[:, None] * K[None]
        P = P - np.outer(K, H @ P)
    out = np.empty((z.shape[0], pred))
    for k in range(pred):
        x = x @ F.T
        out[:, k] = x[:, 0]
    return out


class KalmanPredictor:
    """Per-axis Kalman filter over the observations, then open-loop prediction. ``order`` 2 = CV, 3 = CA."""

    params_m = 0

    def __init__(
        self, order: int = 2, q: float | None = None, r: float = 0.05, a0_std: float = 0.1, pred: int = PRED
    ) -> None:
        if order not in (2, 3):
            raise ValueError(f"KalmanPredictor order must be 2 (CV) or 3 (CA), got {order}")
        q = (0.5 if order == 2 else 0.005) if q is None else q
        self.order, self.q, self.r, self.a0_std, self.pred = order, q, r, a0_std, pred
        self.name = "kf" if order == 2 else "kf-ca"

    def _model(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, r = self.q, self.r
        if self.order == 2:
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
            P0 = np.diag([r * r, 2 * r * r / dt**2])
        else:
            F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            Q = q * np.array(
                [
                    [dt**5 / 20, dt**4 / 8, dt**3 / 6],
                    [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                    [dt**3 / 6, dt**2 / 2, dt],
                ]
            )
            P0 = np.diag([r * r, 2 * r * r / dt**2, self.a0_std**2])
        return F, Q, P0

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float) -> np.ndarray:
        past, mask = _prep(past, mask)
        dt = 1.0 / float(rate_hz)
        sel = past[mask]  # (N, T, 3)
        N, T, _ = sel.shape
        z = np.transpose(sel, (0, 2, 1)).reshape(N * 3, T)
        F, Q, P0 = self._model(dt)
        # start at observation 1 with (p1, (p1 - p0)/dt, 0): exact for constant velocity
        x0 = np.zeros((N * 3, self.order))
        x0[:, 0], x0[:, 1] = z[:, 1], (z[:, 1] - z[:, 0]) / dt
        out = _kf_run(z[:, 1:], F, Q, self.r, x0, P0, self.pred)  # (N*3, pred)
        return _scatter(np.transpose(out.reshape(N, 3, self.pred), (0, 2, 1)), mask, self.pred)


def _ct(x: np.ndarray, dt: float) -> np.ndarray:
    """Coordinated-turn transition (Cartesian velocity form) of states (..., 7) = (x, y, vx, vy, omega, z, vz):
    the horizontal velocity turns by ``omega dt``, position integrates it exactly; z is constant velocity."""
    px, py, vx, vy, w, pz, vz = np.moveaxis(x, -1, 0)
    a = w * dt
    small = np.abs(a) < 1e-4
    ws = np.where(small, 1.0, w)
    sw = np.where(small, dt * (1 - a * a / 6), np.sin(a) / ws)  # sin(w dt) / w
    cw = np.where(small, dt * a / 2, (1 - np.cos(a)) / ws)  # (1 - cos(w dt)) / w
    c, s = np.cos(a), np.sin(a)
    return np.stack(
        [
            px + sw * vx - cw * vy,
            py + cw * vx + sw * vy,
            c * vx - s * vy,
            s * vx + c * vy,
            w,
            pz + vz * dt,
            vz,
        ],
        axis=-1,
    )


class UKFPredictor:
    """Unscented Kalman filter with a coordinated-turn model (horizontal turn rate, vertical CV), batched.

    State (x, y, vx, vy, omega, z, vz) [m, m/s, rad/s]; process noise: white acceleration density ``q_a``
    [m^2/s^3] on each axis (x, y, z) and white turn-acceleration density ``q_w`` [rad^2/s^3] on omega;
    measurement: position with std ``r`` [m]. Initial state at observation 3 from the first three observations
    (velocity = last difference rotated and scaled to the tangent for the turn rate of the two differences;
    turn rate zeroed for agents slower than ``v_turn_min`` m/s, whose headings are noise).
    Sigma points: scaled unscented transform, ``alpha, beta, kappa`` (defaults 1, 2, 0: ``lambda = 0``,
    2n + 1 = 15 points). The measurement is linear, so the update is the exact linear one on the predicted moments.
    """

    name = "ukf"
    params_m = 0

    def __init__(
        self,
        r: float = 0.05,
        q_a: float = 0.5,
        q_w: float = 0.1,
        w0_std: float = 0.3,
        v_turn_min: float = 1.0,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        pred: int = PRED,
    ) -> None:
        self.r, self.q_a, self.q_w, self.w0_std, self.v_turn_min = r, q_a, q_w, w0_std, v_turn_min
        self.alpha, self.beta, self.kappa, self.pred = alpha, beta, kappa, pred

    def _weights(self, n: int) -> tuple[np.ndarray, np.ndarray, float]:
        lam = self.alpha**2 * (n + self.kappa) - n
        wm = np.full(2 * n + 1, 1.0 / (2 * (n + lam)))
        wc = wm.copy()
        wm[0] = lam / (n + lam)
        wc[0] = wm[0] + 1 - self.alpha**2 + self.beta
        return wm, wc, n + lam

    def _q(self, dt: float) -> np.ndarray:
        Q = np.zeros((7, 7))
        blk = self.q_a * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        for p, v in ((0, 2), (1, 3), (5, 6)):
            Q[np.ix_([p, v], [p, v])] = blk
        Q[4, 4] = self.q_w * dt
        return Q

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float) -> np.ndarray:
        past, mask = _prep(past, mask)
        if past.shape[2] < 3:
            raise ValueError("UKFPredictor needs at least 3 observations")
        dt = 1.0 / float(rate_hz)
        z = past[mask]  # (N, T, 3)
        N, T, _ = z.shape
        n = 7
        wm, wc, c = self._weights(n)
        r2 = self.r**2
        d1, d2 = z[:, 1, :2] - z[:, 0, :2], z[:, 2, :2] - z[:, 1, :2]
        turn = np.arctan2(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0], np.sum(d1 * d2, axis=1))
        fast = np.minimum(np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)) / dt > self.v_turn_min
        # the chord lags the tangent by w dt / 2 and has length 2 v sin(w dt / 2) / w
        half = np.where(fast, turn / 2, 0.0)
        gain = np.where(np.abs(half) > 1e-9, half / np.where(half == 0, 1.0, np.sin(half)), 1.0) / dt
        ch, sh = np.cos(half), np.sin(half)
        vx, vy = gain * (ch * d2[:, 0] - sh * d2[:, 1]), gain * (sh * d2[:, 0] + ch * d2[:, 1])
        x = np.column_stack(
            [z[:, 2, 0], z[:, 2, 1], vx, vy, 2 * half / dt, z[:, 2, 2], (z[:, 2, 2] - z[:, 1, 2]) / dt]
        )
        P = np.tile(
            np.diag([r2, r2, 2 * r2 / dt**2, 2 * r2 / dt**2, self.w0_std**2, r2, 2 * r2 / dt**2]), (N, 1, 1)
        )
        Q = self._q(dt)
        H = np.zeros((3, n))
        H[0, 0] = H[1, 1] = H[2, 5] = 1.0
        R = r2 * np.eye(3)
        eye = 1e-12 * np.eye(n)
        for t in range(3, T):
            L = np.linalg.cholesky(c * P + eye)  # (N, n, n); columns are the sigma offsets
            dev = np.concatenate([np.zeros((N, 1, n)), np.swapaxes(L, 1, 2), -np.swapaxes(L, 1, 2)], axis=1)
            X = _ct(x[:, None] + dev, dt)  # (N, 2n + 1, n)
            x = np.einsum("s,nsk->nk", wm, X)
            d = X - x[:, None]
            P = np.einsum("s,nsi,nsj->nij", wc, d, d) + Q
            S = H @ P @ H.T + R  # (N, 3, 3)
            K = P @ H.T @ np.linalg.inv(S)  # (N, n, 3)
            x = x + np.einsum("nij,nj->ni", K, z[:, t] - x @ H.T)
            P = P - K @ H @ P
            P = 0.5 * (P + np.swapaxes(P, 1, 2))
        out = np.empty((N, self.pred, 3))
        for k in range(self.pred):
            x = _ct(x, dt)
            out[:, k] = x[:, [0, 1, 5]]
        return _scatter(out, mask, self.pred)


CLASSICAL = {
    "cv": CVPredictor,
    "kf": lambda **kw: KalmanPredictor(order=2, **kw),
    "kf-ca": lambda **kw: KalmanPredictor(order=3, **kw),
    "ukf": UKFPredictor,
}


# references outside Table I's classical set (added to every recordings table)
REFERENCES = {"cp": CPPredictor}


def make_classical(name: str, **kw):
    """Instance of ``CLASSICAL[name]`` or ``REFERENCES[name]`` (keyword arguments go to its constructor)."""
    known = {**CLASSICAL, **REFERENCES}
    if name not in known:
        raise ValueError(f"unknown classical predictor {name!r} (available: {', '.join(known)})")
    return known[name](**kw)
