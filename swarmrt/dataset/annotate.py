"""Frame-level annotations of the paper's Table II: speed intention and target sector.

World frame ENU (x east, y north, z up), SI units. Inputs are one trajectory sampled at ``rate_hz``:
positions / velocities (K, 3). For a swarm the dataset annotates the FORMATION CENTROID (one label per
frame, so the counts sum to the frame number as in the paper): pass ``pos.mean(axis=1)`` /
``vel.mean(axis=1)`` of (K, M, 3) arrays, or use :func:`swarm_annotations`.

Look-ahead: ``H = max(1, round(horizon_s * rate_hz))`` frames (H = 10 at 10 Hz with the default 1 s).

* Speed intention (:class:`Intention`): ``dv_k = |v_{k+H}| - |v_k|`` (3D speed; ``vel=None`` takes the
  velocities as ``np.gradient`` of ``pos``). ``ACCELERATING`` (code 1, the paper's up arrow) if
  ``dv_k > threshold_mps``, ``DECELERATING`` (code 2, down arrow) if ``dv_k < -threshold_mps``, else
  ``STEADY`` (code 0, right arrow). Default threshold 0.2 m/s over 1 s, i.e. a mean tangential acceleration
  of 0.2 m/s^2.
* Target sector (1..8): heading of the horizontal displacement ``d_k = (p_{k+H} - p_k)_xy``,
  ``theta = atan2(d_y, d_x)``; sector ``1 + floor(((theta + 22.5 deg) mod 360) / 45)``, i.e. sector 1 is
  ``[-22.5, 22.5)`` deg around +x (east), counter-clockwise: 3 = north, 5 = west, 7 = south. When
  ``|d_k| < min_displacement_m`` (near hover) the heading of the horizontal velocity ``v_k`` is used if
  ``|v_k,xy| * H / rate_hz >= min_displacement_m``, otherwise the sector of the previous frame is held (leading
  undefined frames take the first defined sector; sector 1 if there is none).

Edges: the last H frames use the remaining horizon ``n = K - 1 - k < H`` frames; for the intention the
threshold is scaled by ``n / H`` (same mean acceleration). The final frame (n = 0) copies the intention of
the frame before it and takes its sector from its velocity heading (held when near hover).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

DEFAULT_HORIZON_S = 1.0  # [s] look-ahead (10 frames at 10 Hz)
DEFAULT_THRESHOLD_MPS = 0.2  # [m/s] speed change over the look-ahead
DEFAULT_MIN_DISPLACEMENT_M = 0.05  # [m] below this the heading is undefined (sector held)
N_SECTORS = 8


class Intention(IntEnum):
    """Speed-intention codes (sign of the speed change)."""

    STEADY = 0
    ACCELERATING = 1
    DECELERATING = 2


def horizon_frames(rate_hz: float, horizon_s: float = DEFAULT_HORIZON_S) -> int:
    """Look-ahead H in frames, ``max(1, round(horizon_s * rate_hz))``."""
    if not (rate_hz > 0 and horizon_s > 0):
        raise ValueError(f"rate_hz and horizon_s must be > 0, got {rate_hz}, {horizon_s}")
    return max(1, int(round(horizon_s * rate_hz)))


def _ahead(k: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Index of the look-ahead frame (K,) and the horizon actually used n (K,)."""
    idx = np.minimum(np.arange(k) + h, k - 1)
    return idx, idx - np.arange(k)


