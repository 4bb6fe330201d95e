"""Key points -> NMPC reference (numpy only, so agents can use it without torch).

The decoupled predictor outputs, per agent, key points at future steps ``KP_STEPS`` = 3, 6, 9, 12 (1-based, at
the frame period ``dt_frame``); :func:`keypoints_to_reference` interpolates them into a position reference on
any time grid, :func:`keypoints_to_state_reference` into position and velocity (the NMPC's x_ref).
"""

from __future__ import annotations

import numpy as np

KP_STEPS = (3, 6, 9, 12)  # 1-based future steps of the key points


def _pchip_slopes(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson monotone slopes. t (n,), y (n, A, 3) -> (n, A, 3)."""
    h = np.diff(t)[:, None, None]
    delta = np.diff(y, axis=0) / h  # (n-1, A, 3)
    m = np.zeros_like(y)
    d0, d1 = delta[:-1], delta[1:]
    h0, h1 = h[:-1], h[1:]
    w1, w2 = 2 * h1 + h0, h1 + 2 * h0
    same = d0 * d1 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harm = (w1 + w2) / (w1 / d0 + w2 / d1)
    m[1:-1] = np.where(same, harm, 0.0)
    m[0], m[-1] = delta[0], delta[-1]  # one-sided secant slopes at the ends
    return m


def keypoints_to_reference(
    kp: np.ndarray, t_last: float, dt_frame: float, t_query: np.ndarray, p_last: np.ndarray | None = None
) -> np.ndarray:
    """Interpolate key points into a reference: kp (A, 4, 3) [m] at times t_last + dt_frame * (3, 6, 9, 12) [s],
    p_last (A, 3) [m] the last observed positions at t_last, t_query (K,) [s] -> (A, K, 3) [m].

    Scheme: piecewise cubic Hermite (PCHIP, Fritsch-Carlson monotone slopes, secant slopes at the ends) through
    the knots (t_last, p_last), (t_kp1, kp1) ... (t_kp4, kp4) -- without ``p_last`` through the 4 key points
    only. The curve passes exactly through every knot. Outside the knots: before the first knot the first knot
    is held; after the last knot the reference extrapolates linearly with the last segment's secant slope.
    """
    return _hermite(kp, t_last, dt_frame, t_query, p_last)[0]


def keypoints_to_state_reference(
    kp: np.ndarray, t_last: float, dt_frame: float, t_query: np.ndarray, p_last: np.ndarray | None = None
) -> np.ndarray:
    """:func:`keypoints_to_reference` with its exact time derivative: (A, K, 6) = (pos [m], vel [m/s]), the
    NMPC's state reference. Velocity is zero where the first knot is held (before it) and the last segment's
    secant slope after the last knot, so position and velocity agree everywhere."""
    pos, vel = _hermite(kp, t_last, dt_frame, t_query, p_last)
    return np.concatenate([pos, vel], axis=2)


def _hermite(
    kp: np.ndarray, t_last: float, dt_frame: float, t_query: np.ndarray, p_last: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (A, K, 3) of the PCHIP curve of :func:`keypoints_to_reference`."""
    kp = np.asarray(kp, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (4, 3):
        raise ValueError(f"kp must have shape (A, 4, 3), got {kp.shape}")
    if not dt_frame > 0:
        raise ValueError(f"dt_frame must be > 0, got {dt_frame}")
    tq = np.asarray(t_query, dtype=np.float64).reshape(-1)
    t = t_last + dt_frame * np.asarray(KP_STEPS, dtype=np.float64)
    y = np.moveaxis(kp, 1, 0)  # (4, A, 3)
    if p_last is not None:
        p_last = np.asarray(p_last, dtype=np.float64)
        if p_last.shape != (kp.shape[0], 3):
            raise ValueError(f"p_last must have shape ({kp.shape[0]}, 3), got {p_last.shape}")
        t = np.concatenate([[t_last], t])
        y = np.concatenate([p_last[None], y], axis=0)
    m = _pchip_slopes(t, y)
    tc = np.clip(tq, t[0], t[-1])
    i = np.clip(np.searchsorted(t, tc, side="right") - 1, 0, len(t) - 2)  # (K,)
    h = (t[i + 1] - t[i])[:, None, None]
    s = ((tc - t[i]) / h[:, 0, 0])[:, None, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    out = h00 * y[i] + h10 * h * m[i] + h01 * y[i + 1] + h11 * h * m[i + 1]  # (K, A, 3)
    # d/dt of the Hermite basis (ds/dt = 1/h)
    d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
    d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
    vel = d00 * y[i] + d10 * m[i] + d01 * y[i + 1] + d11 * m[i + 1]  # (K, A, 3)
    vel[tq < t[0]] = 0.0
    after = tq > t[-1]
    if after.any():
        slope = (y[-1] - y[-2]) / (t[-1] - t[-2])
        out[after] = y[-1] + (tq[after] - t[-1])[:, None, None] * slope
        vel[after] = slope
    return np.moveaxis(out, 0, 1), np.moveaxis(vel, 0, 1)
