"""Formation layouts: (M, 3) offsets in the horizontal plane (ENU, metres), centroid at the origin."""

from __future__ import annotations

import numpy as np


def polygon_offsets(m: int, d_ref: float) -> np.ndarray:
    """Regular m-gon (M, 3) with side ``d_ref`` [m], centroid at origin, first vertex on +y; m=2 is a pair on x."""
    if m < 1 or d_ref <= 0:
        raise ValueError(f"polygon_offsets needs m >= 1 and d_ref > 0, got {m}, {d_ref}")
    if m == 1:
        return np.zeros((1, 3))
    if m == 2:
        return np.array([[-0.5 * d_ref, 0.0, 0.0], [0.5 * d_ref, 0.0, 0.0]])
    radius = d_ref / (2.0 * np.sin(np.pi / m))
    ang = np.pi / 2 + 2.0 * np.pi * np.arange(m) / m
    return np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(m)], axis=1)


def triangle_offsets(d_ref: float) -> np.ndarray:
    """Equilateral triangle (3, 3) with side ``d_ref`` [m] in the horizontal plane, centroid at origin."""
    return polygon_offsets(3, d_ref)


def grid_offsets(m: int, spacing: float, cols: int | None = None) -> np.ndarray:
    """M UAVs on a horizontal grid (M, 3), row-major, ``cols`` = ceil(sqrt(M)) by default, centroid at origin."""
    if m < 1 or spacing <= 0:
        raise ValueError(f"grid_offsets needs m >= 1 and spacing > 0, got {m}, {spacing}")
    cols = cols or int(np.ceil(np.sqrt(m)))
    idx = np.arange(m)
    xy = np.stack([idx % cols, idx // cols], axis=1).astype(float) * spacing
    out = np.concatenate([xy, np.zeros((m, 1))], axis=1)
    return out - out.mean(axis=0)


def formation_offsets(m: int, d_ref: float) -> np.ndarray:
    """Default layout: regular polygon of side ``d_ref`` for M <= 6, grid with spacing ``d_ref`` beyond."""
    return polygon_offsets(m, d_ref) if m <= 6 else grid_offsets(m, d_ref)