def _check(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 1:
        raise ValueError(f"{name} must be (K, 3) with K >= 1, got {x.shape}")
    return x


def _velocity(pos: np.ndarray, vel: np.ndarray | None, rate_hz: float) -> np.ndarray:
    if vel is None:
        return np.gradient(pos, 1.0 / rate_hz, axis=0) if pos.shape[0] > 1 else np.zeros_like(pos)
    vel = _check(vel, "vel")
    if vel.shape != pos.shape:
        raise ValueError(f"pos and vel must have the same shape, got {pos.shape}, {vel.shape}")
    return vel


def speed_intention(
    pos: np.ndarray,
    vel: np.ndarray | None,
    rate_hz: float,
    horizon_s: float = DEFAULT_HORIZON_S,
    threshold_mps: float = DEFAULT_THRESHOLD_MPS,
) -> np.ndarray:
    """Speed intention (K,) int codes of :class:`Intention` from ``pos`` (K, 3) [m], ``vel`` (K, 3) [m/s]."""
    pos = _check(pos, "pos")
    vel = _velocity(pos, vel, rate_hz)
    k, h = vel.shape[0], horizon_frames(rate_hz, horizon_s)
    speed = np.linalg.norm(vel, axis=1)
    idx, n = _ahead(k, h)
    dv = speed[idx] - speed
    thr = threshold_mps * n / h
    out = np.full(k, int(Intention.STEADY), dtype=np.int64)
    out[dv > thr] = Intention.ACCELERATING
    out[dv < -thr] = Intention.DECELERATING
    if k > 1:
        out[-1] = out[-2]
    else:
        out[-1] = Intention.STEADY
    return out


def target_sector(
    pos: np.ndarray,
    vel: np.ndarray | None,
    rate_hz: float,
    horizon_s: float = DEFAULT_HORIZON_S,
    min_displacement_m: float = DEFAULT_MIN_DISPLACEMENT_M,
) -> np.ndarray:
    """Target sector (K,) int in 1..8 from ``pos`` (K, 3) [m] (``vel`` (K, 3) [m/s] near hover only)."""
    pos = _check(pos, "pos")
    vel = _velocity(pos, vel, rate_hz)
    k, h = pos.shape[0], horizon_frames(rate_hz, horizon_s)
    idx, _ = _ahead(k, h)
    d = pos[idx, :2] - pos[:, :2]
    ok = np.hypot(d[:, 0], d[:, 1]) >= min_displacement_m
    if k > 1:
        ok[-1] = False  # final frame: no horizon left
    v_disp = vel[:, :2] * (h / rate_hz)  # displacement the current velocity would give over H
    use_v = ~ok & (np.hypot(v_disp[:, 0], v_disp[:, 1]) >= min_displacement_m)
    d = np.where(use_v[:, None], v_disp, d)
    ok = ok | use_v
    theta = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    sec = 1 + np.floor(np.mod(theta + 22.5, 360.0) / 45.0).astype(np.int64)
    sec = np.minimum(sec, N_SECTORS)  # guards mod(...) == 360.0 by rounding
    if not ok.any():
        return np.ones(k, dtype=np.int64)
    # hold the last well-defined sector; leading undefined frames take the first defined one
    last = np.where(ok, np.arange(k), -1)
    last = np.maximum.accumulate(last)
    first = int(np.argmax(ok))
    return sec[np.where(last < 0, first, last)]


def swarm_annotations(
    pos: np.ndarray,
    vel: np.ndarray,
    rate_hz: float,
    horizon_s: float = DEFAULT_HORIZON_S,
    threshold_mps: float = DEFAULT_THRESHOLD_MPS,
    min_displacement_m: float = DEFAULT_MIN_DISPLACEMENT_M,
) -> tuple[np.ndarray, np.ndarray]:
    """(intention (K,), sector (K,)) of the formation centroid of ``pos``/``vel`` (K, M, 3)."""
    pos, vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
    if pos.ndim != 3 or pos.shape != vel.shape or pos.shape[2] != 3:
        raise ValueError(f"pos and vel must both be (K, M, 3), got {pos.shape}, {vel.shape}")
    cp, cv = pos.mean(axis=1), vel.mean(axis=1)
    return (
        speed_intention(cp, cv, rate_hz, horizon_s, threshold_mps),
        target_sector(cp, cv, rate_hz, horizon_s, min_displacement_m),
    )
